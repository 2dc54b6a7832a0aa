//! What the clock's rules and its shell ask of the core: who has answered, who is
//! missing, who has been silent long enough to look for, and where the run stands.

use super::*;

impl<M: Measure> ClockCore<M> {
    /// Agents that have not announced their step-0 sample yet.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.cfg.agents)
            .filter(|&j| self.roster.is_alive(j) && !self.latest[j].is(flags::VALID))
            .collect()
    }

    /// Whether every live agent's state of `step` is in.
    pub fn gathered(&self, step: u64) -> bool {
        (0..self.cfg.agents).all(|j| !self.roster.is_alive(j) || self.has(j, step))
    }

    pub(super) fn has(&self, j: usize, step: u64) -> bool {
        self.latest[j].is(flags::VALID) && self.latest[j].state.step >= step
    }

    /// Whether a live agent's newest state is more than `steps` behind `step`.
    pub(super) fn silent_for(&self, step: u64, steps: u64) -> bool {
        (0..self.cfg.agents)
            .any(|j| self.roster.is_alive(j) && self.latest[j].state.step + steps < step)
    }

    /// Live agents whose process may have died unseen: known pid, state of `step`
    /// not in. The shell checks their pids.
    pub fn suspects(&self, step: u64) -> Vec<(usize, u32)> {
        (0..self.cfg.agents)
            .filter(|&j| self.roster.is_alive(j) && self.roster.pid(j) != 0 && !self.has(j, step))
            .filter(|&j| !self.is_remote(j))
            .map(|j| (j, self.roster.pid(j)))
            .collect()
    }

    pub fn config(&self) -> &ClockConfig {
        &self.cfg
    }

    pub fn roster(&self) -> &Roster {
        &self.roster
    }

    pub fn latency(&self) -> &M {
        &self.latency
    }

    /// Whether the stop tick has gone out.
    pub(super) fn is_over(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The step whose states are being gathered (deaths count from it).
    pub(super) fn gathering(&self) -> u64 {
        match self.phase {
            Phase::Gather { step, .. } => step + 1,
            Phase::Tick { step } | Phase::Stopping { step, .. } => step,
            Phase::Startup { .. } | Phase::Done => 0,
        }
    }

    /// Why the run ended early, if it did (every agent dead).
    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }
}
