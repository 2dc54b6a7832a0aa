//! What a run leaves behind, and nothing else: every file of a run directory is defined,
//! written and read here, whichever engine produced it.
//!
//! - [`metrics`]: docs/model.md's per-step metrics and the run outcome built from them;
//! - [`schema`]: the CSV schemas (trajectories.csv, metrics.csv), for writers and readers;
//! - [`files`]: the run directory and its step-by-step writer;
//! - [`summary`]: summary.json, typed;
//! - [`event`]: events.jsonl, one typed line per event;
//! - [`misses`]: misses.csv, one row per deadline miss with its parts and cause;
//! - [`journal`]: journal.txt, what a replay needs of the run beyond its scenario;
//! - [`latency`]: the HdrHistograms of the step stages and their files;
//! - [`recorder`]: the writer thread that keeps file I/O off the step loop;
//! - [`plotted`]: what the run's own figures draw, kept in memory as it is written;
//! - [`timeline`]: trace.json, a window of a run for the Perfetto UI;
//! - [`audit`]: whether a run directory explains every row it lacks;
//! - [`safe`]: how every file here is opened, so that no other user can redirect one.

pub mod audit;
pub mod event;
pub mod files;
pub mod hlog;
pub mod journal;
pub mod latency;
pub mod metrics;
pub mod misses;
pub mod plotted;
pub mod recorder;
pub mod safe;
pub mod schema;
pub mod summary;
pub mod tap;
pub mod timeline;

pub use event::{Change, Detection, Event, EventRecord, Refusal};
pub use files::{
    check_out_dir, create_run_dir, default_run_dir, prepare_dir, write_resolved_scenario, RunEnd,
    RunWriter, TrajectoryHash,
};
pub use latency::{Latency, LatencyReport, Stage};
pub use metrics::{AgentRow, Outcome, OutcomeAcc, StepMetrics};
pub use plotted::Plotted;
pub use recorder::Recorder;
pub use summary::{
    read_summary, recover_summary, write_summary, FaultReport, JournalReport, Machine,
    MarginReport, ProcessReport, RealtimeSettings, ReplayReport, Summary,
};
