//! Timing faults the clock injects. A freeze stops an agent's process (SIGSTOP) at a
//! step boundary and lets it go on (SIGCONT) a wall time later; a slow agent is asked,
//! in its tick entry, to burn extra compute. Neither changes what an agent computes,
//! so lockstep stays bit-identical to a run without them.

use crate::event::Event;
use crate::time::Nanos;

use super::{Action, ClockCore, Measure};

impl<M: Measure> ClockCore<M> {
    /// At the boundary of `step` (before its tick): freezes the agents whose freeze
    /// starts here, and sets every agent's extra compute for this tick.
    pub(super) fn timing_faults(&mut self, step: u64, now: Nanos) {
        let roster = &self.roster;
        let started = self.timing.at_boundary(
            (step, now),
            (&self.cfg.freezes, &self.cfg.slows),
            |j| Some(roster.pid(j)).filter(|&pid| roster.is_alive(j) && pid != 0),
            |j| roster.is_alive(j),
        );
        for (f, duration_ns) in started.frozen {
            self.faults.frozen += 1;
            self.actions.push(Action::Freeze {
                agent: f.agent,
                pid: f.pid,
            });
            let duration_ms = duration_ns as f64 / 1e6;
            self.event(
                Event::Freeze {
                    agent: f.agent,
                    step,
                    duration_ms,
                },
                now,
            );
        }
        self.faults.slow_steps += started.slow_agents;
        for w in started.slow {
            let event = Event::Slow {
                agent: w.agent,
                step,
                steps: w.to - w.from,
                extra_ms: f64::from(w.extra_us) / 1e3,
            };
            self.event(event, now);
        }
    }

    /// Lets go of the frozen agents whose freeze is over, or of all of them (`all`: the
    /// run is stopping, and a frozen agent could not hear the stop).
    pub(super) fn thaw_due(&mut self, now: Nanos, all: bool) {
        let step = self.gathering();
        for f in self.timing.thaw_due(now, all) {
            self.actions.push(Action::Thaw {
                agent: f.agent,
                pid: f.pid,
            });
            self.event(
                Event::Thaw {
                    agent: f.agent,
                    step,
                },
                now,
            );
        }
    }
}
