//! Timestamped delay queues: what an agent received, keyed by the step it was taken at.
//!
//! The queue answers one question, the one docs/model.md's delay needs: *the newest entry
//! whose step is ≤ s*. Keying by the sample's own step stamp (not by arrival) is what
//! makes delay exact: a late or stale sample is simply an older key, and a perceiver
//! with delay d asks for step k − d whatever the transport did.

use std::collections::VecDeque;

use crate::sample::Sample;

/// Entries keyed by step, oldest first, pruned to what a lookup `horizon` steps back
/// can still need.
#[derive(Clone, Debug)]
pub struct DelayQueue<T> {
    horizon: u64,
    entries: VecDeque<(u64, T)>,
}

impl<T> DelayQueue<T> {
    /// A queue that will be asked for steps at most `horizon` behind the newest push.
    pub fn new(horizon: u64) -> Self {
        DelayQueue {
            horizon,
            entries: VecDeque::with_capacity(horizon as usize + 2),
        }
    }

    /// Adds the entry of `step`. An entry not newer than the newest one is a stale
    /// duplicate (a snapshot repeats a sample that missed its deadline) and is ignored.
    /// Returns whether it was stored.
    pub fn push(&mut self, step: u64, value: T) -> bool {
        if let Some(&(last, _)) = self.entries.back() {
            if step <= last {
                return false;
            }
        }
        self.entries.push_back((step, value));
        // Keep the newest entry at or before `step - horizon` (the oldest a lookup can
        // still want) and everything after it.
        let oldest_needed = step.saturating_sub(self.horizon);
        while self.entries.len() >= 2 && self.entries[1].0 <= oldest_needed {
            self.entries.pop_front();
        }
        true
    }

    /// The newest entry whose step is ≤ `step`, with its step; `None` if every entry is
    /// newer (or the queue is empty).
    #[inline]
    pub fn at(&self, step: u64) -> Option<(u64, &T)> {
        // Fast path: with no gaps (the usual case) the entry of `step` sits at a known
        // index. Otherwise, binary search.
        let front = self.entries.front()?.0;
        if let Some(off) = step.checked_sub(front) {
            if let Some((s, v)) = self.entries.get(off as usize) {
                if *s == step {
                    return Some((*s, v));
                }
            }
        }
        let idx = self.entries.partition_point(|&(s, _)| s <= step);
        if idx == 0 {
            return None;
        }
        let (s, v) = &self.entries[idx - 1];
        Some((*s, v))
    }

    /// The newest entry.
    pub fn newest(&self) -> Option<(u64, &T)> {
        self.entries.back().map(|(s, v)| (*s, v))
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn clear(&mut self) {
        self.entries.clear();
    }
}

/// What a perceiver can look up of the samples it received.
pub trait DelayQueues {
    /// The queue as seen from one step.
    type At<'a>: StepView
    where
        Self: 'a;

    /// A view that answers for `step`: a perceiver looks up every other agent at the
    /// same step, so what depends on the step alone is worked out once, here.
    fn at_step(&self, step: u64) -> Self::At<'_>;

    /// The newest sample of agent `id` whose step is ≤ `step`.
    fn at(&self, id: u32, step: u64) -> Option<Sample> {
        self.at_step(step).get(id)
    }
}

/// A [`DelayQueues`] at one step.
pub trait StepView {
    /// The newest sample of agent `id` whose step is ≤ the view's step. By value: a
    /// queue may hold its samples in another layout (the wire's, in shared memory).
    fn get(&self, id: u32) -> Option<Sample>;
}

/// Any queue at one step, looked up entry by entry.
#[derive(Clone, Copy, Debug)]
pub struct SwarmAt<'a> {
    queues: &'a SwarmQueues,
    step: u64,
}

impl StepView for SwarmAt<'_> {
    #[inline]
    fn get(&self, id: u32) -> Option<Sample> {
        self.queues.at(id, self.step).copied()
    }
}

/// One delay queue of samples per agent id: everything one perceiver knows of the swarm.
///
/// The plain form of what a perceiver knows, kept sample by sample: the tests' direct
/// loop over the model uses it as a reference that shares no code with the snapshot
/// rows. The in-process engine and the agent processes keep a [`SnapshotQueue`] (one
/// queue per agent cost a cache miss per looked-up pair). Both look up the same way.
#[derive(Clone, Debug)]
pub struct SwarmQueues {
    queues: Vec<DelayQueue<Sample>>,
}

impl SwarmQueues {
    /// `agents` queues, each able to answer lookups `horizon` steps back.
    pub fn new(agents: usize, horizon: u64) -> Self {
        SwarmQueues {
            queues: (0..agents).map(|_| DelayQueue::new(horizon)).collect(),
        }
    }

    /// Stores `sample` of agent `id` under its own step stamp.
    pub fn push(&mut self, id: u32, sample: Sample) -> bool {
        match self.queues.get_mut(id as usize) {
            Some(q) => q.push(sample.step, sample),
            None => false,
        }
    }

    /// The newest sample of `id` taken at or before `step`.
    #[inline]
    pub fn at(&self, id: u32, step: u64) -> Option<&Sample> {
        self.queues.get(id as usize)?.at(step).map(|(_, s)| s)
    }

    /// The newest sample of `id`.
    pub fn newest(&self, id: u32) -> Option<&Sample> {
        self.queues.get(id as usize)?.newest().map(|(_, s)| s)
    }

    /// Forgets everything of `id` (it died; a respawn refills it).
    pub fn forget(&mut self, id: u32) {
        if let Some(q) = self.queues.get_mut(id as usize) {
            q.clear();
        }
    }
}

impl DelayQueues for SwarmQueues {
    type At<'a> = SwarmAt<'a>;

    fn at_step(&self, step: u64) -> SwarmAt<'_> {
        SwarmAt { queues: self, step }
    }
}

/// One snapshot as a [`SnapshotQueue`] reads it: the entry of each agent id, if the
/// snapshot has one.
pub trait SnapshotRow {
    /// The sample of agent `j` in this snapshot (`None`: the snapshot has none).
    fn entry(&self, j: usize) -> Option<Sample>;
}

/// A snapshot of the swarm kept in memory of its own (tests, and callers without
/// shared memory).
impl SnapshotRow for Vec<Option<Sample>> {
    #[inline]
    fn entry(&self, j: usize) -> Option<Sample> {
        self.get(j).copied().flatten()
    }
}

/// The delay queue of the snapshots one agent received (one per tick), plus its own
/// samples.
///
/// The snapshots are kept as they came, not copied: an agent process keeps the tick
/// samples themselves, which live once in shared memory for the whole swarm. Copying
/// each snapshot into a private history cost N² samples per step in all, and N private
/// histories that no cache holds (the copy and the lookups of private rows were the
/// largest share of a profile at N = 500).
///
/// Not one queue per other agent either: scattering N samples into N queues costs about
/// N cache misses per tick. The lookup, the newest
/// sample of j whose step is ≤ s, reads the snapshot of tick s and, only if a later
/// snapshot brought a late sample of j still stamped ≤ s, the ones after.
#[derive(Clone, Debug)]
pub struct SnapshotQueue<R> {
    agents: usize,
    /// (tick, snapshot), oldest first.
    ticks: VecDeque<(u64, R)>,
    capacity: usize,
    own_id: u32,
    own: DelayQueue<Sample>,
}

impl<R: SnapshotRow> SnapshotQueue<R> {
    /// For agent `own_id` of `agents`, looking up to `horizon` steps back.
    pub fn new(agents: usize, horizon: u64, own_id: u32) -> Self {
        let capacity = Self::capacity(horizon);
        SnapshotQueue {
            agents,
            ticks: VecDeque::with_capacity(capacity),
            capacity,
            own_id,
            own: DelayQueue::new(horizon),
        }
    }

    /// How many snapshots a queue looking `horizon` steps back holds: the ticks of the
    /// steps it can be asked for, and one more (a sample of step s may come late, in the
    /// snapshot of s + 1).
    pub fn capacity(horizon: u64) -> usize {
        horizon as usize + 2
    }

    /// Stores the snapshot of `tick` (the oldest one goes when the queue is full). Ticks
    /// must come in increasing order; an older or repeated tick is dropped.
    pub fn push_snapshot(&mut self, tick: u64, row: R) -> bool {
        if self.ticks.back().is_some_and(|&(t, _)| tick <= t) {
            return false;
        }
        if self.ticks.len() == self.capacity {
            self.ticks.pop_front();
        }
        self.ticks.push_back((tick, row));
        true
    }

    /// Stores one of the agent's own samples (its own state is always exact).
    pub fn push_own(&mut self, sample: Sample) -> bool {
        self.own.push(sample.step, sample)
    }

    /// Index in `ticks` of the newest snapshot with tick ≤ `step`.
    fn slot_at(&self, step: u64) -> Option<usize> {
        let &(front, _) = self.ticks.front()?;
        let off = step.checked_sub(front)? as usize;
        if let Some(&(t, _)) = self.ticks.get(off) {
            if t == step {
                return Some(off); // contiguous ticks: the usual case
            }
        }
        self.ticks
            .partition_point(|&(t, _)| t <= step)
            .checked_sub(1)
    }
}

/// A [`SnapshotQueue`] at one step: the snapshot to start from is found once.
#[derive(Debug)]
pub struct SnapshotAt<'a, R> {
    queue: &'a SnapshotQueue<R>,
    step: u64,
    /// Index in `queue.ticks` of the newest snapshot with tick ≤ `step` (0 if none).
    start: usize,
    /// That snapshot, when its tick is `step` itself: nearly every lookup ends in it.
    exact: Option<&'a R>,
}

impl<R: SnapshotRow> DelayQueues for SnapshotQueue<R> {
    type At<'a>
        = SnapshotAt<'a, R>
    where
        R: 'a;

    fn at_step(&self, step: u64) -> SnapshotAt<'_, R> {
        let start = self.slot_at(step).unwrap_or(0);
        let exact = self
            .ticks
            .get(start)
            .and_then(|(t, row)| (*t == step).then_some(row));
        SnapshotAt {
            queue: self,
            step,
            start,
            exact,
        }
    }
}

impl<R: SnapshotRow> StepView for SnapshotAt<'_, R> {
    // Always: the pair loop calls it once per pair, and out of line its sample went
    // through memory on the way to the perception (24 % of the n = 1000 engine's CPU).
    #[inline(always)]
    fn get(&self, id: u32) -> Option<Sample> {
        let (q, step) = (self.queue, self.step);
        if id == q.own_id {
            return q.own.at(step).map(|(_, s)| *s);
        }
        let j = id as usize;
        // The usual case: j's sample of `step`, in the snapshot of `step`.
        if let Some(e) = self.exact.and_then(|row| row.entry(j)) {
            if e.step == step {
                return Some(e);
            }
        }
        // The search gives the snapshot, not the sample: a sample returned from a call
        // comes back through memory, and the pair loop's sample would then go through
        // the stack on the usual path too.
        let slot = self.search(j)?;
        q.ticks[slot].1.entry(j)
    }
}

impl<R: SnapshotRow> SnapshotAt<'_, R> {
    /// Index in the queue of the snapshot holding the newest sample of agent `j` at or
    /// before the view's step, snapshot by snapshot (a late sample of j comes in a later
    /// snapshot, still stamped ≤ the step).
    #[inline(never)]
    fn search(&self, j: usize) -> Option<usize> {
        let (q, step) = (self.queue, self.step);
        if j >= q.agents {
            return None;
        }
        let mut best = None;
        for (slot, (_, row)) in (self.start..).zip(q.ticks.range(self.start..)) {
            let Some(e) = row.entry(j) else {
                continue;
            };
            if e.step > step {
                break; // a snapshot's entries only get newer
            }
            if e.step == step {
                return Some(slot); // nothing later can be newer and still ≤ step
            }
            best = Some(slot);
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_newest_entry_at_or_before_the_step() {
        let mut q = DelayQueue::new(20);
        for s in 0..50u64 {
            q.push(s, s * 10);
        }
        assert_eq!(q.at(49), Some((49, &490)));
        assert_eq!(q.at(30), Some((30, &300)));
        assert_eq!(q.at(1000), Some((49, &490)));
        // Pruned to what a lookup 20 steps back needs.
        assert_eq!(q.at(29), Some((29, &290)));
        assert!(q.len() <= 22, "len {}", q.len());
    }

    #[test]
    fn start_up_returns_step_zero_before_d_steps_exist() {
        let d = 20u64;
        let mut q = DelayQueue::new(d);
        q.push(0, "s0");
        for k in 0..d {
            let target = k.saturating_sub(d);
            assert_eq!(q.at(target), Some((0, &"s0")), "k = {k}");
            q.push(k + 1, "later");
        }
        assert_eq!(q.at(0), Some((0, &"s0")));
    }

    #[test]
    fn gaps_give_the_older_sample_and_stale_duplicates_are_ignored() {
        let mut q = DelayQueue::new(5);
        q.push(0, 'a');
        q.push(1, 'b');
        q.push(4, 'e'); // steps 2 and 3 missed their deadline
        assert!(!q.push(4, 'X'));
        assert!(!q.push(3, 'Y'));
        assert_eq!(q.at(2), Some((1, &'b')));
        assert_eq!(q.at(3), Some((1, &'b')));
        assert_eq!(q.at(4), Some((4, &'e')));
    }

    #[test]
    fn a_lookup_before_every_entry_is_none() {
        let mut q = DelayQueue::new(5);
        assert_eq!(q.at(3), None);
        q.push(10, 1);
        assert_eq!(q.at(9), None);
        assert_eq!(q.at(10), Some((10, &1)));
    }

    fn sample(step: u64, x: f64) -> Sample {
        Sample {
            step,
            p: glam::DVec3::splat(x),
            v: glam::DVec3::ZERO,
            u: glam::DVec3::ZERO,
        }
    }

    #[test]
    fn snapshot_history_answers_like_per_agent_queues() {
        // Agent 1 is late at ticks 5..7 (stale samples), agent 2 misses ticks entirely.
        let d = 4u64;
        let mut snaps = SnapshotQueue::<Vec<Option<Sample>>>::new(3, d, 0);
        let mut queues = SwarmQueues::new(3, d);
        for tick in 0..30u64 {
            if tick == 12 || tick == 13 {
                continue; // the agent overslept these ticks
            }
            let s1 = if (5..8).contains(&tick) { 4 } else { tick };
            let entries = [
                (1u32, sample(s1, s1 as f64)),
                (2u32, sample(tick / 3, (tick / 3) as f64)),
            ];
            let mut row = vec![None; 3];
            for (id, s) in entries {
                row[id as usize] = Some(s);
            }
            snaps.push_snapshot(tick, row);
            for (id, s) in entries {
                queues.push(id, s);
            }
            snaps.push_own(sample(tick, -1.0));
            queues.push(0, sample(tick, -1.0));
            for back in 0..=d {
                let s = tick.saturating_sub(back);
                for id in 0..3 {
                    assert_eq!(
                        DelayQueues::at(&snaps, id, s).map(|x| (x.step, x.p)),
                        DelayQueues::at(&queues, id, s).map(|x| (x.step, x.p)),
                        "tick {tick} id {id} step {s}"
                    );
                }
            }
        }
    }

    #[test]
    fn snapshot_history_ignores_old_ticks_and_knows_nothing_before_its_first() {
        let mut h = SnapshotQueue::new(2, 3, 0);
        assert!(h.push_snapshot(10, vec![None, Some(sample(10, 1.0))]));
        assert!(!h.push_snapshot(10, vec![None, Some(sample(10, 2.0))]));
        assert!(!h.push_snapshot(9, vec![None, None]));
        assert_eq!(DelayQueues::at(&h, 1, 10).unwrap().p.x, 1.0);
        assert!(DelayQueues::at(&h, 1, 9).is_none());
        assert!(DelayQueues::at(&h, 0, 10).is_none());
        assert!(DelayQueues::at(&h, 7, 10).is_none());
    }

    #[test]
    fn history_keys_samples_by_their_own_step() {
        use glam::DVec3;
        let mut h = SwarmQueues::new(2, 3);
        let s = |step| Sample {
            step,
            p: DVec3::splat(step as f64),
            v: DVec3::ZERO,
            u: DVec3::ZERO,
        };
        for k in 0..10 {
            h.push(0, s(k));
        }
        h.push(1, s(2));
        assert_eq!(h.at(0, 7).unwrap().step, 7);
        assert_eq!(h.at(1, 7).unwrap().step, 2);
        assert!(h.at(1, 1).is_none());
        h.forget(1);
        assert!(h.newest(1).is_none());
        assert!(h.at(5, 0).is_none());
    }
}
