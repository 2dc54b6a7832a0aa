//! What the supervisor tells the clock: a stop, a death it reaped, a respawn, a host
//! cut off; obeyed only with the run's secret.

use crate::event::{Detection, Event};
use crate::message::{Control, ControlMessage};
use crate::time::Nanos;

use super::{ClockCore, Measure};

impl<M: Measure> ClockCore<M> {
    /// A control message arrived at `now`: obeyed only with the run's secret.
    pub fn on_control_message(&mut self, m: &ControlMessage, now: Nanos) {
        if self.cfg.token.is_some_and(|t| t != m.token) {
            if !self.refused.contains(&(usize::MAX, m.sender)) {
                self.refused.push((usize::MAX, m.sender));
                self.faults.refused += 1;
                self.event(Event::ControlRefused { pid: m.sender }, now);
            }
            return;
        }
        if let Some(c) = m.control() {
            self.on_control(c, now);
        }
    }

    /// A control message from the supervisor arrived at `now`.
    pub fn on_control(&mut self, c: Control, now: Nanos) {
        if self.is_over() {
            // After the stop tick agents exit because they were told to: not news.
            return;
        }
        match c {
            Control::Stop => self.stop_requested = true,
            Control::Dead {
                agent, exited_ns, ..
            } => {
                let j = agent as usize;
                if j < self.cfg.agents {
                    // It was in the tick before the gathered step: it leaves from that step.
                    let exited = (exited_ns > 0).then(|| Nanos::from_ns(exited_ns));
                    let died = self.roster.killed_at(j).or(exited);
                    self.mark_dead(j, self.gathering(), Detection::Supervisor, died, now);
                }
            }
            Control::Partitioned { agent } => {
                let j = agent as usize;
                if j < self.cfg.agents {
                    self.roster.set_partitioned(j);
                    self.mark_dead(j, self.gathering(), Detection::Partition, Some(now), now);
                }
            }
            Control::Respawned { agent, pid } => {
                if (agent as usize) < self.cfg.agents {
                    self.faults.respawns += 1;
                    let step = self.gathering();
                    self.event(
                        Event::Respawn {
                            agent: agent as usize,
                            pid,
                            step,
                        },
                        now,
                    );
                }
            }
        }
    }
}
