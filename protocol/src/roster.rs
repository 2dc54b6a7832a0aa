//! The roster: which agents are in the run, since when, and as which process.

use crate::time::Nanos;

/// Per-agent membership, kept by the clock.
#[derive(Clone, Debug)]
pub struct Roster {
    alive: Vec<bool>,
    /// Steps [from, to) agent j was out of the roster (to = u64::MAX: still out).
    absent: Vec<Vec<(u64, u64)>>,
    /// The process of each agent, as its samples report it (0: not known yet).
    pids: Vec<u32>,
    /// Goes up at every change.
    epoch: u64,
    /// When the clock killed agent j (scheduled kill).
    killed: Vec<Option<Nanos>>,
    /// Agent j is out because its host was cut off (it may rejoin).
    partitioned: Vec<bool>,
    /// Agent j's exit, after it left, was confirmed (told once).
    confirmed: Vec<bool>,
}

impl Roster {
    /// Every one of `agents` agents in, none known by pid yet.
    pub fn new(agents: usize) -> Self {
        Roster {
            alive: vec![true; agents],
            absent: vec![Vec::new(); agents],
            pids: vec![0; agents],
            epoch: 0,
            killed: vec![None; agents],
            partitioned: vec![false; agents],
            confirmed: vec![false; agents],
        }
    }

    pub fn is_alive(&self, j: usize) -> bool {
        self.alive.get(j).copied().unwrap_or(false)
    }

    /// The live agents' flags, indexed by id.
    pub fn alive(&self) -> &[bool] {
        &self.alive
    }

    pub fn live(&self) -> usize {
        self.alive.iter().filter(|a| **a).count()
    }

    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    pub fn pid(&self, j: usize) -> u32 {
        self.pids[j]
    }

    pub fn set_pid(&mut self, j: usize, pid: u32) {
        self.pids[j] = pid;
    }

    pub fn killed_at(&self, j: usize) -> Option<Nanos> {
        self.killed[j]
    }

    pub fn set_killed(&mut self, j: usize, at: Nanos) {
        self.killed[j] = Some(at);
    }

    /// Agent j's host was cut off: it leaves (see [`Roster::leave`]) as partitioned.
    pub fn set_partitioned(&mut self, j: usize) {
        self.partitioned[j] = true;
    }

    pub fn is_partitioned(&self, j: usize) -> bool {
        self.partitioned[j]
    }

    /// Agent j's exit is confirmed: true the first time since it (re)joined.
    pub fn confirm_exit(&mut self, j: usize) -> bool {
        !std::mem::replace(&mut self.confirmed[j], true)
    }

    /// Agent j leaves from `step`. Returns false if it was out already.
    pub fn leave(&mut self, j: usize, step: u64) -> bool {
        if !self.alive[j] {
            return false;
        }
        self.alive[j] = false;
        self.absent[j].push((step, u64::MAX));
        self.epoch += 1;
        true
    }

    /// Agent j is back from `step` (a rejoin). Returns false if it was in already.
    pub fn join(&mut self, j: usize, step: u64) -> bool {
        if self.alive[j] {
            return false;
        }
        self.alive[j] = true;
        if let Some(last) = self.absent[j].last_mut() {
            last.1 = step;
        }
        self.killed[j] = None;
        self.partitioned[j] = false;
        self.confirmed[j] = false;
        self.epoch += 1;
        true
    }

    /// Whether agent j has a row at step r (it was in the roster then).
    pub fn in_row(&self, j: usize, r: u64) -> bool {
        !self.absent[j].iter().any(|&(a, b)| a <= r && r < b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_agent_has_rows_except_while_it_was_out() {
        let mut r = Roster::new(3);
        assert!(r.leave(1, 10));
        assert!(!r.leave(1, 12), "leaving twice is one change");
        assert_eq!((r.live(), r.epoch()), (2, 1));
        assert!(r.join(1, 20));
        assert!((0..10).all(|s| r.in_row(1, s)));
        assert!((10..20).all(|s| !r.in_row(1, s)));
        assert!(r.in_row(1, 20));
        assert_eq!((r.live(), r.epoch()), (3, 2));
    }

    #[test]
    fn a_partitioned_agent_that_rejoins_is_in_again_and_its_next_exit_is_news() {
        let mut r = Roster::new(2);
        r.set_partitioned(1);
        assert!(r.leave(1, 4));
        assert!(r.is_partitioned(1) && !r.is_partitioned(0));
        assert!(r.confirm_exit(1), "the first confirmation is news");
        assert!(!r.confirm_exit(1), "once");
        assert!(r.join(1, 9));
        assert!(!r.is_partitioned(1));
        assert!(r.confirm_exit(1), "a new process's exit is news again");
    }
}
