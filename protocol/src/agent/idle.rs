//! What an agent does while no tick arrives: announce itself until the first, check
//! that a run exists, watch a silent clock, and say when it next needs to be asked.

use super::{AgentCore, Idle, MS};
use crate::message::TickEntry;
use crate::time::Nanos;

/// While the clock is silent past its timeout, how often [`AgentCore::on_idle`] asks
/// the shell again whether the clock's process still exists.
pub const RECHECK_CLOCK_NS: u64 = 100 * MS;

impl<T: AsRef<[TickEntry]>> AgentCore<T> {
    /// Nothing arrived by `now`.
    pub fn on_idle(&mut self, now: Nanos) -> Idle {
        let started = *self.started.get_or_insert(now);
        match self.last_tick {
            None => {
                let waited_ns = now.since(started);
                if waited_ns > self.cfg.startup_timeout_ns {
                    return Idle::StartupTimeout;
                }
                if waited_ns > self.cfg.run_absent_ns && !self.run_checked {
                    self.run_checked = true;
                    return Idle::CheckRun { waited_ns };
                }
                if !self.cfg.rejoin && now.since(self.last_announce) > self.cfg.announce_every_ns {
                    self.last_announce = now;
                    return Idle::Announce(self.wire(&self.own_sample));
                }
                Idle::Wait
            }
            Some(last) => {
                let silent_ns = now.since(last);
                if now >= self.clock_check_at(last) {
                    self.last_check = now;
                    Idle::CheckClock {
                        silent_ns,
                        clock_pid: self.clock_pid,
                        bridged: self.bridged,
                    }
                } else {
                    Idle::Wait
                }
            }
        }
    }

    /// When [`AgentCore::on_idle`] next has something to do if no tick arrives first
    /// (`None` before [`AgentCore::announce`]): the shell sleeps until then, or until a
    /// tick wakes it.
    pub fn poll_timeout(&self) -> Option<Nanos> {
        let started = self.started?;
        Some(match self.last_tick {
            None => {
                let mut at = started + self.cfg.startup_timeout_ns + 1;
                if !self.run_checked {
                    at = at.min(started + self.cfg.run_absent_ns + 1);
                }
                if !self.cfg.rejoin {
                    at = at.min(self.last_announce + self.cfg.announce_every_ns + 1);
                }
                at
            }
            Some(last) => self.clock_check_at(last),
        })
    }

    /// The first time at which the clock, silent since `last`, is to be checked: past
    /// its timeout, and (a lost bridge being a partition that a new bridge may end) past
    /// the bridge's patience; again every [`RECHECK_CLOCK_NS`] after.
    fn clock_check_at(&self, last: Nanos) -> Nanos {
        let mut at = last + self.cfg.clock_timeout_ns + 1;
        if self.bridged {
            at = at.max(last + self.cfg.bridge_patience_ns);
        }
        if self.last_check > last {
            at = at.max(self.last_check + RECHECK_CLOCK_NS);
        }
        at
    }
}
