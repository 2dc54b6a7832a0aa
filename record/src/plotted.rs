//! What a run's own figures draw, kept in memory while the run is recorded.
//!
//! The figures of a run directory are drawn from its CSVs (`swarmrt report` redraws any
//! run that way). Right after a run the same numbers are already in memory, and reading
//! them back cost 0.9 s of a 5.8 s `simulate nominal-fda --agents 1000` (234 MB of
//! trajectories.csv, on one core, after the run). A [`Plotted`] holds exactly what the
//! figures read of those files, with the values the files hold: each f64 is written in
//! its shortest form that reads back to itself, so what it holds equals what a reader of the
//! files gets, bit for bit.

use std::collections::BTreeMap;

use swarmrt_agents::DVec3;

use crate::metrics::{AgentRow, StepMetrics};
use crate::schema::MetricsRow;

/// Positions by agent and metrics by step, as trajectories.csv and metrics.csv have them.
#[derive(Clone, Debug, Default)]
pub struct Plotted {
    /// Agent id → (t, p) of every step it was recorded in.
    pub paths: BTreeMap<u32, Vec<(f64, DVec3)>>,
    /// metrics.csv's rows.
    pub metrics: Vec<MetricsRow>,
}

impl Plotted {
    /// Adds step `step` at time `t`: what the writer puts in both files.
    pub fn add(&mut self, step: u64, t: f64, agents: &[AgentRow], m: &StepMetrics) {
        for a in agents {
            self.paths.entry(a.id).or_default().push((t, a.p));
        }
        self.metrics.push(MetricsRow {
            step,
            t,
            gamma: m.gamma,
            dmin: m.dmin,
            dmean: m.dmean,
            dmax: m.dmax,
            cx: m.centroid.x,
            cy: m.centroid.y,
            cz: m.centroid.z,
            agents: Some(m.agents),
        });
    }
}
