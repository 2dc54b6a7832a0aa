//! What a person may see of a run while it goes, and the processes it is made of.

use std::time::Duration;

use swarmrt_protocol::supervise::{Child, Failure};
use swarmrt_protocol::Progress;

use crate::error::Error;

/// The processes of a run.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Pids {
    pub run: String,
    pub supervisor: u32,
    pub clock: u32,
    /// Agent id → its current process (a respawn replaces the dead one's).
    pub agents: std::collections::BTreeMap<usize, u32>,
    /// Host → its bridge's current process (runs over several hosts).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub bridges: std::collections::BTreeMap<u32, u32>,
    /// The process that forks the agents, when they are forked
    /// ([`crate::zygote`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zygote: Option<u32>,
}

/// What a person may want to see of a run while it goes. Every method has a default
/// that does nothing.
pub trait Observer {
    /// Every process has been started.
    fn started(&mut self, _pids: &Pids) {}
    /// The clock finished a step.
    fn progress(&mut self, _p: &Progress) {}
    /// Agent `id` (process `pid`) exited with `code` on its own (not a scheduled kill);
    /// a new process starts after `respawn` if the run respawns agents.
    fn agent_died(&mut self, _id: usize, _pid: u32, _code: i32, _respawn: Option<Duration>) {}
    /// Agent or bridge `child` was started again, as process `pid`.
    fn restarted(&mut self, _child: Child, _pid: u32) {}
    /// A respawn failed.
    fn respawn_failed(&mut self, _id: usize, _error: &Error) {}
    /// Ctrl-C (or SIGTERM): the run is stopping early.
    fn interrupted(&mut self) {}
    /// The bridge of `host` exited with `code` while the run went on: a partition.
    /// It is restarted.
    fn bridge_died(&mut self, _host: u32, _pid: u32, _code: i32) {}
    /// The run failed as it went on (a process that keeps dying at its start, a stuck
    /// clock): it stops, and fails.
    fn failed(&mut self, _failure: &Failure) {}
    /// The clock is gone; the run is winding down.
    fn finished(&mut self) {}
}

/// An observer that shows nothing.
pub struct Quiet;
impl Observer for Quiet {}
