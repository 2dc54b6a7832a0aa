//! Where the clock's core puts what it measures.
//!
//! The core decides *what* is measured and when (a step's latency when its last state
//! is in, an interval boundary once a step); the shell decides how it is kept. In the
//! clock process that is `swarmrt_record::Latency`, whose HdrHistograms and interval
//! logs the shell writes at the end. Keeping the histograms behind this trait keeps
//! hdrhistogram and file writing out of the protocol crate. Misses are not measured
//! here: the core counts them (`ClockCore::late_states`).

use crate::miss::Breakdown;
use crate::report::{LatencyReport, Stage};

/// The clock core's latency sink.
pub trait Measure {
    /// For `agents` agents, with a deadline-miss budget of `budget_ns` (at most dt).
    fn new(agents: usize, budget_ns: u64) -> Self
    where
        Self: Sized;
    /// One value of `stage` (ns).
    fn record(&mut self, stage: Stage, ns: u64);
    /// Agent `id`'s own timing of one answer, from its stamps.
    fn record_agent(&mut self, id: usize, parts: &Breakdown);
    /// Agent `id` slept through a tick: `parts` time its next answer against that
    /// tick's publication. Recorded in the combined stages as well as the agent's own,
    /// so that every tick owed counts once (no coordinated omission).
    fn record_skipped(&mut self, id: usize, parts: &Breakdown);
    /// `count` live agents' states were not in even by the next tick.
    fn stale(&mut self, count: u64);
    /// The run's first tick is out at `now_ns`: interval logs begin.
    fn begin_intervals(&mut self, now_ns: u64);
    /// Close an interval if one is due at `now_ns` (once a step), or the last one.
    fn roll_interval(&mut self, now_ns: u64, last: bool);
    /// The largest step latency so far (ns).
    fn worst_step_ns(&self) -> u64;
    /// What summary.json records of the latency, with each agent's late states (the
    /// clock core counts those, once, in its miss tracker).
    fn report(&self, late_states: &[u64]) -> LatencyReport;
}
