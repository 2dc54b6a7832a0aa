//! The timing faults the clock injects, as one owned part: which agents are frozen and
//! until when, the next freeze of the schedule, and each agent's extra compute in the
//! current tick. Its answers are what a step boundary starts and which freezes are
//! over; the clock core turns them into signals and events.

use swarmrt_scenario::{FreezeAt, SlowWindow};

use crate::time::Nanos;

/// An agent the clock froze, and when to let it go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Frozen {
    pub until: Nanos,
    pub agent: usize,
    pub pid: u32,
}

/// What the boundary of a step starts.
#[derive(Debug, Default, PartialEq, Eq)]
pub(super) struct Started {
    /// Freezes, each with its wall-time length (ns).
    pub frozen: Vec<(Frozen, u64)>,
    /// Slow windows whose first step this is.
    pub slow: Vec<SlowWindow>,
    /// Agents with extra compute in this tick.
    pub slow_agents: u64,
}

/// See the module's comment.
#[derive(Clone, Debug)]
pub(super) struct TimingFaults {
    /// Index into the schedule of freezes of the next one.
    next_freeze: usize,
    frozen: Vec<Frozen>,
    /// Each agent's extra compute in this tick (µs).
    extra_us: Vec<u32>,
}

impl TimingFaults {
    pub fn new(agents: usize) -> Self {
        TimingFaults {
            next_freeze: 0,
            frozen: Vec::new(),
            extra_us: vec![0; agents],
        }
    }

    /// At the boundary of `step`: the freezes of `freezes` (in step order) that start
    /// here, each of an agent `pid_of` gives a process for (a live one), and every
    /// agent's extra compute for this tick from `slows`, for the agents `alive` says.
    pub fn at_boundary(
        &mut self,
        (step, now): (u64, Nanos),
        (freezes, slows): (&[FreezeAt], &[SlowWindow]),
        pid_of: impl Fn(usize) -> Option<u32>,
        alive: impl Fn(usize) -> bool,
    ) -> Started {
        let mut started = Started::default();
        while let Some(&s) = freezes.get(self.next_freeze) {
            if s.step > step {
                break;
            }
            self.next_freeze += 1;
            let Some(pid) = pid_of(s.agent) else { continue };
            let f = Frozen {
                until: now + s.duration_ns,
                agent: s.agent,
                pid,
            };
            self.frozen.push(f);
            started.frozen.push((f, s.duration_ns));
        }
        if slows.is_empty() {
            return started;
        }
        self.extra_us.fill(0);
        for w in slows {
            if w.from <= step && step < w.to && alive(w.agent) {
                let e = &mut self.extra_us[w.agent];
                *e = e.saturating_add(w.extra_us);
                if w.from == step {
                    started.slow.push(*w);
                }
            }
        }
        started.slow_agents = self.extra_us.iter().filter(|&&e| e > 0).count() as u64;
        started
    }

    /// The frozen agents whose freeze is over by `now`, or all of them (`all`), let go.
    pub fn thaw_due(&mut self, now: Nanos, all: bool) -> Vec<Frozen> {
        let mut thawed = Vec::new();
        let mut i = 0;
        while i < self.frozen.len() {
            let f = self.frozen[i];
            if !all && f.until > now {
                i += 1;
                continue;
            }
            self.frozen.swap_remove(i);
            thawed.push(f);
        }
        thawed
    }

    /// When the next frozen agent is due to go on.
    pub fn next_thaw(&self) -> Option<Nanos> {
        self.frozen.iter().map(|f| f.until).min()
    }

    pub fn any_frozen(&self) -> bool {
        !self.frozen.is_empty()
    }

    /// Whether agent j is frozen now.
    pub fn is_frozen(&self, j: usize) -> bool {
        self.frozen.iter().any(|f| f.agent == j)
    }

    /// Agent j's extra compute in this tick (µs).
    pub fn extra_us(&self, j: usize) -> u32 {
        self.extra_us[j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    fn freeze(step: u64, agent: usize, ms: u64) -> FreezeAt {
        FreezeAt {
            step,
            agent,
            duration_ns: ms * MS,
        }
    }

    #[test]
    fn a_freeze_starts_at_its_step_once_and_is_over_after_its_wall_time() {
        let mut t = TimingFaults::new(3);
        let freezes = [freeze(2, 1, 300), freeze(2, 2, 100), freeze(5, 0, 50)];
        let pid = |j: usize| (j != 2).then_some(100 + j as u32);
        let s = t.at_boundary((1, at(0)), (&freezes, &[]), pid, |_| true);
        assert_eq!(s, Started::default(), "not yet");
        let s = t.at_boundary((2, at(1_000 * MS)), (&freezes, &[]), pid, |_| true);
        let f = Frozen {
            until: at(1_300 * MS),
            agent: 1,
            pid: 101,
        };
        assert_eq!(s.frozen, [(f, 300 * MS)], "agent 2 has no process: skipped");
        assert!(t.is_frozen(1) && !t.is_frozen(2));
        let again = t.at_boundary((3, at(1_020 * MS)), (&freezes, &[]), pid, |_| true);
        assert!(again.frozen.is_empty(), "once");
        assert_eq!(t.next_thaw(), Some(at(1_300 * MS)));
        assert!(t.thaw_due(at(1_299 * MS), false).is_empty());
        assert_eq!(t.thaw_due(at(1_300 * MS), false), [f]);
        assert!(!t.any_frozen());
    }

    #[test]
    fn a_stopping_run_lets_every_frozen_agent_go() {
        let mut t = TimingFaults::new(2);
        let freezes = [freeze(0, 0, 5_000), freeze(0, 1, 9_000)];
        t.at_boundary(
            (0, at(0)),
            (&freezes, &[]),
            |j| Some(j as u32 + 1),
            |_| true,
        );
        assert_eq!(t.thaw_due(at(10 * MS), true).len(), 2);
        assert_eq!(t.next_thaw(), None);
    }

    #[test]
    fn slow_windows_add_up_per_agent_within_their_steps_and_skip_the_dead() {
        let mut t = TimingFaults::new(3);
        let slow = |from, to, agent, extra_us| SlowWindow {
            from,
            to,
            agent,
            extra_us,
        };
        let slows = [slow(2, 4, 0, 300), slow(3, 5, 0, 200), slow(3, 5, 2, 100)];
        let alive = |j: usize| j != 2;
        let s = t.at_boundary((3, at(0)), (&[], &slows), |_| None, alive);
        assert_eq!(t.extra_us(0), 500);
        assert_eq!(t.extra_us(2), 0, "a dead agent burns nothing");
        assert_eq!(s.slow, [slows[1]], "the window starting at step 3");
        assert_eq!(s.slow_agents, 1);
        t.at_boundary((4, at(0)), (&[], &slows), |_| None, alive);
        assert_eq!(t.extra_us(0), 200, "the first window is over");
        t.at_boundary((5, at(0)), (&[], &slows), |_| None, alive);
        assert_eq!(t.extra_us(0), 0);
    }
}
