//! The roster: which agents are in the run, since when, and as which process.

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
    /// When the clock killed agent j (scheduled kill), CLOCK_MONOTONIC ns.
    killed_ns: Vec<Option<u64>>,
}

impl Roster {
    /// Every one of `agents` agents in, none known by pid yet.
    pub fn new(agents: usize) -> Self {
        Roster {
            alive: vec![true; agents],
            absent: vec![Vec::new(); agents],
            pids: vec![0; agents],
            epoch: 0,
            killed_ns: vec![None; agents],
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

    pub fn killed_ns(&self, j: usize) -> Option<u64> {
        self.killed_ns[j]
    }

    pub fn set_killed(&mut self, j: usize, at_ns: u64) {
        self.killed_ns[j] = Some(at_ns);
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
        self.killed_ns[j] = None;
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
}
