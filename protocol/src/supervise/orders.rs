//! The supervisor core's vocabulary: what it is told at its start, the processes it
//! knows, the orders it queues for its shell, how an agent's exit reads, and where the
//! wind-down stands.

use crate::message::Control;
use crate::respawn::Failure;
use crate::timeouts::Timeouts;

#[cfg(doc)]
use super::SupervisorCore;

/// The exit code of a process that SIGKILL ended.
pub const KILLED: i32 = 128 + 9;

/// A process of a run, as the supervisor knows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Child {
    Clock,
    Agent(usize),
    Bridge(u32),
}

/// A signal the core asks the shell to send.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sig {
    Term,
    Kill,
}

/// What the core asks the shell to do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Order {
    /// Send this control message to the clock.
    Tell(Control),
    /// Start this child again; report with [`SupervisorCore::started`] (or leave it).
    Restart { child: Child, rejoin: bool },
    /// Signal process `pid`.
    Signal { pid: u32, sig: Sig },
    /// Show that agent `id` (process `pid`) exited with `code` on its own; a new
    /// process starts `respawn_ns` later if the run respawns agents.
    AgentDied {
        id: usize,
        pid: u32,
        code: i32,
        respawn_ns: Option<u64>,
    },
    /// Show that the bridge of `host` exited with `code`: a partition, healed by a new one.
    BridgeDied { host: u32, pid: u32, code: i32 },
    /// Show that the run failed as it went on, and stops (see
    /// [`SupervisorCore::failure`]): a process given up, or a stuck clock.
    Failed(Failure),
    /// The clock has shown no sign of life for `silent_ns`: look at process `pid` and
    /// answer with [`SupervisorCore::clock_stuck`].
    InspectClock { pid: u32, silent_ns: u64 },
}

/// How an agent's exit reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentExit {
    /// SIGKILLed by a kill the scenario schedules: the clock did it, and knows.
    Scheduled,
    /// Exited with 0, or during a stop: nothing to report.
    Quiet,
    /// Died on its own, or killed by someone else: show it.
    Died,
}

/// The rule behind [`AgentExit`]: a SIGKILL of an agent with a scheduled kill is the
/// clock's; any other non-zero exit outside a stop is news.
pub fn classify(code: i32, scheduled: bool, stopping: bool) -> AgentExit {
    if code == KILLED && scheduled {
        AgentExit::Scheduled
    } else if code == 0 || stopping {
        AgentExit::Quiet
    } else {
        AgentExit::Died
    }
}

/// Where the wind-down stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WindDown {
    /// Wait for exits until `until`, then call [`SupervisorCore::wind_down`] again.
    Wait { until: crate::time::Nanos },
    /// Every process is gone, or the forced wait is over.
    Done,
}

/// What the supervisor of one run is told at its start.
#[derive(Clone, Debug, Default)]
pub struct SupervisorConfig {
    /// Restart a dead agent this long after its death (ns).
    pub respawn_ns: Option<u64>,
    /// SIGKILL the clock once the clock reports this step (fault injection).
    pub kill_clock_at_step: Option<u64>,
    /// Agents the scenario kills on schedule.
    pub scheduled_kills: Vec<usize>,
    /// The agents on other hosts than the clock's: the clock host's bridge is their
    /// only way to the clock.
    pub remote_agents: std::ops::Range<usize>,
    /// A clock whose beat has not moved for this long is stuck (0: never).
    pub clock_stuck_ns: u64,
    pub timeouts: Timeouts,
}
