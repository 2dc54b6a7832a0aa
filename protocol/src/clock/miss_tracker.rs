//! The clock's misses as they unfold, as one owned part: which states are still
//! missing (pending, per agent in step order), each agent's newest answer, the
//! machine's stalls, and the tally of every miss explained.
//!
//! A miss lives here once: from its deadline as a pending wait, then, when the wait
//! ends, as its record ([`MissTracker::record`]): its cause is decided then, the tally
//! counts it, and the record is handed back for the shell to write. Every count of
//! late states (the run's, each agent's, the progress's, the break rule's) is derived
//! from the two ([`MissTracker::late_states`]); nothing else counts a miss.

use crate::message::StateSample;
use crate::miss::{cause, Breakdown, Cause, Miss, MissAnalysis, MissKind, Stalls, WaitEnd};
use crate::rows::GRACE;
use crate::time::Nanos;

/// A state missing at its deadline, not yet explained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pending {
    pub agent: usize,
    /// The tick it should have answered.
    pub step: u64,
    pub published: Nanos,
    pub miss_at: Nanos,
    /// The run had frozen the agent at the deadline.
    pub frozen: bool,
}

/// See the module's comment.
#[derive(Clone, Debug)]
pub(super) struct MissTracker {
    /// By agent, its states missing at their deadline whose cause is not known yet.
    pending: Vec<Vec<Pending>>,
    /// Each agent's newest answer: when it was sent, and its miss's cause if late.
    last_answer: Vec<(Nanos, Option<Cause>)>,
    /// The machine's stalls, as the probe reported them.
    machine_stalls: Stalls,
    /// The misses explained so far.
    analysis: MissAnalysis,
}

impl MissTracker {
    pub fn new(agents: usize) -> Self {
        MissTracker {
            pending: vec![Vec::new(); agents],
            last_answer: vec![(Nanos::ZERO, None); agents],
            machine_stalls: Stalls::default(),
            analysis: MissAnalysis::default(),
        }
    }

    /// The probe saw the machine stand still from `start` to `end`.
    pub fn machine_stall(&mut self, start: Nanos, end: Nanos) {
        self.machine_stalls.add(start, end);
    }

    /// A state missing at its deadline: its cause waits for its wait's end.
    pub fn pend(&mut self, p: Pending) {
        self.pending[p.agent].push(p);
    }

    /// Agent j answered with `w`, its tick published at `published`: its pending
    /// misses of that tick and of the ticks it slept through end, each handed to
    /// `out`; `skipped` gets the answer's parts against each tick it slept through.
    /// Returns the cause of this tick's miss, if it missed.
    pub fn answered(
        &mut self,
        j: usize,
        w: &StateSample,
        (published, parts, now): (Nanos, Breakdown, Nanos),
        skipped: &mut impl FnMut(&Breakdown),
        out: &mut impl FnMut(Miss),
    ) -> Option<Cause> {
        let mut this = None;
        // In step order: those up to this tick lead.
        let up_to = self.pending[j].partition_point(|p| p.step <= w.tick);
        let done: Vec<Pending> = self.pending[j].drain(..up_to).collect();
        for p in done {
            let outcome = if p.step == w.tick {
                let sent_late = w.sent_at() > p.miss_at;
                WaitEnd::Answered { parts, sent_late }
            } else {
                // Its answer to the tick it slept through is this one, at the latest.
                skipped(&Breakdown::of(w, p.published, now));
                WaitEnd::Overtaken
            };
            let answer = (p.step == w.tick && p.published == published).then_some(w);
            let m = self.record(MissKind::State, p, outcome, answer, now);
            if p.step == w.tick {
                this = Some(m.cause);
            }
            out(m);
        }
        this
    }

    /// Agent j's answer sent at `sent` is its newest, late for `cause` if it was:
    /// what its next late wake is checked against. (Set once every miss of this answer
    /// is explained: each is judged against the answer before.)
    pub fn note_answer(&mut self, j: usize, sent: Nanos, cause: Option<Cause>) {
        self.last_answer[j] = (sent, cause);
    }

    /// Agent j's pending misses, all of them: it left the roster.
    pub fn take(&mut self, j: usize) -> Vec<Pending> {
        std::mem::take(&mut self.pending[j])
    }

    /// Misses older than the ledger keeps, before the deadline of tick `step` (every
    /// one at the end: `step` u64::MAX): nothing came, each handed to `out`.
    pub fn give_up(&mut self, step: u64, now: Nanos, out: &mut impl FnMut(Miss)) {
        for j in 0..self.pending.len() {
            let old = self.pending[j].partition_point(|p| p.step.saturating_add(GRACE) < step);
            let done: Vec<Pending> = self.pending[j].drain(..old).collect();
            for p in done {
                out(self.record(MissKind::State, p, WaitEnd::Unanswered, None, now));
            }
        }
    }

    /// The record of `p`, late until `now`, its wait ended by `outcome` (with the answer
    /// `w`, if one came for it): its cause decided, and counted.
    pub fn record(
        &mut self,
        kind: MissKind,
        p: Pending,
        outcome: WaitEnd,
        w: Option<&StateSample>,
        now: Nanos,
    ) -> Miss {
        let end = w.map_or(now, |w| w.sent_at().max(p.miss_at));
        let stall_ns = self.machine_stalls.worst_in(p.published, end);
        let late_ns = now.since(p.miss_at);
        // Was the agent still busy with a late answer when this tick went out?
        let (sent, last) = self.last_answer[p.agent];
        let busy = last.filter(|_| sent > p.published);
        let miss = Miss {
            kind,
            step: p.step,
            agent: p.agent,
            late_ns,
            parts: match outcome {
                WaitEnd::Answered { parts, .. } => Some(parts),
                _ => None,
            },
            cpu: w.and_then(|w| w.cpu.checked_sub(1)),
            stall_ns,
            cause: cause(outcome, p.frozen, stall_ns, late_ns, busy),
        };
        self.analysis.add(&miss);
        miss
    }

    /// Every miss explained so far, tallied.
    pub fn analysis(&self) -> &MissAnalysis {
        &self.analysis
    }

    /// Each agent's late states so far: those explained and those still waiting.
    pub fn late_states(&self) -> Vec<u64> {
        (0..self.pending.len())
            .map(|j| self.analysis.late_states_of(j) + self.pending[j].len() as u64)
            .collect()
    }

    /// Late states so far, over all agents.
    pub fn late_total(&self) -> u64 {
        self.analysis.states() + self.pending.iter().map(|p| p.len() as u64).sum::<u64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    fn pending(agent: usize, step: u64) -> Pending {
        let published = at(step * 20 * MS);
        Pending {
            agent,
            step,
            published,
            miss_at: published + 20 * MS,
            frozen: false,
        }
    }

    fn answer(tick: u64, sent: u64) -> StateSample {
        StateSample {
            tick,
            t_sent_ns: sent,
            ..StateSample::default()
        }
    }

    #[test]
    fn an_answer_ends_the_misses_of_its_tick_and_of_the_ticks_slept_through() {
        let mut t = MissTracker::new(2);
        t.pend(pending(1, 3));
        t.pend(pending(1, 4));
        t.pend(pending(1, 6));
        let w = answer(4, 110 * MS);
        let parts = Breakdown::default();
        let (mut skipped, mut out) = (0, Vec::new());
        let this = t.answered(
            1,
            &w,
            (at(80 * MS), parts, at(111 * MS)),
            &mut |_| skipped += 1,
            &mut |m| out.push(m),
        );
        let steps: Vec<u64> = out.iter().map(|m| m.step).collect();
        assert_eq!(steps, [3, 4], "tick 6 still waits");
        assert_eq!(skipped, 1, "tick 3 was slept through");
        assert_eq!(this, Some(out[1].cause));
        assert_eq!(
            t.analysis().clone().finished(),
            MissAnalysis::of(&out),
            "each counted once"
        );
        assert_eq!(t.take(1), [pending(1, 6)]);
    }

    #[test]
    fn a_miss_counts_once_while_it_waits_and_once_recorded() {
        let mut t = MissTracker::new(2);
        t.pend(pending(1, 3));
        t.pend(pending(1, 4));
        assert_eq!((t.late_states(), t.late_total()), (vec![0, 2], 2));
        // The answer to tick 3 ends its wait: recorded, and no longer pending.
        let mut out = Vec::new();
        let parts = Breakdown::default();
        t.answered(
            1,
            &answer(3, 90 * MS),
            (at(60 * MS), parts, at(91 * MS)),
            &mut |_| {},
            &mut |m| out.push(m),
        );
        assert_eq!(out.len(), 1);
        assert_eq!((t.late_states(), t.late_total()), (vec![0, 2], 2));
        t.give_up(u64::MAX, at(900 * MS), &mut |m| out.push(m));
        assert_eq!((t.late_states(), t.late_total()), (vec![0, 2], 2));
        assert_eq!(t.analysis().states(), 2);
    }

    #[test]
    fn misses_nothing_answered_are_given_up_past_the_grace() {
        let mut t = MissTracker::new(1);
        t.pend(pending(0, 2));
        t.pend(pending(0, 9));
        let mut out = Vec::new();
        t.give_up(2 + GRACE, at(500 * MS), &mut |m| out.push(m));
        assert!(out.is_empty(), "within the grace");
        t.give_up(3 + GRACE, at(500 * MS), &mut |m| out.push(m));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].cause, Cause::Unanswered);
        t.give_up(u64::MAX, at(900 * MS), &mut |m| out.push(m));
        assert_eq!(out.len(), 2, "the end gives up on every one");
        assert_eq!(t.analysis().clone().finished(), MissAnalysis::of(&out));
    }

    #[test]
    fn a_tick_published_while_the_agent_was_still_late_is_charged_to_that_lateness() {
        let mut t = MissTracker::new(1);
        // The answer to tick 4 left at 120 ms, late for a freeze, after tick 5 went out.
        t.note_answer(0, at(120 * MS), Some(Cause::Frozen));
        let unanswered = |t: &mut MissTracker| {
            let p = pending(0, 5);
            t.record(MissKind::State, p, WaitEnd::Unanswered, None, at(200 * MS))
        };
        assert_eq!(
            unanswered(&mut t).cause,
            cause(WaitEnd::Unanswered, false, 0, 80 * MS, Some(Cause::Frozen))
        );
        t.note_answer(0, at(90 * MS), Some(Cause::Frozen));
        assert_eq!(
            unanswered(&mut t).cause,
            Cause::Unanswered,
            "its answer left before the tick"
        );
    }
}
