//! Timing faults the clock injects. A freeze stops an agent's process (SIGSTOP) at a
//! step boundary and lets it go on (SIGCONT) a wall time later; a slow agent is asked,
//! in its tick entry, to burn extra compute. Neither changes what an agent computes,
//! so lockstep stays bit-identical to a run without them.

use crate::event::Event;

use super::{Action, ClockCore, Measure};

/// An agent the clock froze, and when to let it go.
#[derive(Clone, Copy, Debug)]
pub(super) struct Frozen {
    until_ns: u64,
    pub(super) agent: usize,
    pid: u32,
}

impl<M: Measure> ClockCore<M> {
    /// At the boundary of `step` (before its tick): freezes the agents whose freeze
    /// starts here, and sets every agent's extra compute for this tick.
    pub(super) fn timing_faults(&mut self, step: u64, now: u64) {
        while let Some(&s) = self.cfg.freezes.get(self.next_freeze) {
            if s.step > step {
                break;
            }
            self.next_freeze += 1;
            let pid = self.roster.pid(s.agent);
            if !self.roster.is_alive(s.agent) || pid == 0 {
                continue;
            }
            self.frozen.push(Frozen {
                until_ns: now + s.duration_ns,
                agent: s.agent,
                pid,
            });
            self.faults.frozen += 1;
            self.actions.push(Action::Freeze {
                agent: s.agent,
                pid,
            });
            let duration_ms = s.duration_ns as f64 / 1e6;
            self.event(
                Event::Freeze {
                    agent: s.agent,
                    step,
                    duration_ms,
                },
                now,
            );
        }
        if self.cfg.slows.is_empty() {
            return;
        }
        self.extra_us.fill(0);
        let mut started = Vec::new();
        for w in &self.cfg.slows {
            if w.from <= step && step < w.to && self.roster.is_alive(w.agent) {
                let e = &mut self.extra_us[w.agent];
                *e = e.saturating_add(w.extra_us);
                if w.from == step {
                    started.push(*w);
                }
            }
        }
        self.faults.slow_steps += self.extra_us.iter().filter(|&&e| e > 0).count() as u64;
        for w in started {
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
    pub(super) fn thaw_due(&mut self, now: u64, all: bool) {
        let step = self.gathering();
        let mut i = 0;
        while i < self.frozen.len() {
            let f = self.frozen[i];
            if !all && f.until_ns > now {
                i += 1;
                continue;
            }
            self.frozen.swap_remove(i);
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

    /// When the next frozen agent is due to go on.
    pub(super) fn next_thaw_ns(&self) -> Option<u64> {
        self.frozen.iter().map(|f| f.until_ns).min()
    }
}
