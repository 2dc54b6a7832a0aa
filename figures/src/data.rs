//! What the figures read of a run directory.

use std::collections::BTreeMap;
use std::path::Path;

use swarmrt_agents::DVec3;
use swarmrt_record::schema::{self, MetricsRow};
use swarmrt_record::{read_summary, Summary, Trace};
use swarmrt_scenario::InputError;

/// What the figures need of a run.
#[derive(Clone, Debug, Default)]
pub struct RunData {
    pub name: String,
    /// Positions by agent: (t, p).
    pub paths: BTreeMap<u32, Vec<(f64, DVec3)>>,
    pub metrics: Vec<MetricsRow>,
    /// Agents whose rows end before the run does: (id, t, position).
    pub deaths: Vec<(u32, f64, DVec3)>,
    pub path_length: f64,
    pub agents: usize,
}

/// Loads trajectories.csv, metrics.csv and summary.json of a run directory.
pub fn load(dir: &Path) -> Result<RunData, InputError> {
    let summary = read_summary(dir)?;
    let mut trace = Trace::default();
    for row in schema::read_trajectories(&dir.join("trajectories.csv"))? {
        trace
            .paths
            .entry(row.id)
            .or_default()
            .push((row.t, row.p()));
    }
    trace.metrics = schema::read_metrics(&dir.join("metrics.csv"))?;
    Ok(RunData::new(&summary, trace))
}

impl RunData {
    /// A run from its summary and what it recorded (read back from its files, or kept
    /// in memory while they were written).
    pub fn new(summary: &Summary, trace: Trace) -> RunData {
        let Trace { paths, metrics } = trace;
        let last_t = paths
            .values()
            .filter_map(|p| p.last().map(|(t, _)| *t))
            .fold(f64::NEG_INFINITY, f64::max);
        let deaths = paths
            .iter()
            .filter_map(|(id, path)| {
                path.last()
                    .filter(|(t, _)| *t < last_t)
                    .map(|(t, p)| (*id, *t, *p))
            })
            .collect();
        RunData {
            name: summary.scenario.clone(),
            paths,
            metrics,
            deaths,
            path_length: summary.outcome.path_length,
            agents: summary.agents,
        }
    }
}
