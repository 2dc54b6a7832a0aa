//! The clock's rules of a run, as a pure state machine.
//!
//! The shell (the clock process) owns the transport and the OS clock. It asks the core
//! what to do next with [`ClockCore::poll`], feeds it what arrives ([`ClockCore::on_state`],
//! [`ClockCore::on_control`], [`ClockCore::on_death`]) stamped with the time it arrived,
//! and carries out the [`Action`]s the core queues. The core never reads a clock, so a
//! test drives a whole run, deadlines included, with made-up times.
//!
//! A step k: scheduled kills happen at the step boundary; tick k (the snapshot: every
//! agent's newest sample and the roster) is published at t0 + k·dt when paced; then the
//! step-(k+1) states are gathered. How long the gather waits is the [`Mode`]:
//! lockstep and fast until every live agent has answered; realtime until the next
//! deadline, when a missing state is a deadline miss and the neighbours perceive the
//! agent's previous (stale) sample in the next tick.

use swarmrt_scenario::Mode;

mod breaks;
mod config;
mod control;
mod faults;
mod inputs;
mod journal;
mod measure;
mod miss_tracker;
mod misses;
mod output;
mod queries;
mod report;
mod stall_watch;
mod tick;
mod timing_faults;

pub use crate::report::Broke;
pub use breaks::BreakOn;
pub use config::{ClockConfig, StallPolicy};
pub use measure::Measure;
pub use output::{Action, Answer, Poll};

use crate::event::Event;
use crate::kills::KillSchedule;
use crate::ledger::TickLedger;
use crate::message::{flags, AgentState, StateSample, TickEntry, TickHeader, TICK_STOP};
use crate::report::{FaultReport, Stage};
use crate::roster::Roster;
use crate::rows::{RowAssembler, GRACE};
use crate::time::Nanos;

const MS: u64 = 1_000_000;

/// How long before a tick's instant the clock stops listening and sleeps precisely.
pub const LISTEN_MARGIN_NS: u64 = 300_000;

/// Realtime: an agent this many steps behind makes the clock look for dead agents.
pub const SILENT_STEPS: u64 = 5;

/// Lockstep/fast: how often a stalled gather looks for dead agents.
const REAP_EVERY_NS: u64 = 20 * MS;

/// The longest the core lets the shell wait without polling again.
const MAX_WAIT_NS: u64 = 50 * MS;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Waiting for every agent's step-0 sample.
    Startup {
        since: Option<Nanos>,
    },
    /// Tick `step` is next; its kills are done.
    Tick {
        step: u64,
    },
    /// Gathering the states of `step + 1`.
    Gather {
        step: u64,
        /// Realtime: a state not in by then is a deadline miss (tick due + budget).
        miss_at: Nanos,
        /// Realtime: the next tick is due.
        next_due: Nanos,
        missed: bool,
        reaped: bool,
    },
    /// The stop tick is next; `step` ticks were run.
    Stopping {
        step: u64,
        completed: bool,
    },
    Done,
}

/// The clock of one run, without I/O. What it measures goes into `M` (see [`Measure`]).
pub struct ClockCore<M> {
    cfg: ClockConfig,
    dt_ns: u64,
    phase: Phase,
    /// Each agent's newest sample.
    latest: Vec<StateSample>,
    roster: Roster,
    rows: RowAssembler,
    ledger: TickLedger,
    latency: M,
    faults: FaultReport,
    detection_ms: Vec<f64>,
    /// `cfg.kills`, taken as the run reaches them.
    kills: KillSchedule,
    /// The injected freezes and slow windows in force.
    timing: timing_faults::TimingFaults,
    stop_requested: bool,
    /// `--break-on`: the break that stopped the run.
    broke: Option<Broke>,
    /// When step 0's tick was due, and when the run ended.
    t0: Option<Nanos>,
    /// When the run's first tick was due (t0 before any re-anchoring): the pace's start.
    started: Option<Nanos>,
    /// From the clock's first poll to the first tick: the start-up of every agent.
    startup_ns: u64,
    ended: Nanos,
    /// Ticks run before the stop tick, and whether that was all of them.
    ran: u64,
    completed: bool,
    tick_published: Nanos,
    last_reap: Nanos,
    actions: Vec<Action>,
    /// (agent, pid) of refused senders (agent usize::MAX: a control sender), logged once.
    refused: Vec<(usize, u32)>,
    /// The stalls detected: each stalled agent's silence, the time lost to them.
    stalls: stall_watch::StallWatch,
    /// Why the run ended early, if it did.
    failure: Option<String>,
    /// Realtime: the misses as they unfold, and every one explained.
    misses: miss_tracker::MissTracker,
    /// With [`ClockConfig::timeline`]: the answers of the current gather, and how many
    /// agents its tick went to.
    answers: Vec<Answer>,
    tick_expected: u32,
    /// With [`ClockConfig::timeline`]: the steps whose latency became known in the
    /// current gather, with it (ns).
    settled: Vec<(u64, u64)>,
    /// What the journal must hold of the run so far.
    journal: journal::JournalTracker,
}

impl<M: Measure> ClockCore<M> {
    pub fn new(mut cfg: ClockConfig) -> Self {
        let n = cfg.agents;
        // A state is late anyway once the next tick is due.
        cfg.budget_ns = cfg.budget_ns.min(cfg.dt_ns());
        ClockCore {
            dt_ns: cfg.dt_ns(),
            latency: M::new(n, cfg.budget_ns),
            rows: RowAssembler::new(n, cfg.last),
            ledger: TickLedger::new(GRACE as usize),
            latest: vec![StateSample::default(); n],
            roster: Roster::new(n),
            faults: FaultReport::default(),
            detection_ms: Vec::new(),
            kills: KillSchedule::new(cfg.kills.clone()),
            timing: timing_faults::TimingFaults::new(n),
            stop_requested: false,
            broke: None,
            t0: None,
            started: None,
            startup_ns: 0,
            ended: Nanos::ZERO,
            ran: 0,
            completed: false,
            tick_published: Nanos::ZERO,
            last_reap: Nanos::ZERO,
            refused: Vec::new(),
            stalls: stall_watch::StallWatch::new(n),
            failure: None,
            misses: miss_tracker::MissTracker::new(n),
            answers: Vec::new(),
            settled: Vec::new(),
            tick_expected: 0,
            journal: journal::JournalTracker::new(n),
            phase: Phase::Startup { since: None },
            actions: Vec::new(),
            cfg,
        }
    }

    /// The actions queued since the last call, in order (the journal's records last).
    pub fn take_actions(&mut self) -> Vec<Action> {
        let mut actions = std::mem::take(&mut self.actions);
        actions.extend(self.journal.take().into_iter().map(Action::Journal));
        actions
    }

    /// What to do next, at time `now`.
    pub fn poll(&mut self, now: Nanos) -> Poll {
        if self.timing.any_frozen() {
            self.thaw_due(now, false);
        }
        match self.poll_phase(now) {
            Poll::Wait { until } => Poll::Wait {
                until: self.timing.next_thaw().map_or(until, |t| until.min(t)),
            },
            p => p,
        }
    }

    fn poll_phase(&mut self, now: Nanos) -> Poll {
        loop {
            match self.phase {
                Phase::Startup { since } => {
                    let since = since.unwrap_or(now);
                    self.phase = Phase::Startup { since: Some(since) };
                    if self.stop_requested {
                        self.stop(0, false, now);
                        continue;
                    }
                    let missing = self.missing();
                    if missing.is_empty() {
                        self.t0 = Some(now);
                        self.started = Some(now);
                        self.startup_ns = now.since(since);
                        self.enter_tick(0, now);
                        continue;
                    }
                    if now.since(since) > self.cfg.startup_timeout_ns {
                        self.event(
                            Event::StartupTimeout {
                                missing: missing.clone(),
                            },
                            now,
                        );
                        self.stop(0, false, now);
                        return Poll::StartupTimeout { missing };
                    }
                    return Poll::Wait {
                        until: now + 20 * MS,
                    };
                }
                Phase::Tick { step } => {
                    if self.stop_requested {
                        self.stop(step, false, now);
                        continue;
                    }
                    if !self.cfg.mode.paced() {
                        return Poll::Publish { at: None };
                    }
                    let due = self.due(step);
                    if now + LISTEN_MARGIN_NS < due {
                        return Poll::Wait {
                            until: due - LISTEN_MARGIN_NS,
                        };
                    }
                    return Poll::Publish { at: Some(due) };
                }
                Phase::Gather { step, .. } => {
                    if let Some(p) = self.poll_gather(step, now) {
                        return p;
                    }
                }
                Phase::Stopping { .. } => return Poll::Publish { at: None },
                Phase::Done => return Poll::Done,
            }
        }
    }

    /// One look at a gather: `None` when the step ended (the phase moved on).
    fn poll_gather(&mut self, step: u64, now: Nanos) -> Option<Poll> {
        let Phase::Gather {
            miss_at,
            next_due,
            mut missed,
            reaped,
            ..
        } = self.phase
        else {
            return None;
        };
        self.check_waiting_break(now);
        if self.stop_requested {
            self.stop(step, false, now);
            return None;
        }
        if self.gathered(step + 1) {
            self.end_step(step, now);
            return None;
        }
        if self.cfg.mode == Mode::Realtime && now >= miss_at && !missed {
            self.deadline_missed(step + 1, miss_at, now);
            self.find_stalls(step + 1, now);
            missed = true;
            self.phase = Phase::Gather {
                step,
                miss_at,
                next_due,
                missed,
                reaped,
            };
        }
        match self.cfg.mode {
            Mode::Realtime if now >= next_due => {
                // An agent silent for several steps may be dead without anyone to
                // report it (started by hand): look, but rarely.
                let look = !reaped
                    && self.silent_for(step + 1, SILENT_STEPS)
                    && now.since(self.last_reap) > self.cfg.reap_after_ns;
                self.phase = Phase::Gather {
                    step,
                    miss_at,
                    next_due,
                    missed,
                    reaped: true,
                };
                if look {
                    self.last_reap = now;
                    return Some(Poll::FindDead { step: step + 1 });
                }
                // Live agents whose state of step + 1 missed the next tick: it carries
                // their previous sample. (A gathered step has none: no count there.)
                let stale = (0..self.cfg.agents)
                    .filter(|&j| self.roster.is_alive(j) && !self.has(j, step + 1))
                    .count();
                self.latency.stale(stale as u64);
                self.end_step(step, now);
                None
            }
            Mode::Realtime => Some(Poll::Wait {
                until: if missed { next_due } else { miss_at }.min(now + MAX_WAIT_NS),
            }),
            Mode::Lockstep | Mode::Fast => {
                // Only a gather older than the timeout can hold a stall: no O(N) look
                // at every wake.
                if now.since(self.tick_published) >= self.cfg.stall_timeout_ns {
                    self.find_stalls(step + 1, now);
                }
                let stalled = now.since(self.tick_published) > self.cfg.reap_after_ns;
                if stalled && now.since(self.last_reap) >= REAP_EVERY_NS {
                    self.last_reap = now;
                    return Some(Poll::FindDead { step: step + 1 });
                }
                Some(Poll::Wait {
                    until: now + REAP_EVERY_NS,
                })
            }
        }
    }

    /// When tick `step` is due (paced modes).
    fn due(&self, step: u64) -> Nanos {
        self.t0.unwrap_or(Nanos::ZERO) + step * self.dt_ns
    }

    /// Moves to tick `step`, doing the kills scheduled for it first (at the step
    /// boundary: deterministic).
    fn enter_tick(&mut self, step: u64, now: Nanos) {
        while let Some(j) = self.kills.pop_due(step) {
            self.kill(j, step, now);
        }
        self.timing_faults(step, now);
        self.phase = Phase::Tick { step };
    }

    /// Ends the run early, with a reason for the summary and the log.
    fn fail(&mut self, reason: &str, step: u64, now: Nanos) {
        self.failure = Some(reason.to_string());
        self.event(
            Event::RunFailed {
                reason: reason.to_string(),
            },
            now,
        );
        self.stop(step, false, now);
    }

    fn stop(&mut self, step: u64, completed: bool, now: Nanos) {
        self.give_up_old_misses(u64::MAX, now);
        self.thaw_due(now, true);
        self.latency.roll_interval(now.as_ns(), true);
        self.ended = now;
        if self.cfg.timeline {
            self.actions.push(Action::TimelineEnd {
                ended_ns: now.as_ns(),
            });
        }
        self.ran = step;
        self.completed = completed;
        self.phase = Phase::Stopping { step, completed };
    }

    fn end_step(&mut self, step: u64, now: Nanos) {
        self.emit_rows(step, false, now);
        if self.cfg.timeline {
            self.actions.push(Action::Timeline {
                step,
                published_ns: self.tick_published.as_ns(),
                expected: self.tick_expected,
                answers: std::mem::take(&mut self.answers),
                settled: std::mem::take(&mut self.settled),
            });
        }
        self.latency.roll_interval(now.as_ns(), false);
        self.actions.push(Action::StepDone { step });
        // A step whose agents all died ends with nobody gathered: checked once a step.
        if self.roster.live() == 0 && !self.cfg.respawn {
            self.fail(
                "every agent is dead and none will be respawned",
                step + 1,
                now,
            );
        } else if step >= self.cfg.last {
            self.stop(step + 1, true, now);
        } else {
            self.enter_tick(step + 1, now);
        }
    }
}
