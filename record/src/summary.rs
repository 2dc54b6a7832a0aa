//! summary.json: what a run was and how it went, as one typed struct.
//!
//! Every engine writes the same base fields; a multi-process run adds a
//! [`ProcessReport`] (mode, pace, latency, faults) flattened beside them, and a run
//! whose clock died records the `fault` that ended it.

use std::io;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use swarmrt_scenario::{InputError, Scenario};

pub use swarmrt_protocol::report::{FaultReport, ProcessReport, RealtimeSettings};

use crate::metrics::{AgentRow, Outcome, OutcomeAcc};
use crate::schema;

/// summary.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    /// Which engine ran it: `simulate`, or `run <mode>`.
    pub engine: String,
    /// The controller's name ([`swarmrt_agents::Controller::name`]).
    pub controller: String,
    /// The controller's own parameters, resolved (the scenario's `[controller]`).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub controller_params: std::collections::BTreeMap<String, f64>,
    /// False when the run was interrupted (Ctrl-C) or lost its clock.
    pub completed: bool,
    pub agents: usize,
    /// K: the last step index (the run has K + 1 recorded steps when complete).
    pub steps: u64,
    /// The last step actually recorded.
    pub last_step: Option<u64>,
    pub dt: f64,
    pub seed: u64,
    #[serde(flatten)]
    pub outcome: Outcome,
    pub trajectory_sha256: String,
    /// What the processes of a multi-process run measured.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub process: Option<ProcessReport>,
    /// Why the run ended early, when it did not end by itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
    /// The machine the run ran on.
    #[serde(default)]
    /// Read also as `host`, the key of summaries written before it was named for
    /// what it is (a run has hosts of its own: `--hosts K`).
    #[serde(alias = "host")]
    pub machine: Machine,
    /// A multi-process run's journal (journal.txt): its size, and whether it replays to
    /// the run's own trajectory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub journal: Option<JournalReport>,
    /// A replay's run directory: what it replayed, and with what changed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayReport>,
    /// A run with delay: how close its delay is to the predicted critical one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin: Option<MarginReport>,
}

/// A run's delay beside its law's predicted critical delay (`swarmrt margin`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarginReport {
    /// The largest delay of the run's agents (s).
    pub tau: f64,
    /// The predicted critical delay (s); absent when there is no crossing up to
    /// `max_delay`, or no prediction (`unknown` says why).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau_c: Option<f64>,
    /// tau / tau_c.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    /// The delays searched (s).
    pub max_delay: f64,
    /// Why there is no prediction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unknown: Option<String>,
}

/// A run's journal, as summary.json reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JournalReport {
    /// journal.txt's size, and its records (the header and the end aside).
    pub bytes: u64,
    pub records: u64,
    /// bytes over the ticks run.
    pub bytes_per_step: f64,
    /// Whether the journal replays to `trajectory_sha256`; absent when the run did not
    /// check (`swarmrt run --check-replay off`, or a swarm too large for `auto`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replays: Option<bool>,
    /// Ticks agents took that the clock never heard of (the journal's `lost` records: a
    /// full queue dropped every answer to them). A run with any cannot be replayed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lost_ticks: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// What a replay's run directory is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    /// The run directory replayed.
    pub of: String,
    /// What the replay changed, as given (`params.theta=0`, `controller=mine`); empty
    /// for a plain replay.
    pub what_if: Vec<String>,
    /// The replayed run's `trajectory_sha256`.
    pub original_sha256: String,
    /// Whether this replay's trajectory equals the original's, bit for bit.
    pub matches: bool,
}

/// The machine a run ran on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// The kernel release (`uname -r`).
    pub kernel: String,
    /// The CPU model, as /proc/cpuinfo names it.
    pub cpu: String,
    /// CPUs this process may run on.
    pub cores: usize,
}

impl Machine {
    /// This machine (fields it cannot read stay empty).
    pub fn this() -> Machine {
        let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
        let cpu = read("/proc/cpuinfo")
            .lines()
            .find_map(|l| {
                l.strip_prefix("model name")?
                    .split_once(':')
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_default();
        Machine {
            kernel: read("/proc/sys/kernel/osrelease").trim().to_string(),
            cpu,
            cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
        }
    }
}

/// Writes `summary.json` atomically (write, then rename), so a reader never sees half.
pub fn write_summary(dir: &Path, summary: &Summary) -> io::Result<()> {
    let mut text = serde_json::to_string_pretty(summary).map_err(io::Error::other)?;
    text.push('\n');
    crate::safe::write_whole(&dir.join("summary.json"), text.as_bytes())
}

/// Reads a run directory's summary.json.
pub fn read_summary(dir: &Path) -> Result<Summary, InputError> {
    let path = dir.join("summary.json");
    let text = crate::safe::read_to_string(&path, crate::safe::SMALL_FILE).map_err(|source| {
        InputError::Read {
            path: path.clone(),
            source,
        }
    })?;
    serde_json::from_str(&text).map_err(|e| InputError::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Cuts a torn last line (a writer killed mid-write) off a file.
fn cut_torn_line(path: &Path) -> io::Result<()> {
    let text = crate::safe::read(path, crate::safe::LARGE_FILE).unwrap_or_default();
    if !text.is_empty() && !text.ends_with(b"\n") {
        let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        crate::safe::write_whole(path, &text[..keep])?;
    }
    Ok(())
}

/// Rebuilds summary.json from the run files of a run whose clock died before writing
/// it: every complete step of trajectories.csv and metrics.csv counts, and a torn last
/// line (if any) is cut off first.
pub fn recover_summary(
    dir: &Path,
    scenario: &Scenario,
    engine: &str,
    controller: &str,
    fault: &str,
) -> io::Result<Summary> {
    cut_torn_line(&dir.join("trajectories.csv"))?;
    cut_torn_line(&dir.join("metrics.csv"))?;
    let mut outcome = OutcomeAcc::new(scenario.steps(), scenario.dt);
    let mut last_step = None;
    // Files that cannot be read back recover as an empty run.
    let rows = schema::read_trajectories(&dir.join("trajectories.csv")).unwrap_or_default();
    let mut frames: std::collections::BTreeMap<u64, Vec<AgentRow>> = Default::default();
    for r in rows {
        frames.entry(r.step).or_default().push(r.frame());
    }
    for row in schema::read_metrics(&dir.join("metrics.csv")).unwrap_or_default() {
        let step_frames = frames.get(&row.step).map_or(&[][..], |f| &f[..]);
        outcome.add(row.step, &row.metrics(), step_frames);
        last_step = Some(row.step);
    }
    let bytes = crate::safe::read(&dir.join("trajectories.csv"), crate::safe::LARGE_FILE)
        .unwrap_or_default();
    let summary = Summary {
        scenario: scenario.name.clone(),
        engine: engine.to_string(),
        controller: controller.to_string(),
        controller_params: scenario.controller.clone(),
        completed: false,
        agents: scenario.agents,
        steps: scenario.steps(),
        last_step,
        dt: scenario.dt,
        seed: scenario.seed,
        outcome: outcome.outcome(),
        trajectory_sha256: hex(&Sha256::digest(&bytes)),
        process: None,
        fault: Some(fault.to_string()),
        machine: Machine::this(),
        journal: None,
        replay: None,
        margin: None,
    };
    write_summary(dir, &summary)?;
    Ok(summary)
}

/// Lower-case hex of a digest.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
