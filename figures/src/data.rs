//! What the figures read of a run directory.

use std::collections::BTreeMap;
use std::path::Path;

use swarmrt_agents::DVec3;
use swarmrt_record::read_summary;
use swarmrt_record::schema::{self, MetricsRow};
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
    let mut paths: BTreeMap<u32, Vec<(f64, DVec3)>> = BTreeMap::new();
    let mut last_t = f64::NEG_INFINITY;
    for row in schema::read_trajectories(&dir.join("trajectories.csv"))? {
        paths.entry(row.id).or_default().push((row.t, row.p()));
        last_t = last_t.max(row.t);
    }
    let metrics = schema::read_metrics(&dir.join("metrics.csv"))?;
    let deaths = paths
        .iter()
        .filter_map(|(id, path)| {
            path.last()
                .filter(|(t, _)| *t < last_t)
                .map(|(t, p)| (*id, *t, *p))
        })
        .collect();
    Ok(RunData {
        name: summary.scenario.clone(),
        paths,
        metrics,
        deaths,
        path_length: summary.outcome.path_length,
        agents: summary.agents,
    })
}
