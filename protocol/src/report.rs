//! What a run reports of itself, as plain data: the latency stages and their figures,
//! the faults counted, and the part of summary.json that only a multi-process run has.
//! The cores fill these in; `swarmrt-record` writes them.

use serde::{Deserialize, Serialize};
use swarmrt_scenario::Mode;

/// The stages, in report order. The first four are the parts of one state's way
/// (they add up to it); `response` is the agent's own share, `step` the whole loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Wake = 0,
    Compute = 1,
    Send = 2,
    Collect = 3,
    Response = 4,
    Step = 5,
    TickJitter = 6,
    NetworkTick = 7,
    NetworkState = 8,
}

impl Stage {
    pub const ALL: [Stage; 9] = [
        Stage::Wake,
        Stage::Compute,
        Stage::Send,
        Stage::Collect,
        Stage::Response,
        Stage::Step,
        Stage::TickJitter,
        Stage::NetworkTick,
        Stage::NetworkState,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Wake => "wake",
            Stage::Compute => "compute",
            Stage::Send => "send",
            Stage::Collect => "collect",
            Stage::Response => "response",
            Stage::Step => "step",
            Stage::TickJitter => "tick_jitter",
            Stage::NetworkTick => "network_tick",
            Stage::NetworkState => "network_state",
        }
    }

    /// From what to what the stage measures.
    /// A figure panel's title: what [`Stage::describe`] says, in a few words.
    pub fn headline(self) -> &'static str {
        match self {
            Stage::Wake => "tick out -> agent awake",
            Stage::Compute => "perceive, control, integrate",
            Stage::Send => "compute done -> state to iceoryx2",
            Stage::Collect => "state sent -> the clock has it",
            Stage::Response => "the agent's own, tick out -> state sent",
            Stage::Step => "tick out -> the last state in",
            Stage::TickJitter => "tick out - its deadline",
            Stage::NetworkTick => "tick, bridge in -> bridge out",
            Stage::NetworkState => "state, bridge in -> bridge out",
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Stage::Wake => "tick published -> the agent has woken and read it (less network_tick)",
            Stage::Compute => {
                "the agent's perceive -> control -> integrate (with a slow window's extra work)"
            }
            Stage::Send => "the agent's compute done -> its state handed to iceoryx2",
            Stage::Collect => {
                "state handed over -> the clock has it (the clock collects once the last state is in: waiting for the slowest agent shows here; less network_state)"
            }
            Stage::Response => {
                "the agent's own time: tick published -> its state handed over (wake + compute + send)"
            }
            Stage::Step => "tick published -> the last live agent's state is in",
            Stage::TickJitter => "the tick's publish time - its scheduled deadline",
            Stage::NetworkTick => {
                "another host's tick: clock host's bridge in -> agent host's bridge out"
            }
            Stage::NetworkState => {
                "another host's state: agent host's bridge in -> clock host's bridge out"
            }
        }
    }
}

/// The figures of one histogram, in µs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageStats {
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// What summary.json holds of the latency.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    pub budget_us: f64,
    /// step p99 ÷ dt.
    pub step_p99_budget_share: f64,
    pub deadline_misses: u64,
    /// Steps whose latency (tick → last state in) exceeded the budget, in any mode (to
    /// the histogram's 3 significant digits).
    #[serde(default)]
    pub steps_over_budget: u64,
    /// Realtime: states of live agents not in even by the next tick, which carried
    /// their previous sample instead (the neighbours perceive it one step older than in
    /// lockstep). A miss of the budget alone changes no trajectory; this does.
    #[serde(default)]
    pub stale_samples: u64,
    pub stages: std::collections::BTreeMap<String, StageStats>,
    /// The agents that stand out, by their own timing (see [`WorstAgents`]).
    #[serde(default)]
    pub worst_agents: WorstAgents,
}

/// One agent's own timing: its response (tick published → its state handed over) and
/// two of its parts, from its own stamps.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentTiming {
    pub agent: usize,
    pub misses: u64,
    pub response_p99_us: f64,
    pub wake_p99_us: f64,
    pub compute_p99_us: f64,
}

/// The agents that stand out: up to 5 by deadline misses and up to 5 by their own
/// response p99, beside the median agent's response p99 to set them against.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WorstAgents {
    pub by_misses: Vec<AgentTiming>,
    pub by_p99: Vec<AgentTiming>,
    pub median_response_p99_us: f64,
}

/// What the machine-stall probe saw: one thread per CPU at SCHED_FIFO 99 that asks to
/// wake every millisecond (as `cyclictest -t -a -p 99 -i 1000`). A late wake-up of a
/// thread nothing outranks is the machine stopping that CPU.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProbeReport {
    /// It ran at SCHED_FIFO 99 (false: refused, so it measured at the default policy,
    /// which says far less).
    pub fifo: bool,
    pub cpus: usize,
    pub wakeups: u64,
    /// The latest wake-up (ms), and each CPU's, CPU order.
    pub max_ms: f64,
    pub max_ms_per_cpu: Vec<f64>,
    pub mean_us: f64,
    /// Wake-ups later than 1 ms and than 10 ms.
    pub over_1ms: u64,
    pub over_10ms: u64,
}

/// The part of summary.json only a multi-process run has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub mode: Mode,
    pub run: String,
    /// Wall time from the first tick to the last (s).
    pub wall_s: f64,
    pub steps_per_s: f64,
    /// steps_per_s · dt: 1.0 is real time.
    pub realtime_factor: f64,
    /// From the clock's start (it is spawned first) to the first tick: how long every
    /// agent took to start and announce itself (s).
    #[serde(default)]
    pub startup_s: f64,
    pub live_at_end: usize,
    /// Roster changes over the run.
    pub roster_epoch: u64,
    pub latency: LatencyReport,
    pub faults: FaultReport,
    /// The real-time settings the run was given.
    #[serde(default)]
    pub realtime: RealtimeSettings,
    /// Realtime: the deadline misses' causes (misses.csv has one row each).
    #[serde(default)]
    pub misses: crate::miss::MissAnalysis,
    /// The machine-stall probe, when it ran.
    #[serde(default)]
    pub probe: Option<ProbeReport>,
    /// `--break-on`: the break that stopped the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub broke: Option<Broke>,
}

/// The real-time settings of a run (`--priority`, `--affinity`, `--mlockall`,
/// `--budget`), as cyclictest's `-p`, `-a`, `-m`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeSettings {
    /// The clock's SCHED_FIFO priority; null: the default policy (SCHED_OTHER).
    pub priority: Option<u8>,
    /// The agents' SCHED_FIFO priority; null: the default policy.
    pub agent_priority: Option<u8>,
    /// The CPUs the clock may run on (`0-1,3`); null: any.
    pub affinity: Option<String>,
    /// The CPUs the agents may run on; null: any.
    pub agent_affinity: Option<String>,
    /// Every process locked its memory (`mlockall`).
    pub mlockall: bool,
    /// A realtime state later than this after its tick was due is a deadline miss (ms).
    pub budget_ms: f64,
}

/// What the clock counted of faults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultReport {
    /// Kills the scenario scheduled, carried out by the clock.
    pub kills: u64,
    /// Agents that left the roster, whatever the cause: the kills, and the next four.
    pub deaths: u64,
    /// Agents whose process ended on its own or was killed from outside the run.
    #[serde(default)]
    pub died: u64,
    /// Agents cut off because the bridge between their host and the clock was gone.
    #[serde(default)]
    pub partitioned: u64,
    /// Agents taken out by `--stall-policy drop`.
    #[serde(default)]
    pub dropped: u64,
    pub respawns: u64,
    pub rejoins: u64,
    /// Death → roster update (ms), over the deaths the runtime had to notice (`died`;
    /// a kill, a partition or a fault is known at once).
    pub detection_ms_max: Option<f64>,
    pub detection_ms_p50: Option<f64>,
    /// Rows that could not be written (a sample never arrived).
    pub rows_lost: u64,
    /// Agents that published a non-finite state.
    #[serde(default)]
    pub faulty: u64,
    /// Agents whose law failed (an exception in a Python law): cause `law_error`.
    #[serde(default)]
    pub law_errors: u64,
    /// The first of them, in one line: the agent, the step, and what the law raised
    /// where (its whole traceback is in events.jsonl).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law_error: Option<String>,
    /// Samples or control messages refused (wrong secret, duplicate agent), counted once
    /// per process.
    #[serde(default)]
    pub refused: u64,
    /// Stalls: an agent silent past the stall timeout.
    #[serde(default)]
    pub stalls: u64,
    /// Wall time the run spent waiting on stalled agents (s).
    #[serde(default)]
    pub stalled_s: f64,
    /// Freezes carried out (`--freeze`, `[[fault]]` kind "freeze").
    #[serde(default)]
    pub frozen: u64,
    /// Steps in which an agent was told to burn extra compute (`--slow`).
    #[serde(default)]
    pub slow_steps: u64,
}

/// The break that stopped a run (`--break-on`): the rule, the step that broke it, and
/// how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Broke {
    pub rule: String,
    pub step: u64,
    pub why: String,
}
