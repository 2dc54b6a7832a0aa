//! Command-line pieces shared by every binary that runs swarmrt processes.
//!
//! `swarmrt run` spawns `<exe> clock …` and `<exe> agent …`. Any binary that embeds
//! [`ClockArgs`] and [`AgentArgs`] as its `clock` and `agent` subcommands can be that
//! `<exe>`: the `swarmrt` CLI, the scaling benchmark, or a user's binary that plugs in its
//! own [`Controller`].

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, ValueEnum};
use swarmrt_agents::ControllerFactory;
use swarmrt_protocol::StallPolicy;
use swarmrt_record::{create_run_dir, default_run_dir, Summary};
use swarmrt_runtime::agent::{run_agent, AgentExit, AgentOptions};
use swarmrt_runtime::clock::{run_clock, ClockOptions};
use swarmrt_runtime::launch::{
    AgentLaunch, BridgeLaunch, BridgeOptions, ClockLaunch, Endpoint, Launch,
};
use swarmrt_runtime::rt::{parse_priority, CpuList, RtSettings};
use swarmrt_runtime::{transport, Result};
use swarmrt_scenario::{Fault, InputError, Kill, Mode, Scenario, ScenarioFlags, ScenarioSource};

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

/// A scenario and the flags that change its model: what an agent process needs.
#[derive(Args, Clone, Debug)]
pub struct ModelArgs {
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
}

impl ModelArgs {
    /// The scenario and its model flags, faults as its file has them.
    pub fn source(&self) -> ScenarioSource {
        ScenarioSource {
            spec: self.scenario.clone(),
            flags: ScenarioFlags {
                agents: self.agents,
                seed: self.seed,
                duration: self.duration,
                init: self.init.clone(),
                ..ScenarioFlags::default()
            },
        }
    }

    /// The validated scenario, faults as its file has them.
    pub fn resolve(&self) -> Result<Scenario, InputError> {
        self.source().resolve()
    }
}

/// A scenario, the flags that override it, its faults and where the run writes.
#[derive(Args, Clone, Debug)]
pub struct ScenarioArgs {
    #[command(flatten)]
    pub model: ModelArgs,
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
    /// Freeze agent ID (SIGSTOP) at sim time T for DUR of wall time, then SIGCONT:
    /// `ID@T:DUR`, e.g. `3@5s:1s`. Repeatable.
    #[arg(long = "stall", value_name = "ID@T:DUR", value_parser = parse_stall)]
    pub stalls: Vec<Fault>,
    /// Make agent ID burn MS of extra compute in every step from sim time T for DUR of
    /// sim time: `ID@T:DUR:MS`, e.g. `3@5s:2s:30`. Repeatable.
    #[arg(long = "slow", value_name = "ID@T:DUR:MS", value_parser = parse_slow)]
    pub slows: Vec<Fault>,
    /// Random stalls: RATE per second of sim time, each DUR long (`RATE:DUR`), drawn
    /// from the seed and written into the resolved scenario.
    #[arg(long, value_name = "RATE:DUR", value_parser = parse_stall_random)]
    pub stall_random: Option<(f64, f64)>,
    /// Random slow windows: RATE per second, DUR long, MS extra per step
    /// (`RATE:DUR:MS`), drawn from the seed.
    #[arg(long, value_name = "RATE:DUR:MS", value_parser = parse_slow_random)]
    pub slow_random: Option<(f64, f64, f64)>,
}

impl ScenarioArgs {
    /// The scenario with every flag, faults included.
    pub fn source(&self) -> ScenarioSource {
        let model = self.model.source();
        ScenarioSource {
            flags: ScenarioFlags {
                kills: self.kills.clone(),
                kill_random: self.kill_random,
                faults: self.stalls.iter().chain(&self.slows).copied().collect(),
                stall_random: self.stall_random,
                slow_random: self.slow_random,
                ..model.flags
            },
            ..model
        }
    }

    /// The validated scenario and the run directory.
    pub fn resolve(&self) -> Result<(Scenario, PathBuf), InputError> {
        let scenario = self.source().resolve()?;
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

/// `ID@T:DUR` (`3@5s:1s`).
pub fn parse_stall(s: &str) -> Result<Fault, String> {
    let err = || format!("`{s}`: expected ID@T:DUR, e.g. 3@5s:1s");
    let (kill, dur) = s.rsplit_once(':').ok_or_else(err)?;
    let k = parse_kill(kill).map_err(|_| err())?;
    Ok(Fault::Stall {
        agent: k.agent,
        at: k.at,
        duration: parse_seconds(dur).ok_or_else(err)?,
    })
}

/// `ID@T:DUR:MS` (`3@5s:2s:30`).
pub fn parse_slow(s: &str) -> Result<Fault, String> {
    let err = || format!("`{s}`: expected ID@T:DUR:MS, e.g. 3@5s:2s:30");
    let (rest, ms) = s.rsplit_once(':').ok_or_else(err)?;
    let Fault::Stall {
        agent,
        at,
        duration,
    } = parse_stall(rest).map_err(|_| err())?
    else {
        return Err(err());
    };
    Ok(Fault::Slow {
        agent,
        at,
        duration,
        extra_ms: ms
            .trim()
            .trim_end_matches("ms")
            .parse()
            .map_err(|_| err())?,
    })
}

/// `RATE:DUR`.
pub fn parse_stall_random(s: &str) -> Result<(f64, f64), String> {
    let err = || format!("`{s}`: expected RATE:DUR, e.g. 0.2:1s");
    let (rate, dur) = s.split_once(':').ok_or_else(err)?;
    let rate = rate.trim().parse::<f64>().map_err(|_| err())?;
    Ok((rate, parse_seconds(dur).ok_or_else(err)?))
}

/// `RATE:DUR:MS`.
pub fn parse_slow_random(s: &str) -> Result<(f64, f64, f64), String> {
    let err = || format!("`{s}`: expected RATE:DUR:MS, e.g. 0.2:2s:30");
    let (rest, ms) = s.rsplit_once(':').ok_or_else(err)?;
    let (rate, dur) = parse_stall_random(rest).map_err(|_| err())?;
    let ms = ms
        .trim()
        .trim_end_matches("ms")
        .parse()
        .map_err(|_| err())?;
    Ok((rate, dur, ms))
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

/// One process's real-time settings, as cyclictest's `-p`, `-a` and `-m`.
#[derive(Args, Clone, Debug, Default)]
pub struct RtArgs {
    /// SCHED_FIFO at priority P, 1..=99 (`run`: for the clock). Needs CAP_SYS_NICE or
    /// an RLIMIT_RTPRIO of at least P.
    #[arg(long, value_name = "P", value_parser = parse_priority)]
    pub priority: Option<u8>,
    /// Run only on these CPUs: `0`, `0,2`, `1-3` (`run`: the clock's).
    #[arg(long, value_name = "CPUS")]
    pub affinity: Option<CpuList>,
    /// Lock all memory in RAM (mlockall), so no page fault lands in a step (`run`: every
    /// process).
    #[arg(long)]
    pub mlockall: bool,
}

impl RtArgs {
    pub fn settings(&self) -> RtSettings {
        RtSettings {
            priority: self.priority,
            affinity: self.affinity.clone(),
            mlockall: self.mlockall,
        }
    }
}

/// `--budget MS`: a deadline-miss budget in ms, > 0 (checked against dt later).
pub fn budget_arg(s: &str) -> Result<f64, String> {
    match s.trim().trim_end_matches("ms").parse::<f64>() {
        Ok(ms) if ms.is_finite() && ms > 0.0 => Ok(ms),
        _ => Err(format!("`{s}`: expected a budget in ms > 0, e.g. 5 or 2.5")),
    }
}

/// The budget as a duration, checked to be at most dt (the next tick is the last
/// moment a state can count).
pub fn budget(ms: Option<f64>, scenario: &Scenario) -> Result<Option<Duration>, InputError> {
    let Some(ms) = ms else { return Ok(None) };
    let dt_ms = scenario.dt * 1e3;
    if ms > dt_ms + 1e-9 {
        return Err(InputError::range(
            "--budget",
            ms,
            format!("must be in (0, {dt_ms}] ms (at most dt)"),
        ));
    }
    Ok(Some(Duration::from_secs_f64(ms / 1e3)))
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
    #[command(flatten)]
    pub stall: StallArgs,
    #[command(flatten)]
    pub rt: RtArgs,
    /// A realtime state later than MS after its tick was due is a deadline miss
    /// (default: dt).
    #[arg(long, value_name = "MS", value_parser = budget_arg)]
    pub budget: Option<f64>,
}

impl ClockArgs {
    /// The clock these flags describe; `controller` names the agents' controller in the
    /// summary.
    pub fn launch(&self, controller: &str) -> Result<ClockLaunch> {
        let (scenario, dir) = self.scenario.resolve()?;
        let mut options = ClockOptions::new(&self.run, self.mode.into(), &dir);
        options.controller = controller.to_string();
        if self.startup_timeout <= 0.0 {
            return Err(InputError::range(
                "--startup-timeout",
                self.startup_timeout,
                "must be > 0 s",
            )
            .into());
        }
        options.startup_timeout = Duration::from_secs_f64(self.startup_timeout);
        options.stall_timeout = self.stall.stall_timeout.map(Duration::from_secs_f64);
        options.stall_policy = self.stall.stall_policy.into();
        options.rt = self.rt.settings();
        options.agent_rt.mlockall = self.rt.mlockall;
        options.budget = budget(self.budget, &scenario)?;
        Ok(ClockLaunch {
            scenario: self.scenario.source(),
            options,
            supervised: false,
        })
    }
}

/// Runs a clock process. By hand (not supervised) it creates the run directory and,
/// being normally the last to leave, removes the run's iceoryx2 files at the end.
pub fn execute_clock(launch: &ClockLaunch) -> Result<Summary> {
    let scenario = launch.scenario.resolve()?;
    let opts = &launch.options;
    if !launch.supervised {
        create_run_dir(&opts.out)?;
        if transport::node_alive(&transport::config(&opts.run)?, "clock") {
            return Err(InputError::Other(format!(
                "run `{}` already has a clock running (choose another --run)",
                opts.run
            ))
            .into());
        }
    }
    // SAFETY: getppid cannot fail.
    let parent = unsafe { libc::getppid() };
    let summary = run_clock(&scenario, opts);
    // By hand, or when our supervisor died (we got SIGTERM from PR_SET_PDEATHSIG),
    // nobody else will remove the run's files: we are the last to leave.
    // SAFETY: as above.
    if !launch.supervised || unsafe { libc::getppid() } != parent {
        transport::finish_run(&opts.run, swarmrt_protocol::Timeouts::DEFAULT.cleanup)?;
    }
    summary
}

/// Runs an agent process with its controller from `controller` until the clock stops it.
pub fn execute_agent(launch: &AgentLaunch, controller: &ControllerFactory) -> Result<AgentExit> {
    let scenario = launch.scenario.resolve()?;
    let opts = &launch.options;
    let result = run_agent(&scenario, opts, controller);
    if result.is_err() {
        // The clock died: the last agent out cleans up.
        let _ = transport::finish_domain(&opts.run, opts.domain, Duration::ZERO);
    }
    result
}

/// Runs a bridge process.
pub fn execute_bridge(launch: &BridgeLaunch) -> Result<()> {
    swarmrt_bridge::run_bridge(&launch.scenario.resolve()?, &launch.options)
}

/// The process this one was started as by `swarmrt run` (`<exe> launched`): its
/// [`Launch`] is in the environment. Returns whether it ran to its end.
pub fn execute_launched(controller: &ControllerFactory) -> Result<bool> {
    match Launch::from_env()? {
        Launch::Clock(l) => Ok(execute_clock(&l)?.completed),
        Launch::Agent(l) => execute_agent(&l, controller).map(|_| true),
        Launch::Bridge(l) => execute_bridge(&l).map(|()| true),
    }
}

/// `A..B`: agent ids A to B - 1.
pub fn parse_ids(s: &str) -> std::result::Result<std::ops::Range<usize>, String> {
    let bad = || format!("`{s}`: expected A..B, agent ids A to B-1 (e.g. 5..10)");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b) = (
        a.trim().parse::<usize>().map_err(|_| bad())?,
        b.trim().parse::<usize>().map_err(|_| bad())?,
    );
    if a >= b {
        return Err(format!("`{s}`: A..B needs A < B"));
    }
    Ok(a..b)
}

/// One agent process of a run, or with `--ids` one per agent of a host.
#[derive(Args, Clone, Debug)]
pub struct AgentArgs {
    #[command(flatten)]
    pub scenario: ModelArgs,
    /// The run name shared by the clock and its agents.
    #[arg(long)]
    pub run: String,
    /// This agent's id, 0..n-1.
    #[arg(long, required_unless_present = "ids", conflicts_with = "ids")]
    pub id: Option<u32>,
    /// Start one agent process per id A..B-1 here (on a host of a run over several
    /// machines), and wait for them all.
    #[arg(long, value_name = "A..B", value_parser = parse_ids)]
    pub ids: Option<std::ops::Range<usize>>,
    /// The host these agents run on (0: the clock's); the same as their bridge's.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub host: u32,
    /// Restart a dead agent: resume from its last published sample and rejoin the roster.
    #[arg(long)]
    pub rejoin: bool,
    #[command(flatten)]
    pub rt: RtArgs,
}

impl AgentArgs {
    /// The agent process these flags describe; with `--ids`, the one each process of
    /// the host gets, with its own id.
    pub fn launch(&self) -> AgentLaunch {
        let mut options = AgentOptions::new(&self.run, self.id.unwrap_or(0));
        options.rejoin = self.rejoin;
        options.rt = self.rt.settings();
        options.domain = self.host;
        AgentLaunch {
            scenario: self.scenario.source(),
            options,
        }
    }

    /// Runs the agent with its controller from `controller` until the clock stops it;
    /// with `--ids`, starts one process per agent and waits for them all.
    pub fn execute(&self, controller: &ControllerFactory) -> Result<AgentExit> {
        match &self.ids {
            None => execute_agent(&self.launch(), controller),
            Some(ids) => {
                let scenario = self.scenario.resolve()?;
                let host = swarmrt_runtime::host::HostAgents {
                    ids: ids.clone(),
                    agent: self.launch(),
                };
                swarmrt_runtime::host::run_agents(&scenario, &host)
            }
        }
    }
}

/// The bridge process of one host of a run over several hosts (what `run --hosts`
/// spawns; by hand on each other machine).
#[derive(Args, Clone, Debug)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub scenario: ModelArgs,
    /// The run name shared by every process of the run, on every host.
    #[arg(long)]
    pub run: String,
    /// This host's number: 0 is the clock's host; every other host its own 1, 2, ...
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub host: u32,
    /// The agents on this host.
    #[arg(long, value_name = "A..B", value_parser = parse_ids)]
    pub ids: std::ops::Range<usize>,
    /// Wait here for the other hosts' bridges (the clock's host), e.g. tcp/0.0.0.0:7447.
    #[arg(
        long,
        value_name = "ENDPOINT",
        required_unless_present = "connect",
        conflicts_with = "connect"
    )]
    pub listen: Option<String>,
    /// Connect to the clock host's bridge, e.g. tcp/192.168.1.2:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Give up if --connect reaches nobody within this (s).
    #[arg(long, default_value = "5", value_parser = seconds_arg)]
    pub connect_timeout: f64,
    /// A Zenoh config file (JSON5) to start from, e.g. for TLS; --listen/--connect are
    /// applied on top.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl BridgeArgs {
    /// The bridge these flags describe.
    pub fn launch(&self) -> Result<BridgeLaunch> {
        let endpoint = match (&self.listen, &self.connect) {
            (Some(l), _) => Endpoint::Listen(l.clone()),
            (None, Some(c)) => Endpoint::Connect(c.clone()),
            (None, None) => unreachable!("clap requires one"),
        };
        if self.host == 0 && self.connect.is_some() {
            return Err(InputError::Other(
                "--host 0 is the clock's host: its bridge listens (--listen)".into(),
            )
            .into());
        }
        if self.connect_timeout <= 0.0 {
            return Err(InputError::range(
                "--connect-timeout",
                self.connect_timeout,
                "must be > 0 s",
            )
            .into());
        }
        let mut options = BridgeOptions::new(&self.run, self.host, self.ids.clone(), endpoint);
        options.zenoh_config = self.zenoh_config.clone();
        options.connect_timeout = Duration::from_secs_f64(self.connect_timeout);
        Ok(BridgeLaunch {
            scenario: self.scenario.source(),
            options,
        })
    }

    pub fn execute(&self) -> Result<()> {
        execute_bridge(&self.launch()?)
    }
}
