//! What happened to the roster or the deadline: one [`Event`] per thing, which the
//! recorder writes as one line of events.jsonl (`swarmrt_record::event`).
//!
//! Every line carries `event` (the kind), `wall_ns` (CLOCK_MONOTONIC when the clock saw
//! it) and, for events tied to a step, `step` and its sim time `t`. A key means the
//! same in every event: `detection_ms` is always death → roster update.

use serde::{Deserialize, Serialize};

/// Who noticed that an agent was gone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Detection {
    /// The clock killed it (a scheduled kill): known at once.
    Scheduled,
    /// The supervisor reaped its process.
    Supervisor,
    /// Its process is gone (an agent started by hand, which no supervisor reaps).
    PidGone,
    /// It published a state that is not finite; the clock killed it.
    Faulty,
    /// It stalled past the stall timeout under `--stall-policy drop`.
    Stalled,
    /// Its host was cut off: the bridge of its host is gone.
    Partition,
    /// Its law failed (an exception in a Python law); the clock killed it.
    LawError,
}

/// Why the clock refused a sample or a control message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refusal {
    /// It did not carry the run's secret: not a process of this run's supervisor.
    WrongToken,
    /// Another process already is this agent.
    DuplicateAgent,
}

/// How the roster changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Change {
    Left,
    Joined,
}

/// One thing that happened during a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// Agents that never announced themselves within the start-up timeout.
    StartupTimeout { missing: Vec<usize> },
    /// The clock SIGKILLed an agent (a scheduled kill), before the tick of `step`.
    Kill { agent: usize, pid: u32, step: u64 },
    /// An agent was found gone and leaves the roster from `step`. `detection_ms`: from
    /// its death (or kill) to this event, when the death time is known.
    DeathDetected {
        agent: usize,
        pid: u32,
        detected_by: Detection,
        step: u64,
        detection_ms: Option<f64>,
    },
    /// The supervisor reaped an agent the clock had already killed: `exit_ms` from the
    /// kill to the reaped exit.
    ExitConfirmed {
        agent: usize,
        step: u64,
        exit_ms: f64,
    },
    /// The roster changed at `step`; `epoch` counts the changes, `live` the agents in it.
    RosterChange {
        agent: usize,
        change: Change,
        step: u64,
        epoch: u64,
        live: usize,
    },
    /// The supervisor restarted a dead agent as process `pid`.
    Respawn { agent: usize, pid: u32, step: u64 },
    /// A respawned agent's first sample arrived: it is back in the roster from `step`.
    Rejoin { agent: usize, pid: u32, step: u64 },
    /// A sample claiming to be agent `agent`, from process `pid`, was refused (logged
    /// once per process); the trajectory never sees it.
    Refused {
        agent: usize,
        pid: u32,
        reason: Refusal,
    },
    /// A control message without the run's secret was refused.
    ControlRefused { pid: u32 },
    /// Agent `agent` published a non-finite state at `step`: no neighbour perceives it,
    /// and it leaves the roster.
    Faulty { agent: usize, pid: u32, step: u64 },
    /// Agent `agent`'s law failed at `step` (an exception in a Python law): it leaves
    /// the roster and is killed. `error`: the law's traceback, with file and line,
    /// when the agent's host is the clock's (the agent leaves it in the run directory).
    LawError {
        agent: usize,
        pid: u32,
        step: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        error: Option<String>,
    },
    /// Agent `agent` has not answered the tick of `step` for `waited_ms`.
    Stall {
        agent: usize,
        step: u64,
        waited_ms: f64,
    },
    /// A stalled agent answered again (`stalled_ms` after its stall began).
    StallEnd {
        agent: usize,
        step: u64,
        stalled_ms: f64,
    },
    /// Freeze (injected): the clock froze agent `agent` (SIGSTOP) at the boundary of
    /// `step`, for `duration_ms` of wall time.
    Freeze {
        agent: usize,
        step: u64,
        duration_ms: f64,
    },
    /// The freeze is over: the clock let agent `agent` go on (SIGCONT), during
    /// the gather of `step`.
    Thaw { agent: usize, step: u64 },
    /// Injected slowness: agent `agent` burns `extra_ms` more compute in each of
    /// `steps` steps from `step`.
    Slow {
        agent: usize,
        step: u64,
        steps: u64,
        extra_ms: f64,
    },
    /// The run ended early: `reason`.
    RunFailed { reason: String },
    /// `--break-on`: step `step` broke `rule` (`why` says how); the run stops there.
    Break {
        rule: String,
        step: u64,
        why: String,
    },
    /// Realtime: the agent's state of step `step + 1` was not in by the deadline of the
    /// tick of `step`; its neighbours perceive its previous (stale) sample.
    DeadlineMiss { agent: usize, step: u64 },
    /// Agent `agent` stayed in the roster, but rows `step .. step + rows` were written
    /// without it: its states for them came too late, or never (docs/model.md, Rows).
    RowsLost { agent: usize, step: u64, rows: u64 },
}

impl Event {
    /// The step the event belongs to, if any.
    pub fn step(&self) -> Option<u64> {
        match self {
            Event::StartupTimeout { .. }
            | Event::ControlRefused { .. }
            | Event::Refused { .. }
            | Event::RunFailed { .. } => None,
            Event::Faulty { step, .. }
            | Event::LawError { step, .. }
            | Event::Stall { step, .. }
            | Event::StallEnd { step, .. }
            | Event::Freeze { step, .. }
            | Event::Thaw { step, .. }
            | Event::Slow { step, .. } => Some(*step),
            Event::Kill { step, .. }
            | Event::DeathDetected { step, .. }
            | Event::ExitConfirmed { step, .. }
            | Event::RosterChange { step, .. }
            | Event::Respawn { step, .. }
            | Event::Rejoin { step, .. }
            | Event::DeadlineMiss { step, .. }
            | Event::RowsLost { step, .. }
            | Event::Break { step, .. } => Some(*step),
        }
    }
}

/// One line of events.jsonl: the event, its sim time and when it was seen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    #[serde(flatten)]
    pub event: Event,
    /// Sim time of the event's step (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// CLOCK_MONOTONIC (ns) when the clock saw it.
    pub wall_ns: u64,
}

impl EventRecord {
    pub fn new(event: Event, dt: f64, wall_ns: u64) -> Self {
        let t = event.step().map(|s| swarmrt_scenario::step_time(s, dt));
        EventRecord { event, t, wall_ns }
    }
}
