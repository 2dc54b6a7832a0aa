//! A tap on the recorder thread: what it writes, handed also to someone who watches the
//! run as it goes (the live page), on the recorder's thread, never the step loop's.

use crate::event::EventRecord;
use crate::metrics::{AgentRow, StepMetrics};
use crate::misses::Miss;
use swarmrt_protocol::journal::Record;

/// Told of each thing the recorder has written, in the order it wrote them. A tap that
/// is slow slows the recorder (whose queue then fills), so one does little work here
/// and hands the rest to its own threads.
pub trait Tap: Send {
    /// Step `step`'s rows were written, with their metrics.
    fn step(&mut self, _step: u64, _frames: &[AgentRow], _metrics: &StepMetrics) {}
    /// An event was written to events.jsonl.
    fn event(&mut self, _event: &EventRecord) {}
    /// A row was written to misses.csv.
    fn miss(&mut self, _miss: &Miss) {}
    /// A record was written to journal.txt.
    fn journal(&mut self, _record: &Record) {}
}
