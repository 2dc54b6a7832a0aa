//! What the figures read of a run directory.

use std::collections::BTreeMap;
use std::path::Path;

use swarmrt_agents::DVec3;
use swarmrt_record::schema::{self, MetricsRow};
use swarmrt_record::{read_summary, Plotted, Summary};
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
    pub dt: f64,
    /// The times at which the set of agents in the rows differs from the step before
    /// (a death, a rejoin, a row lost): the centroid of the rows jumps there, though
    /// the flock did not move.
    pub changes: Vec<f64>,
}

/// Loads trajectories.csv, metrics.csv and summary.json of a run directory.
pub fn load(dir: &Path) -> Result<RunData, InputError> {
    let summary = read_summary(dir)?;
    let mut plotted = Plotted::default();
    for row in schema::read_trajectories(&dir.join("trajectories.csv"))? {
        plotted
            .paths
            .entry(row.id)
            .or_default()
            .push((row.t, row.p()));
    }
    plotted.metrics = schema::read_metrics(&dir.join("metrics.csv"))?;
    Ok(RunData::new(&summary, plotted))
}

impl RunData {
    /// A run from its summary and what it recorded (read back from its files, or kept
    /// in memory while they were written).
    pub fn new(summary: &Summary, plotted: Plotted) -> RunData {
        let Plotted { paths, metrics } = plotted;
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
        let changes = roster_changes(&paths, summary.dt);
        RunData {
            name: summary.scenario.clone(),
            paths,
            metrics,
            deaths,
            path_length: summary.outcome.path_length,
            agents: summary.agents,
            dt: summary.dt,
            changes,
        }
    }
}

/// The step of time `t` (rows are at t = k dt).
fn step_of(t: f64, dt: f64) -> u64 {
    (t / dt).round() as u64
}

/// The times at which the rows' set of agents changes (see [`RunData::changes`]).
fn roster_changes(paths: &BTreeMap<u32, Vec<(f64, DVec3)>>, dt: f64) -> Vec<f64> {
    // Per step, the agents in its rows as a count and a sum of id hashes: equal for
    // two steps only when the sets are (a collision would need two different sets of
    // the same size whose hashes sum alike).
    let mut sets: BTreeMap<u64, (f64, usize, u64)> = BTreeMap::new();
    if dt.is_nan() || dt <= 0.0 {
        return Vec::new();
    }
    for (id, path) in paths {
        let h = u64::from(*id)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
        for (t, _) in path {
            let e = sets.entry(step_of(*t, dt)).or_insert((*t, 0, 0));
            e.1 += 1;
            e.2 = e.2.wrapping_add(h);
        }
    }
    let mut changes = Vec::new();
    let mut prev: Option<(u64, usize, u64)> = None;
    for (step, (t, n, h)) in sets {
        if prev.is_some_and(|(k, pn, ph)| k.saturating_add(1) != step || (pn, ph) != (n, h)) {
            changes.push(t);
        }
        prev = Some((step, n, h));
    }
    changes
}

/// `path` cut where a step is missing: a line drawn across the gap would show a motion
/// nobody recorded.
pub fn segments(path: &[(f64, DVec3)], dt: f64) -> Vec<&[(f64, DVec3)]> {
    if dt.is_nan() || dt <= 0.0 || path.is_empty() {
        return vec![path].into_iter().filter(|p| !p.is_empty()).collect();
    }
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..path.len() {
        if step_of(path[i].0, dt) != step_of(path[i - 1].0, dt).saturating_add(1) {
            out.push(&path[start..i]);
            start = i;
        }
    }
    out.push(&path[start..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(steps: &[u64]) -> Vec<(f64, DVec3)> {
        steps
            .iter()
            .map(|&k| (k as f64 * 0.02, DVec3::ZERO))
            .collect()
    }

    #[test]
    fn a_path_is_cut_where_its_steps_are_missing() {
        let p = path(&[0, 1, 2, 5, 6, 9]);
        let lens: Vec<usize> = segments(&p, 0.02).iter().map(|s| s.len()).collect();
        assert_eq!(lens, [3, 2, 1]);
        assert!(segments(&[], 0.02).is_empty());
    }

    #[test]
    fn the_rows_change_where_an_agent_leaves_or_comes_back() {
        let mut paths = BTreeMap::new();
        paths.insert(0, path(&[0, 1, 2, 3, 4, 5]));
        // Agent 1 has no rows for steps 2 and 3.
        paths.insert(1, path(&[0, 1, 4, 5]));
        let changes = roster_changes(&paths, 0.02);
        let steps: Vec<u64> = changes.iter().map(|t| step_of(*t, 0.02)).collect();
        assert_eq!(steps, [2, 4]);
    }
}
