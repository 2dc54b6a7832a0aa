//! What arrives at the clock: state samples, control messages, deaths found; and what
//! they do to the roster, the latency histograms and the rows.

use crate::event::{Change, Detection, Event, EventRecord, Refusal};
use crate::miss::Breakdown;
use crate::report::Stage;
use crate::time::Nanos;
use swarmrt_scenario::Mode;

use super::misses::Settled;
use super::{Action, ClockCore, Measure, StallPolicy};
use crate::message::{flags, StateSample};

impl<M: Measure> ClockCore<M> {
    /// A state sample arrived at `now`.
    pub fn on_state(&mut self, w: StateSample, now: Nanos) {
        let j = w.state.id as usize;
        if j >= self.cfg.agents || !w.is(flags::VALID) {
            return;
        }
        if let Some(reason) = self.refusal(j, &w) {
            self.refuse(j, w.pid, reason, now);
            return;
        }
        if w.is(flags::REJOIN) && !self.roster.is_alive(j) {
            self.rejoin(j, &w, now);
        }
        if !self.roster.is_alive(j) {
            return;
        }
        if self.ends_its_agent(j, &w, now) {
            return;
        }
        self.roster.set_pid(j, w.pid);
        if w.t_woke_ns != 0 {
            self.journal.answered(j, &w);
        }
        if self.latest[j].is(flags::VALID) && w.state.step <= self.latest[j].state.step {
            return;
        }
        if let Some(lasted) = self.stalls.end(j, now) {
            let stalled_ms = lasted as f64 / 1e6;
            self.event(
                Event::StallEnd {
                    agent: j,
                    step: w.state.step.saturating_sub(1),
                    stalled_ms,
                },
                now,
            );
        }
        self.latest[j] = w;
        self.rows.push(j, w);
        // The answer to a tick (not a catch-up step): record it against that tick, late
        // or not, so a miss shows in the histograms instead of vanishing.
        if w.state.step == w.tick + 1 && w.t_woke_ns != 0 {
            let mut late = None;
            if let Some(published) = self.ledger.published_at(w.tick) {
                let l = &mut self.latency;
                // Another host's state: its bridges measured the network on each way;
                // wake and collect keep only the iceoryx2 hops and the bridges' wake-ups.
                if w.is(flags::REMOTE) && (w.net_tick_ns != 0 || w.net_state_ns != 0) {
                    l.record(Stage::NetworkTick, u64::from(w.net_tick_ns));
                    l.record(Stage::NetworkState, u64::from(w.net_state_ns));
                }
                let parts = Breakdown::of(&w, published, now);
                l.record(Stage::Wake, parts.wake_ns);
                l.record(Stage::Compute, parts.compute_ns);
                l.record(Stage::Send, parts.send_ns);
                l.record(Stage::Collect, parts.collect_ns);
                l.record(Stage::Response, parts.response_ns());
                l.record_agent(j, &parts);
                late = self.answered(j, &w, published, parts, now);
                if self.cfg.timeline {
                    self.answers.push(super::Answer {
                        agent: w.state.id,
                        pid: w.pid,
                        tick: w.tick,
                        woke_ns: w.t_woke_ns,
                        computed_ns: w.t_computed_ns,
                        sent_ns: w.t_sent_ns,
                        collected_ns: now.as_ns(),
                        cpu: w.cpu,
                        net_tick_ns: w.net_tick_ns,
                        net_state_ns: w.net_state_ns,
                    });
                }
            }
            late = late.or(self.late_by_its_stamp(j, &w, now));
            // It settles the tick it answers and any earlier one it overslept.
            self.settle(j, w.tick, Settled::Answer(&w), now);
            self.note_answer(j, w.sent_at(), late);
        }
    }

    /// Why a sample claiming to be agent j must be refused, if it must: it lacks the
    /// run's secret, or another process already is agent j (a respawned agent's first
    /// sample, flagged REJOIN for a dead slot, is the one exception).
    fn refusal(&self, j: usize, w: &StateSample) -> Option<Refusal> {
        if self.cfg.token.is_some_and(|t| t != w.token) {
            return Some(Refusal::WrongToken);
        }
        let owner = self.roster.pid(j);
        let rejoining = w.is(flags::REJOIN) && !self.roster.is_alive(j);
        (owner != 0 && w.pid != owner && !rejoining).then_some(Refusal::DuplicateAgent)
    }

    /// Logs a refused sender once per process.
    fn refuse(&mut self, j: usize, pid: u32, reason: Refusal, now: Nanos) {
        if self.refused.contains(&(j, pid)) {
            return;
        }
        self.refused.push((j, pid));
        self.faults.refused += 1;
        self.event(
            Event::Refused {
                agent: j,
                pid,
                reason,
            },
            now,
        );
    }

    /// A state that takes its agent out, if it is one: its law failed, or the state is
    /// not finite. Nobody perceives it; the agent leaves the roster and is killed. (A
    /// failed law's traceback is the shell's to add to its event: the core does no IO.)
    fn ends_its_agent(&mut self, j: usize, w: &StateSample, now: Nanos) -> bool {
        let (agent, pid, step) = (j, w.pid, w.state.step);
        let (event, how) = if w.is(flags::LAW_ERROR) {
            self.faults.law_errors += 1;
            let error = None;
            (
                Event::LawError {
                    agent,
                    pid,
                    step,
                    error,
                },
                Detection::LawError,
            )
        } else if !w.state.is_finite() {
            self.faults.faulty += 1;
            (Event::Faulty { agent, pid, step }, Detection::Faulty)
        } else {
            return false;
        };
        self.event(event, now);
        self.actions.push(Action::Kill { agent, pid });
        self.roster.set_killed(j, now);
        self.mark_dead(j, self.gathering(), how, Some(now), now);
        true
    }

    /// Agents silent past the stall timeout in the gather of `step`: a `stall` event
    /// each, and under [`StallPolicy::Drop`] they leave the roster.
    pub(super) fn find_stalls(&mut self, step: u64, now: Nanos) {
        let realtime_steps = self.cfg.stall_timeout_ns.div_ceil(self.dt_ns.max(1)).max(1);
        for j in 0..self.cfg.agents {
            if !self.roster.is_alive(j) || self.has(j, step) || self.stalls.is_stalled(j) {
                continue;
            }
            let waited_ns = match self.cfg.mode {
                Mode::Realtime => {
                    let behind = step.saturating_sub(self.latest[j].state.step + 1);
                    if behind < realtime_steps {
                        continue;
                    }
                    behind * self.dt_ns
                }
                Mode::Lockstep | Mode::Fast => now.since(self.tick_published),
            };
            if waited_ns < self.cfg.stall_timeout_ns {
                continue;
            }
            self.faults.stalls += 1;
            self.stalls.begin(j, now - waited_ns);
            let waited_ms = waited_ns as f64 / 1e6;
            self.event(
                Event::Stall {
                    agent: j,
                    step: step - 1,
                    waited_ms,
                },
                now,
            );
            if self.cfg.stall_policy == StallPolicy::Drop {
                self.stalls.end(j, now);
                self.mark_dead(j, step, Detection::Stalled, None, now);
            }
        }
    }

    /// The shell found agent j gone (after [`Poll::FindDead`]); it leaves from `step`.
    pub fn on_death(&mut self, j: usize, step: u64, how: Detection, now: Nanos) {
        if j < self.cfg.agents {
            self.mark_dead(j, step, how, None, now);
        }
    }

    /// Agent j owes no more answers up to tick `through`: the ticks it completes get
    /// their step latency, and a step over the budget its record.
    pub(super) fn settle(&mut self, j: usize, through: u64, why: Settled, now: Nanos) {
        let latency = &mut self.latency;
        let budget = self.cfg.budget_ns;
        let mut over = Vec::new();
        let mut settled = self.cfg.timeline.then_some(&mut self.settled);
        let break_over = match self.cfg.break_on {
            Some(super::BreakOn::Step { over_ns }) => over_ns,
            _ => u64::MAX,
        };
        let mut breaking = None;
        self.ledger.settle(j, through, |step, published| {
            let ns = now.since(published);
            latency.record(Stage::Step, ns);
            if let Some(s) = settled.as_mut() {
                s.push((step, ns));
            }
            if ns > break_over && breaking.is_none() {
                breaking = Some((step, ns));
            }
            if ns > budget {
                over.push((step, published));
            }
        });
        for (step, published) in over {
            self.step_over_budget(j, step, published, why, now);
        }
        if let Some((step, ns)) = breaking {
            self.check_step_break(step, ns, now);
        }
    }

    pub(super) fn event(&mut self, e: Event, now: Nanos) {
        self.actions
            .push(Action::Event(EventRecord::new(e, self.cfg.dt, now.as_ns())));
    }

    /// A respawned agent's first sample: it is in the roster again from its step.
    pub(super) fn rejoin(&mut self, j: usize, w: &StateSample, now: Nanos) {
        if !self.roster.join(j, w.state.step) {
            return;
        }
        self.faults.rejoins += 1;
        // Its old samples are history: rows restart from the rejoin step.
        self.rows.clear(j);
        self.latest[j] = StateSample::default();
        let (epoch, live) = (self.roster.epoch(), self.roster.live());
        self.event(
            Event::Rejoin {
                agent: j,
                pid: w.pid,
                step: w.state.step,
            },
            now,
        );
        self.event(
            Event::RosterChange {
                agent: j,
                change: Change::Joined,
                step: w.state.step,
                epoch,
                live,
            },
            now,
        );
    }

    /// Realtime: the states of `step` not in by the deadline.
    pub(super) fn deadline_missed(&mut self, step: u64, miss_at: Nanos, now: Nanos) {
        self.give_up_old_misses(step - 1, now);
        for j in 0..self.cfg.agents {
            if self.roster.is_alive(j) && !self.has(j, step) {
                self.miss_pending(j, step - 1, miss_at);
                self.missed(j, step - 1, now);
            }
        }
    }

    /// Kills agent j (scheduled) and takes it out of the roster from `step`.
    pub(super) fn kill(&mut self, j: usize, step: u64, now: Nanos) {
        if !self.roster.is_alive(j) {
            return;
        }
        let pid = self.roster.pid(j);
        if pid != 0 {
            self.actions.push(Action::Kill { agent: j, pid });
        }
        self.roster.set_killed(j, now);
        self.faults.kills += 1;
        self.event(
            Event::Kill {
                agent: j,
                pid,
                step,
            },
            now,
        );
        self.mark_dead(j, step, Detection::Scheduled, Some(now), now);
    }

    /// Takes agent j out of the roster from `step`. `died`: when it died (if known),
    /// for the detection latency.
    pub(super) fn mark_dead(
        &mut self,
        j: usize,
        step: u64,
        how: Detection,
        died: Option<Nanos>,
        now: Nanos,
    ) {
        if !self.roster.leave(j, step) {
            // Out already (a scheduled kill): the supervisor confirms the exit, once
            // (an agent on another host is reported by its bridge too).
            if how == Detection::Supervisor && self.roster.confirm_exit(j) {
                let exit_ms = now.since(died.unwrap_or(Nanos::ZERO)) as f64 / 1e6;
                self.event(
                    Event::ExitConfirmed {
                        agent: j,
                        step,
                        exit_ms,
                    },
                    now,
                );
            }
            return;
        }
        // A dead agent owes no answer: its late states are explained, and the ticks it
        // held up complete now.
        self.miss_left(j, how, now);
        self.settle(j, u64::MAX, Settled::Left(how), now);
        self.faults.deaths += 1;
        let noticed = match how {
            Detection::Supervisor | Detection::PidGone => {
                self.faults.died += 1;
                true
            }
            Detection::Partition => {
                self.faults.partitioned += 1;
                false
            }
            Detection::Stalled => {
                self.faults.dropped += 1;
                false
            }
            // Counted where they happen: kills and faulty states.
            Detection::Scheduled | Detection::Faulty | Detection::LawError => false,
        };
        let detection_ms = died
            .filter(|_| noticed)
            .map(|died| now.since(died) as f64 / 1e6);
        self.detection_ms.extend(detection_ms);
        let pid = self.roster.pid(j);
        self.event(
            Event::DeathDetected {
                agent: j,
                pid,
                detected_by: how,
                step,
                detection_ms,
            },
            now,
        );
        let (epoch, live) = (self.roster.epoch(), self.roster.live());
        self.event(
            Event::RosterChange {
                agent: j,
                change: Change::Left,
                step,
                epoch,
                live,
            },
            now,
        );
    }

    pub(super) fn emit_rows(&mut self, current: u64, flush: bool, now: Nanos) {
        for (step, frames) in self.rows.emit(current, flush, &self.roster) {
            self.journal.row(step, frames.iter().map(|f| f.id));
            self.actions.push(Action::Rows { step, frames });
        }
        for (agent, step, rows) in self.rows.take_gaps() {
            self.event(Event::RowsLost { agent, step, rows }, now);
        }
    }
}
