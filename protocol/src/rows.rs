//! Row assembly: the clock turns the samples it gathered into the rows of the run files.
//!
//! Row r of agent j is (p, v) of its sample of step r and u of its sample of step r + 1
//! (the control applied from r to r + 1). A row waits for a live agent's late sample
//! for up to [`GRACE`] steps before it is written without that agent: that row is
//! lost, counted, and each run of lost rows of one agent is reported once (see
//! [`RowAssembler::take_gaps`]).

use std::collections::VecDeque;

use swarmrt_agents::{DVec3, Sample};

use crate::message::StateSample;
use crate::roster::Roster;

/// One agent's row of a step: its true state and the control it applied from k to k+1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentRow {
    pub id: u32,
    pub p: DVec3,
    pub v: DVec3,
    pub u: DVec3,
}

impl AgentRow {
    /// Agent `id`'s row of step r, from its samples of steps r (`at`) and r + 1
    /// (`next`): the state of r, and the control applied from r to r + 1, which the
    /// sample of r + 1 carries. The in-process engine builds its rows with it too.
    pub fn row(id: u32, at: &Sample, next: &Sample) -> Self {
        debug_assert_eq!(next.step, at.step + 1);
        AgentRow {
            id,
            p: at.p,
            v: at.v,
            u: next.u,
        }
    }
}

/// Steps a row may wait for a late sample.
pub const GRACE: u64 = 50;

/// The samples awaiting their rows.
#[derive(Clone, Debug)]
pub struct RowAssembler {
    /// Per agent, by step.
    pending: Vec<VecDeque<StateSample>>,
    next_row: u64,
    last: u64,
    lost: u64,
    /// Per agent, the run of lost rows under way: (first step, rows).
    open_gaps: Vec<Option<(u64, u64)>>,
    /// Runs of lost rows that ended: (agent, first step, rows).
    gaps: Vec<(usize, u64, u64)>,
}

impl RowAssembler {
    /// For `agents` agents and a run whose last step is `last`.
    pub fn new(agents: usize, last: u64) -> Self {
        RowAssembler {
            pending: vec![VecDeque::new(); agents],
            next_row: 0,
            last,
            lost: 0,
            open_gaps: vec![None; agents],
            gaps: Vec::new(),
        }
    }

    /// Keeps agent j's sample `w` for its rows.
    pub fn push(&mut self, j: usize, w: StateSample) {
        let q = &mut self.pending[j];
        q.push_back(w);
        while q.len() > (GRACE + 2) as usize {
            q.pop_front();
        }
    }

    /// Forgets agent j's samples (it rejoined: rows restart from its rejoin step).
    pub fn clear(&mut self, j: usize) {
        self.pending[j].clear();
    }

    /// Rows that could not be written (a sample never arrived).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// The runs of lost rows that ended since the last call: (agent, first step,
    /// rows). A run ends when its agent has a row again, leaves the rows, or the rows
    /// are flushed.
    pub fn take_gaps(&mut self) -> Vec<(usize, u64, u64)> {
        std::mem::take(&mut self.gaps)
    }

    fn close_gap(&mut self, j: usize) {
        if let Some((from, rows)) = self.open_gaps[j].take() {
            self.gaps.push((j, from, rows));
        }
    }

    fn find(q: &VecDeque<StateSample>, step: u64) -> Option<StateSample> {
        q.iter().find(|w| w.state.step == step).copied()
    }

    /// Every row up to `current` that is complete (or has waited long enough), as
    /// (step, frames in ascending id order); with `flush`, incomplete ones too.
    pub fn emit(
        &mut self,
        current: u64,
        flush: bool,
        roster: &Roster,
    ) -> Vec<(u64, Vec<AgentRow>)> {
        let mut out = Vec::new();
        while self.next_row <= self.last && self.next_row <= current {
            let r = self.next_row;
            let n = self.pending.len();
            let waiting = (0..n).any(|j| {
                roster.in_row(j, r)
                    && roster.is_alive(j)
                    && Self::find(&self.pending[j], r + 1).is_none()
            });
            if waiting && !flush && r + GRACE > current {
                break;
            }
            let mut frames = Vec::with_capacity(n);
            for j in 0..n {
                if !roster.in_row(j, r) {
                    self.close_gap(j);
                    continue;
                }
                match (
                    Self::find(&self.pending[j], r),
                    Self::find(&self.pending[j], r + 1),
                ) {
                    (Some(a), Some(b)) => {
                        self.close_gap(j);
                        frames.push(AgentRow::row(j as u32, &a.sample(), &b.sample()))
                    }
                    _ => {
                        self.lost += 1;
                        self.open_gaps[j].get_or_insert((r, 0)).1 += 1;
                    }
                }
            }
            for q in &mut self.pending {
                while q.front().is_some_and(|w| w.state.step < r) {
                    q.pop_front();
                }
            }
            out.push((r, frames));
            self.next_row += 1;
        }
        if flush {
            for j in 0..self.open_gaps.len() {
                self.close_gap(j);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::AgentState;

    fn at(id: u32, step: u64, x: f64) -> StateSample {
        StateSample {
            state: AgentState {
                id,
                step,
                p: [x, 0.0, 0.0],
                u: [step as f64, 0.0, 0.0],
                flags: crate::message::flags::VALID,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    #[test]
    fn a_row_takes_u_from_the_next_sample_and_waits_for_a_late_one() {
        let roster = Roster::new(2);
        let mut rows = RowAssembler::new(2, 10);
        for s in 0..=2 {
            rows.push(0, at(0, s, 1.0));
        }
        rows.push(1, at(1, 0, 2.0));
        rows.push(1, at(1, 1, 2.0));
        let out = rows.emit(1, false, &roster);
        // Row 0 complete; row 1 waits for agent 1's sample of step 2.
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].1[1].u.x, 1.0,
            "u of row 0 is the control of sample 1"
        );
        assert!(rows.emit(GRACE, false, &roster).is_empty());
        // After GRACE steps the row is written without it.
        let out = rows.emit(GRACE + 1, false, &roster);
        assert_eq!(out[0].0, 1);
        assert_eq!(out[0].1.len(), 1);
        assert_eq!(rows.lost(), 1);
        assert!(rows.take_gaps().is_empty(), "the gap is still open");
        // The end flushes rows 2..=10: neither agent has samples for them.
        rows.emit(GRACE + 2, true, &roster);
        assert_eq!(rows.take_gaps(), [(0, 2, 9), (1, 1, 10)]);
    }

    #[test]
    fn a_run_of_lost_rows_is_reported_once_when_its_agent_is_back() {
        let roster = Roster::new(2);
        let mut rows = RowAssembler::new(2, 99);
        for s in 0..=100 {
            rows.push(0, at(0, s, 1.0));
            // Agent 1 is silent for steps 10..=19: rows 9..=19 lack a sample.
            if !(10..20).contains(&s) {
                rows.push(1, at(1, s, 2.0));
            }
            rows.emit(s, false, &roster);
        }
        assert_eq!(rows.lost(), 11);
        assert_eq!(rows.take_gaps(), [(1, 9, 11)]);
        rows.emit(100, true, &roster);
        assert!(rows.take_gaps().is_empty());
    }
}
