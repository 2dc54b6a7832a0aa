//! A tick as the clock publishes it: its header, each agent's entry, and what
//! publishing it starts (the gather, the step's kills and faults, the interval logs).

use super::*;

impl<M: Measure> ClockCore<M> {
    /// The header of the tick [`Poll::Publish`] asked for.
    pub fn tick_header(&self, published: Nanos) -> TickHeader {
        let (step, tick_flags) = match self.phase {
            Phase::Stopping { step, .. } => (step, TICK_STOP),
            Phase::Tick { step } => (step, 0),
            _ => (self.gathering(), TICK_STOP),
        };
        TickHeader {
            step,
            epoch: self.roster.epoch(),
            t_published_ns: published.as_ns(),
            scenario_hash: self.cfg.scenario_hash,
            flags: tick_flags,
            agents: self.cfg.agents as u32,
            clock_pid: self.cfg.pid,
            _pad: 0,
        }
    }

    /// Entry j of the tick: agent j's newest sample (stale if it missed a deadline)
    /// and whether it is in the roster.
    pub fn tick_entry(&self, j: usize) -> TickEntry {
        let w = &self.latest[j];
        let flags = (w.state.flags & flags::VALID)
            | if self.roster.is_alive(j) {
                flags::ALIVE
            } else {
                0
            }
            | if self.roster.is_partitioned(j) {
                flags::PARTITIONED
            } else {
                0
            };
        TickEntry {
            state: AgentState {
                id: j as u32,
                flags,
                ..w.state
            },
            pid: w.pid,
            extra_us: self.timing.extra_us(j),
        }
    }

    /// Whether agent j's newest state came from another host (through a bridge): the
    /// shell signals it through the bridge, and only the bridge can tell it is gone.
    pub fn is_remote(&self, j: usize) -> bool {
        self.latest.get(j).is_some_and(|w| w.is(flags::REMOTE))
    }

    /// How many agents of the clock's own host answer the tick about to go out: the
    /// roster's, less those on other hosts (their states come through the bridge).
    pub fn local_answers(&self) -> u32 {
        let local = |&j: &usize| self.roster.is_alive(j) && !self.is_remote(j);
        (0..self.cfg.agents).filter(local).count() as u32
    }

    /// Whether the run's first tick is still to come (the start-up barrier).
    pub fn before_first_tick(&self) -> bool {
        self.started.is_none()
    }

    /// The tick [`Poll::Publish`] asked for went out at `published`.
    pub fn published(&mut self, published: Nanos) {
        match self.phase {
            Phase::Tick { step } => {
                self.journal.tick(step, &self.latest, &self.roster);
                self.ledger.published(step, published, self.roster.alive());
                self.tick_published = published;
                self.tick_expected = self.roster.live() as u32;
                self.latency.begin_intervals(published.as_ns());
                // Lockstep after a stall: pace at dt from now on instead of rushing
                // through the missed ticks, so the pace counts the time lost.
                let due = self.due(step);
                if self.cfg.mode == Mode::Lockstep && published > due + self.dt_ns {
                    if let Some(t0) = self.t0.as_mut() {
                        *t0 += published.since(due);
                    }
                }
                if self.cfg.mode == Mode::Realtime {
                    let late = published.since(self.due(step));
                    self.latency.record(Stage::TickJitter, late);
                }
                self.phase = Phase::Gather {
                    step,
                    miss_at: self.due(step) + self.cfg.budget_ns,
                    next_due: self.due(step + 1),
                    missed: false,
                    reaped: false,
                };
            }
            Phase::Stopping { step, completed } => {
                if completed {
                    self.emit_rows(self.cfg.last, true, published);
                } else {
                    // Interrupted: only complete steps, never a torn one.
                    self.emit_rows(step, false, published);
                }
                self.journal.end();
                self.phase = Phase::Done;
            }
            _ => {}
        }
    }
}
