//! Command-line pieces shared by every binary that runs swarmrt processes.
//!
//! `swarmrt run` spawns `<exe> clock …` and `<exe> agent …`. Any binary that embeds
//! [`ClockArgs`] and [`AgentArgs`] as its `clock` and `agent` subcommands can be that
//! `<exe>`: the `swarmrt` CLI, the scaling benchmark, or a user's binary that plugs in its
//! own [`Controller`].

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use clap::{Args, ValueEnum};
use swarmrt_agents::Controller;
use swarmrt_protocol::StallPolicy;
use swarmrt_record::{create_run_dir, default_run_dir, Summary};
use swarmrt_runtime::agent::{run_agent, AgentExit, AgentOptions, Misbehave};
use swarmrt_runtime::clock::{run_clock, ClockOptions};
use swarmrt_runtime::{transport, Result};
use swarmrt_scenario::{InputError, Kill, Mode, Scenario, ScenarioFlags};

/// `--mode`: how the clock paces the steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Wait for every agent, paced at dt: deterministic, equals `simulate`.
    Lockstep,
    /// Paced at dt against absolute deadlines; late states are deadline misses.
    Realtime,
    /// Wait for every agent, unpaced: as fast as the machine allows.
    Fast,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::Lockstep => Mode::Lockstep,
            ModeArg::Realtime => Mode::Realtime,
            ModeArg::Fast => Mode::Fast,
        }
    }
}

/// A scenario and the flags that override it.
#[derive(Args, Clone, Debug)]
pub struct ScenarioArgs {
    /// A scenario TOML file or a built-in name (see `swarmrt scenario list`).
    #[arg(default_value = "perturbed-fda")]
    pub scenario: String,
    /// Number of agents (>= 2).
    #[arg(long)]
    pub agents: Option<usize>,
    /// Seed of the initial state and of the noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration T in seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Initial-state CSV (`id,px,py,pz,vx,vy,vz`, ids 0..n-1).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Run directory (default: runs/<scenario>-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Kill agent ID at sim time T: `ID@T`, T in s (`10`, `10s`) or ms (`500ms`). Repeatable.
    #[arg(long = "kill", value_name = "ID@T", value_parser = parse_kill)]
    pub kills: Vec<Kill>,
    /// Kill random agents at random times: RATE kills per second of sim time, drawn
    /// from the seed (reproducible; written into the resolved scenario).
    #[arg(long, value_name = "RATE")]
    pub kill_random: Option<f64>,
}

impl ScenarioArgs {
    /// The validated scenario and the run directory.
    pub fn resolve(&self) -> Result<(Scenario, PathBuf), InputError> {
        let mut scenario = Scenario::load(&self.scenario)?;
        scenario.apply(&ScenarioFlags {
            agents: self.agents,
            seed: self.seed,
            duration: self.duration,
            init: self.init.clone(),
            kills: self.kills.clone(),
            kill_random: self.kill_random,
        })?;
        let dir = self
            .out
            .clone()
            .unwrap_or_else(|| default_run_dir(&scenario.name));
        Ok((scenario, dir))
    }
}

/// `ID@T` with T in seconds (`10`, `10s`, `2.5s`) or milliseconds (`500ms`).
pub fn parse_kill(s: &str) -> Result<Kill, String> {
    let err = || format!("`{s}`: expected ID@T, e.g. 3@10s or 3@500ms");
    let (id, at) = s.split_once('@').ok_or_else(err)?;
    let agent = id.trim().parse::<usize>().map_err(|_| err())?;
    Ok(Kill {
        agent,
        at: parse_seconds(at).ok_or_else(err)?,
    })
}

/// A non-negative duration in seconds: `10`, `10s`, `2.5s` or `500ms`.
pub fn parse_seconds(s: &str) -> Option<f64> {
    let s = s.trim();
    let (num, scale) = if let Some(ms) = s.strip_suffix("ms") {
        (ms, 1e-3)
    } else if let Some(sec) = s.strip_suffix('s') {
        (sec, 1.0)
    } else {
        (s, 1.0)
    };
    let v = num.trim().parse::<f64>().ok()? * scale;
    (v.is_finite() && v >= 0.0).then_some(v)
}

/// clap value parser for [`parse_seconds`].
pub fn seconds_arg(s: &str) -> Result<f64, String> {
    parse_seconds(s).ok_or_else(|| format!("`{s}`: expected a time >= 0, e.g. 0.5s, 500ms or 2"))
}

/// How the clock treats an agent that stops answering.
#[derive(Args, Clone, Debug)]
pub struct StallArgs {
    /// An agent silent this long is stalled: a `stall` event (default: 1 s in lockstep
    /// and fast, 5 steps in realtime).
    #[arg(long, value_name = "T", value_parser = positive_seconds_arg)]
    pub stall_timeout: Option<f64>,
    /// wait: keep waiting for a stalled agent (lockstep stays deterministic); drop:
    /// take it out of the roster and go on.
    #[arg(long, value_enum, default_value = "wait")]
    pub stall_policy: StallPolicyArg,
}

/// `--stall-policy`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum StallPolicyArg {
    Wait,
    Drop,
}

impl From<StallPolicyArg> for StallPolicy {
    fn from(p: StallPolicyArg) -> StallPolicy {
        match p {
            StallPolicyArg::Wait => StallPolicy::Wait,
            StallPolicyArg::Drop => StallPolicy::Drop,
        }
    }
}

/// clap value parser: a time > 0 (`2s`, `500ms`).
pub fn positive_seconds_arg(s: &str) -> Result<f64, String> {
    parse_seconds(s)
        .filter(|t| *t > 0.0)
        .ok_or_else(|| format!("`{s}`: expected a time > 0, e.g. 1s or 200ms"))
}

/// The clock process of a run.
#[derive(Args, Clone, Debug)]
pub struct ClockArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: ModeArg,
    /// The run name shared by the clock and its agents.
    #[arg(long)]
    pub run: String,
    /// How long to wait for every agent to start (s).
    #[arg(long, default_value = "60", value_parser = seconds_arg)]
    pub startup_timeout: f64,
    /// Started by `run`: the run directory exists already, and `run` cleans up.
    #[arg(long, hide = true)]
    pub spawned: bool,
    #[command(flatten)]
    pub stall: StallArgs,
    /// Dead agents will be restarted (set by `run --respawn`).
    #[arg(long, hide = true)]
    pub respawning: bool,
}

impl ClockArgs {
    /// Runs the clock; `controller` names the agents' controller in the summary. By
    /// hand (not spawned) it creates the run directory and, being normally the last to
    /// leave, removes the run's iceoryx2 files at the end.
    pub fn execute(&self, controller: &str) -> Result<Summary> {
        let (scenario, dir) = self.scenario.resolve()?;
        if !self.spawned {
            create_run_dir(&dir)?;
        }
        let mut opts = ClockOptions::new(&self.run, self.mode.into(), &dir);
        opts.controller = controller.to_string();
        if self.startup_timeout <= 0.0 {
            return Err(InputError::range(
                "--startup-timeout",
                self.startup_timeout,
                "must be > 0 s",
            )
            .into());
        }
        opts.startup_timeout = Duration::from_secs_f64(self.startup_timeout);
        opts.stall_timeout = self.stall.stall_timeout.map(Duration::from_secs_f64);
        opts.stall_policy = self.stall.stall_policy.into();
        opts.respawn = self.respawning;
        if !self.spawned && transport::node_alive(&transport::config(&self.run)?, "clock") {
            return Err(InputError::Other(format!(
                "run `{}` already has a clock running (choose another --run)",
                self.run
            ))
            .into());
        }
        // SAFETY: getppid cannot fail.
        let parent = unsafe { libc::getppid() };
        let summary = run_clock(&scenario, &opts);
        // By hand, or when our supervisor died (we got SIGTERM from PR_SET_PDEATHSIG),
        // nobody else will remove the run's files: we are the last to leave.
        // SAFETY: as above.
        if !self.spawned || unsafe { libc::getppid() } != parent {
            transport::finish_run(&self.run, Duration::from_secs(2))?;
        }
        summary
    }
}

/// One agent process of a run.
#[derive(Args, Clone, Debug)]
pub struct AgentArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The run name shared by the clock and its agents.
    #[arg(long)]
    pub run: String,
    /// This agent's id, 0..n-1.
    #[arg(long)]
    pub id: u32,
    /// Restart a dead agent: resume from its last published sample and rejoin the roster.
    #[arg(long)]
    pub rejoin: bool,
    /// Test-only misbehaviour: late:EVERY:MS, hang:STEP:MS, nan:STEP or exit:STEP.
    #[arg(long, hide = true)]
    pub misbehave: Option<Misbehave>,
}

impl AgentArgs {
    /// Runs the agent with `controller` until the clock stops it.
    pub fn execute(&self, controller: Arc<dyn Controller>) -> Result<AgentExit> {
        let (scenario, _) = self.scenario.resolve()?;
        let mut opts = AgentOptions::new(&self.run, self.id);
        opts.rejoin = self.rejoin;
        opts.misbehave = self.misbehave;
        let result = run_agent(&scenario, &opts, controller);
        if result.is_err() {
            // The clock died: the last agent out cleans up.
            let _ = transport::finish_run(&self.run, Duration::ZERO);
        }
        result
    }
}
