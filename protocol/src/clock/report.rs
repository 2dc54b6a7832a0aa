//! What the clock reports: progress after each step, and the run's process report.

use crate::report::{FaultReport, ProcessReport, RealtimeSettings};
use crate::time::Nanos;

use super::{ClockCore, Measure};
use crate::message::Progress;

impl<M: Measure> ClockCore<M> {
    /// The progress report after a step, with the newest recorded `gamma`.
    pub fn progress(&self, step: u64, gamma: f64) -> Progress {
        Progress {
            step: step.min(self.cfg.last),
            gamma,
            misses: self.misses.late_total(),
            worst_step_ns: self.latency.worst_step_ns(),
            first_tick_ns: self.started.map_or(0, Nanos::as_ns),
            live: self.roster.live() as u32,
            _pad: 0,
        }
    }

    /// Each agent's late states so far (explained, or still waiting for their cause).
    pub fn late_states(&self) -> Vec<u64> {
        self.misses.late_states()
    }

    /// Late states so far, over all agents: the run's deadline misses.
    pub fn deadline_misses(&self) -> u64 {
        self.misses.late_total()
    }

    /// Whether the run went to its last step.
    pub fn completed(&self) -> bool {
        self.completed
    }

    /// Wall time lost to stalls, those still going at the end included.
    fn stalled_s(&self) -> f64 {
        self.stalls.lost_ns(self.ended) as f64 / 1e9
    }

    /// What summary.json records of the processes of run `run`.
    pub fn report(&self, run: &str) -> ProcessReport {
        let wall_ns = self.started.map_or(0, |t0| self.ended.since(t0));
        let wall_s = wall_ns as f64 / 1e9;
        let steps_per_s = if wall_s > 0.0 {
            self.ran as f64 / wall_s
        } else {
            0.0
        };
        let mut det = self.detection_ms.clone();
        det.sort_by(f64::total_cmp);
        ProcessReport {
            mode: self.cfg.mode,
            run: run.to_string(),
            wall_s,
            steps_per_s,
            realtime_factor: steps_per_s * self.cfg.dt,
            startup_s: self.startup_ns as f64 / 1e9,
            live_at_end: self.roster.live(),
            roster_epoch: self.roster.epoch(),
            latency: self.latency.report(&self.misses.late_states()),
            faults: FaultReport {
                detection_ms_max: det.last().copied(),
                detection_ms_p50: det.get(det.len() / 2).copied(),
                rows_lost: self.rows.lost(),
                stalled_s: self.stalled_s(),
                ..self.faults.clone()
            },
            realtime: RealtimeSettings {
                budget_ms: self.cfg.budget_ns as f64 / 1e6,
                ..RealtimeSettings::default()
            },
            misses: self.misses.analysis().clone().finished(),
            probe: None,
            broke: self.broke.clone(),
        }
    }
}
