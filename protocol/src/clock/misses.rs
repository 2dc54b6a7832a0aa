//! The record of each deadline miss, kept by the clock's core as the miss unfolds.
//!
//! A state missing at its deadline is pending: its cause is known only once its wait
//! ends. It ends when the state comes (with its parts), when a later state overtakes it
//! (the agent slept through the tick), when the agent leaves the roster, or when the run
//! gives up on it (the ledger's grace, or the run's end). A step over budget is recorded
//! when its last state is in. Each record goes out as [`Action::Miss`]; the shell writes
//! it, off the step path.

use crate::event::{Detection, Event};
use crate::message::StateSample;
use crate::miss::{Breakdown, Cause, Miss, MissKind, WaitEnd};
use crate::time::Nanos;
use swarmrt_scenario::Mode;

use super::miss_tracker::Pending;
use super::{Action, ClockCore, Measure};

/// Why an agent owes no more answers (for the record of a step it completes).
#[derive(Clone, Copy, Debug)]
pub(super) enum Settled<'a> {
    Answer(&'a StateSample),
    Left(Detection),
}

impl<M: Measure> ClockCore<M> {
    /// The probe saw the machine stand still from `start` to `end`.
    pub fn on_machine_stall(&mut self, start: Nanos, end: Nanos) {
        self.misses.machine_stall(start, end);
    }

    /// Agent j's state for tick `step` was not in by `miss_at`.
    pub(super) fn miss_pending(&mut self, j: usize, step: u64, miss_at: Nanos) {
        let frozen = self.is_frozen(j, step);
        let published = self.ledger.published_at(step).unwrap_or(miss_at);
        self.misses.pend(Pending {
            agent: j,
            step,
            published,
            miss_at,
            frozen,
        });
    }

    /// Realtime: a state that answers the gathered tick but left its agent after the
    /// budget is a miss, though the clock took it in before it looked (a starved clock
    /// looks late; the agent's send stamp does not).
    pub(super) fn late_by_its_stamp(
        &mut self,
        j: usize,
        w: &StateSample,
        now: Nanos,
    ) -> Option<Cause> {
        let super::Phase::Gather {
            step,
            miss_at,
            missed: false,
            ..
        } = self.phase
        else {
            return None;
        };
        if self.cfg.mode == Mode::Realtime && w.tick == step && w.sent_at() > miss_at {
            let miss = self.late_state(j, w, miss_at, now)?;
            self.missed(j, step, now);
            self.actions.push(Action::Miss(miss));
            return Some(miss.cause);
        }
        None
    }

    /// Agent j's state for tick `step` missed its deadline, as the clock saw at `now`,
    /// and the tracker holds it (pending, or recorded at once): what follows from it,
    /// the break rule on the count and the miss's event.
    pub(super) fn missed(&mut self, j: usize, step: u64, now: Nanos) {
        self.check_miss_break(step, now);
        self.event(Event::DeadlineMiss { agent: j, step }, now);
    }

    /// A state that left its agent after the deadline, though the clock took it in
    /// before it looked: a miss explained at once; returns its record.
    fn late_state(
        &mut self,
        j: usize,
        w: &StateSample,
        miss_at: Nanos,
        now: Nanos,
    ) -> Option<Miss> {
        let published = self.ledger.published_at(w.tick)?;
        let p = Pending {
            agent: j,
            step: w.tick,
            published,
            miss_at,
            frozen: self.is_frozen(j, w.tick),
        };
        let parts = Breakdown::of(w, published, now);
        let outcome = WaitEnd::Answered {
            parts,
            sent_late: true,
        };
        Some(
            self.misses
                .record(MissKind::State, p, outcome, Some(w), now),
        )
    }

    /// Agent j answered tick `w.tick`: its pending misses of that tick and of the ticks
    /// it slept through are explained; returns the cause of this tick's, if it missed.
    pub(super) fn answered(
        &mut self,
        j: usize,
        w: &StateSample,
        published: Nanos,
        parts: Breakdown,
        now: Nanos,
    ) -> Option<Cause> {
        let (latency, actions) = (&mut self.latency, &mut self.actions);
        self.misses.answered(
            j,
            w,
            (published, parts, now),
            &mut |b| latency.record_skipped(j, b),
            &mut |m| actions.push(Action::Miss(m)),
        )
    }

    /// Agent j's answer sent at `sent` is its newest, late for `cause` if it was.
    pub(super) fn note_answer(&mut self, j: usize, sent: Nanos, cause: Option<Cause>) {
        self.misses.note_answer(j, sent, cause);
    }

    /// Agent j left the roster: its pending misses are explained by how.
    pub(super) fn miss_left(&mut self, j: usize, how: Detection, now: Nanos) {
        for p in self.misses.take(j) {
            self.record(MissKind::State, p, WaitEnd::Left(how), None, now);
        }
    }

    /// Misses older than the ledger keeps, before the deadline of tick `step`, and
    /// every one left at the end (`step` u64::MAX): nothing came.
    pub(super) fn give_up_old_misses(&mut self, step: u64, now: Nanos) {
        let actions = &mut self.actions;
        self.misses
            .give_up(step, now, &mut |m| actions.push(Action::Miss(m)));
    }

    /// Tick `step`, published at `published`, completed over budget when agent j owed no
    /// more answers.
    pub(super) fn step_over_budget(
        &mut self,
        j: usize,
        step: u64,
        published: Nanos,
        why: Settled,
        now: Nanos,
    ) {
        if self.cfg.mode != Mode::Realtime {
            return;
        }
        // A step's "deadline" is its budget from the tick's publication.
        let p = Pending {
            agent: j,
            step,
            published,
            miss_at: published + self.cfg.budget_ns,
            frozen: self.is_frozen(j, step),
        };
        let (outcome, w) = match why {
            Settled::Answer(w) if w.tick == step => {
                let parts = Breakdown::of(w, published, now);
                let sent_late = w.sent_at() > p.miss_at;
                (WaitEnd::Answered { parts, sent_late }, Some(w))
            }
            Settled::Answer(_) => (WaitEnd::Overtaken, None),
            Settled::Left(how) => (WaitEnd::Left(how), None),
        };
        self.record(MissKind::Step, p, outcome, w, now);
    }

    /// The record of `p`, late until `now`, with its cause, handed to the shell.
    fn record(
        &mut self,
        kind: MissKind,
        p: Pending,
        outcome: WaitEnd,
        w: Option<&StateSample>,
        now: Nanos,
    ) -> Cause {
        let miss = self.misses.record(kind, p, outcome, w, now);
        self.actions.push(Action::Miss(miss));
        miss.cause
    }

    /// Whether agent j is frozen now, or an injected freeze of it covered tick `step`.
    fn is_frozen(&self, j: usize, step: u64) -> bool {
        let dt = self.dt_ns.max(1);
        self.timing.is_frozen(j)
            || self.cfg.freezes.iter().any(|f| {
                f.agent == j && f.step <= step && step <= f.step + f.duration_ns.div_ceil(dt)
            })
    }
}
