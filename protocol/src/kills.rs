//! Scheduled kills at step boundaries, one rule for the in-process engine and the clock.
//!
//! A kill scheduled for step k (sim time t, k = round(t/dt)) takes its agent out at the
//! boundary before tick k: it perceives nothing at k, sends no sample of k + 1, and has
//! no row from k on. Both the engine and [`crate::ClockCore`] draw the agents to take
//! out from a [`KillSchedule`], so lockstep runs and `simulate` agree on every kill.

/// The scheduled kills of a run, in step order, consumed as the run reaches them.
#[derive(Clone, Debug, Default)]
pub struct KillSchedule {
    /// (step, agent), sorted.
    kills: Vec<(u64, usize)>,
    next: usize,
}

impl KillSchedule {
    /// From (step, agent) pairs in any order (`Scenario::kill_schedule`).
    pub fn new(mut kills: Vec<(u64, usize)>) -> Self {
        kills.sort_unstable();
        KillSchedule { kills, next: 0 }
    }

    /// The next agent to take out at the boundary of `step`: one whose kill is
    /// scheduled at `step` or before and not yet taken. Call until it returns `None`.
    pub fn pop_due(&mut self, step: u64) -> Option<usize> {
        let &(at, agent) = self.kills.get(self.next)?;
        (at <= step).then(|| {
            self.next += 1;
            agent
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain(s: &mut KillSchedule, step: u64) -> Vec<usize> {
        std::iter::from_fn(|| s.pop_due(step)).collect()
    }

    #[test]
    fn kills_come_out_at_their_boundary_once_in_step_order() {
        let mut s = KillSchedule::new(vec![(5, 2), (3, 7), (5, 1)]);
        assert_eq!(drain(&mut s, 2), Vec::<usize>::new());
        assert_eq!(drain(&mut s, 3), [7]);
        assert_eq!(drain(&mut s, 3), Vec::<usize>::new());
        assert_eq!(drain(&mut s, 5), [1, 2]);
    }

    #[test]
    fn a_step_skipped_over_still_gets_its_kills() {
        // A clock entering step 9 after 4 (catching up) takes the kills of 5..=9 then.
        let mut s = KillSchedule::new(vec![(5, 2), (8, 3)]);
        assert_eq!(drain(&mut s, 9), [2, 3]);
    }
}
