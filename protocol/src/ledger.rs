//! The tick ledger: which published ticks still await answers, for the step latency.
//!
//! A tick's step latency is recorded when the last of the agents live at its
//! publication has answered. An agent that overslept a tick answers it with its next
//! state (an upper bound: it was late); one that died no longer owes an answer.

use std::collections::VecDeque;

use crate::time::Nanos;

/// One published tick awaiting its answers.
#[derive(Clone, Debug)]
struct Track {
    step: u64,
    published: Nanos,
    /// Agents that still owe an answer.
    owed: Vec<bool>,
    left: usize,
}

/// The recent ticks, newest last.
#[derive(Clone, Debug)]
pub struct TickLedger {
    ticks: VecDeque<Track>,
    keep: usize,
}

impl TickLedger {
    /// Remembers the newest `keep` ticks.
    pub fn new(keep: usize) -> Self {
        TickLedger {
            ticks: VecDeque::with_capacity(keep + 1),
            keep,
        }
    }

    /// Tick `step` was published at `published` to the agents marked in `alive`.
    pub fn published(&mut self, step: u64, published: Nanos, alive: &[bool]) {
        let left = alive.iter().filter(|a| **a).count();
        self.ticks.push_back(Track {
            step,
            published,
            owed: alive.to_vec(),
            left,
        });
        while self.ticks.len() > self.keep {
            self.ticks.pop_front();
        }
    }

    /// When tick `step` was published, if it is still remembered.
    pub fn published_at(&self, step: u64) -> Option<Nanos> {
        self.ticks
            .iter()
            .find(|t| t.step == step)
            .map(|t| t.published)
    }

    /// The oldest tick still owed an answer: (step, published).
    pub fn oldest_owed(&self) -> Option<(u64, Nanos)> {
        self.ticks
            .iter()
            .find(|t| t.left > 0)
            .map(|t| (t.step, t.published))
    }

    /// Agent j has answered every tick up to `through`: calls `complete(step,
    /// published)` for each tick that this answer completes.
    pub fn settle(&mut self, j: usize, through: u64, mut complete: impl FnMut(u64, Nanos)) {
        for t in self.ticks.iter_mut().filter(|t| t.step <= through) {
            if t.owed.get(j).copied().unwrap_or(false) {
                t.owed[j] = false;
                t.left -= 1;
                if t.left == 0 {
                    complete(t.step, t.published);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    #[test]
    fn a_tick_completes_with_its_last_owed_answer_and_an_answer_settles_older_ticks() {
        let mut l = TickLedger::new(4);
        l.published(0, at(100), &[true, true, false]);
        l.published(1, at(200), &[true, true, false]);
        let mut done = Vec::new();
        l.settle(0, 0, |_, p| done.push(p.as_ns()));
        assert!(done.is_empty());
        // Agent 1 overslept tick 0: its answer to tick 1 settles both.
        l.settle(1, 1, |_, p| done.push(p.as_ns()));
        assert_eq!(done, vec![100]);
        l.settle(2, 1, |_, p| done.push(p.as_ns())); // owes nothing
        l.settle(0, 1, |_, p| done.push(p.as_ns()));
        assert_eq!(done, vec![100, 200]);
        assert_eq!(l.published_at(1), Some(at(200)));
        assert_eq!(l.oldest_owed(), None);
        l.published(2, at(300), &[true, true, false]);
        l.settle(0, 2, |_, _| {});
        assert_eq!(l.oldest_owed(), Some((2, at(300))));
    }
}
