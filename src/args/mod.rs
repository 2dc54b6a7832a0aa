//! Command-line pieces shared by every binary that runs swarmrt processes.
//!
//! The scenario flags, the fault flags and their parsers, the real-time flags, and (in
//! [`processes`]) the `clock`, `agent` and `bridge` subcommands. `swarmrt run` starts
//! `<exe> launched …`; any binary that answers that subcommand with
//! [`execute_launched`] can be that `<exe>`: the `swarmrt` CLI, the scaling benchmark, or
//! a user's binary with its own controller.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, ValueEnum};
use swarmrt_agents::{ControllerFactory, ParamError};
use swarmrt_protocol::clock::BreakOn;
use swarmrt_protocol::StallPolicy;
use swarmrt_record::default_run_dir;
use swarmrt_record::timeline::TraceWindow;
use swarmrt_runtime::rt::{parse_priority, CpuList, RtSettings};
use swarmrt_runtime::Result;
use swarmrt_scenario::{Fault, InputError, Kill, Mode, Scenario, ScenarioFlags, ScenarioSource};

mod clock;
pub mod processes;
pub mod sets;
mod times;

pub use times::*;

pub use clock::ClockFlags;
pub use processes::*;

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
    #[arg(long = "freeze", value_name = "ID@T:DUR", value_parser = parse_freeze)]
    pub freezes: Vec<Fault>,
    /// Make agent ID burn MS of extra compute in every step from sim time T for DUR of
    /// sim time: `ID@T:DUR:MS`, e.g. `3@5s:2s:30`. Repeatable.
    #[arg(long = "slow", value_name = "ID@T:DUR:MS", value_parser = parse_slow)]
    pub slows: Vec<Fault>,
    /// Random freezes: RATE per second of sim time, each DUR long (`RATE:DUR`), drawn
    /// from the seed and written into the resolved scenario.
    #[arg(long, value_name = "RATE:DUR", value_parser = parse_freeze_random)]
    pub freeze_random: Option<(f64, f64)>,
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
                faults: self.freezes.iter().chain(&self.slows).copied().collect(),
                freeze_random: self.freeze_random,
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
pub fn parse_freeze(s: &str) -> Result<Fault, String> {
    let err = || format!("`{s}`: expected ID@T:DUR, e.g. 3@5s:1s");
    let (kill, dur) = s.rsplit_once(':').ok_or_else(err)?;
    let k = parse_kill(kill).map_err(|_| err())?;
    Ok(Fault::Freeze {
        agent: k.agent,
        at: k.at,
        duration: parse_seconds(dur).ok_or_else(err)?,
    })
}

/// `ID@T:DUR:MS` (`3@5s:2s:30`).
pub fn parse_slow(s: &str) -> Result<Fault, String> {
    let err = || format!("`{s}`: expected ID@T:DUR:MS, e.g. 3@5s:2s:30");
    let (rest, ms) = s.rsplit_once(':').ok_or_else(err)?;
    let Fault::Freeze {
        agent,
        at,
        duration,
    } = parse_freeze(rest).map_err(|_| err())?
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
pub fn parse_freeze_random(s: &str) -> Result<(f64, f64), String> {
    let err = || format!("`{s}`: expected RATE:DUR, e.g. 0.2:1s");
    let (rate, dur) = s.split_once(':').ok_or_else(err)?;
    let rate = rate.trim().parse::<f64>().map_err(|_| err())?;
    Ok((rate, parse_seconds(dur).ok_or_else(err)?))
}

/// `RATE:DUR:MS`.
pub fn parse_slow_random(s: &str) -> Result<(f64, f64, f64), String> {
    let err = || format!("`{s}`: expected RATE:DUR:MS, e.g. 0.2:2s:30");
    let (rest, ms) = s.rsplit_once(':').ok_or_else(err)?;
    let (rate, dur) = parse_freeze_random(rest).map_err(|_| err())?;
    let ms = ms
        .trim()
        .trim_end_matches("ms")
        .parse()
        .map_err(|_| err())?;
    Ok((rate, dur, ms))
}

/// How the clock treats an agent that stops answering.
#[derive(Args, Clone, Debug)]
pub struct StallArgs {
    /// An agent silent this long is stalled: a `stall` event (default: 1 s in lockstep
    /// and fast, 5 steps in realtime).
    #[arg(long, value_name = "T", value_parser = timeout_arg)]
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

/// Whether a realtime run runs the machine-stall probe.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum ProbeArg {
    /// On when the run may use SCHED_FIFO 99, and in realtime mode.
    #[default]
    Auto,
    On,
    Off,
}

/// What a run records to explain its misses: the probe and a timeline trace.
#[derive(Args, Clone, Debug, Default)]
pub struct TimingArgs {
    /// Realtime: one thread per CPU at SCHED_FIFO 99 that wakes every 1 ms (as
    /// `cyclictest -t -a`): a miss inside a longer stall of the machine is the
    /// machine's. auto: on when SCHED_FIFO 99 is allowed.
    #[arg(long, value_enum, default_value = "auto")]
    pub probe: ProbeArg,
    /// Write trace.json, a timeline for the Perfetto UI, of a window of the run: `worst`
    /// (the 5 worst steps with 2 either side; the default), `worst:K`, `8s..12s`, `all`.
    #[arg(long, value_name = "WINDOW", num_args = 0..=1, default_missing_value = "worst")]
    pub trace: Option<TraceWindow>,
    /// Stop the run at the first step that breaks RULE, keep its files and (unless
    /// --trace says otherwise) the trace of its worst steps, and exit 1, as cyclictest
    /// -b: `step > 25ms` (a step's latency) or `misses > N` (late states in all).
    #[arg(long, value_name = "RULE")]
    pub break_on: Option<BreakOn>,
}

impl TimingArgs {
    /// The trace to keep: `--trace`'s, or the worst steps' when a break may stop the
    /// run (the step that broke it is among them).
    pub fn trace(&self) -> Option<TraceWindow> {
        self.trace.or(self
            .break_on
            .map(|_| TraceWindow::Worst { k: 5, around: 2 }))
    }
}

/// Whether a run replays its journal at its end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum CheckArg {
    /// When the swarm is small enough for the replay to take seconds.
    #[default]
    Auto,
    On,
    Off,
}

impl CheckArg {
    /// The most agents² × steps `auto` replays.
    pub const AUTO_MAX: u64 = 20_000_000;

    /// Whether a run of `agents` agents and `steps` steps checks its journal.
    pub fn wanted(self, agents: usize, steps: u64) -> bool {
        match self {
            CheckArg::On => true,
            CheckArg::Off => false,
            CheckArg::Auto => (agents as u64).pow(2).saturating_mul(steps) <= Self::AUTO_MAX,
        }
    }
}

impl TimingArgs {
    /// Whether the probe runs, in `mode`; `on` where the machine refuses SCHED_FIFO 99,
    /// or outside realtime, is an error that says so.
    pub fn probe(&self, mode: Mode) -> Result<bool> {
        let fifo = || swarmrt_runtime::probe::Probe::allowed();
        match self.probe {
            ProbeArg::Off => Ok(false),
            ProbeArg::Auto => Ok(mode == Mode::Realtime && fifo()),
            ProbeArg::On if mode != Mode::Realtime => Err(InputError::range(
                "--probe",
                "on",
                "only a realtime run has deadlines (add --mode realtime, or drop --probe)",
            )
            .into()),
            ProbeArg::On => {
                RtSettings {
                    priority: Some(swarmrt_runtime::probe::PRIORITY),
                    ..RtSettings::default()
                }
                .check("--probe on: its threads at --priority", "--probe")?;
                Ok(true)
            }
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

/// `scenario` checked against the parameters `controller` declares (`[controller]` and
/// each `[[agent]]`'s `controller` table), with every one it does not set at its
/// default: what every process of a run reads, and what the run records.
pub fn with_controller(
    mut scenario: Scenario,
    controller: &ControllerFactory,
) -> Result<Scenario, InputError> {
    let input = |e: ParamError| match e {
        ParamError::OutOfRange {
            name,
            value,
            min,
            max,
        } => InputError::range(name, value, format!("must be in [{min}, {max}]")),
        other => InputError::Other(other.to_string()),
    };
    controller
        .check(&scenario.controller, "controller")
        .map_err(input)?;
    for o in &scenario.overrides {
        let prefix = format!("agent[id = {}].controller", o.id);
        controller.check(&o.controller, &prefix).map_err(input)?;
    }
    scenario.controller = controller.resolve(&scenario.controller);
    Ok(scenario)
}
