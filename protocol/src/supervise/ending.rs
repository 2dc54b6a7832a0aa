//! How a run ends, for the supervisor: a stop signal repeated until the clock obeys
//! (then the clock killed), and the wind-down of the others once the clock is gone.

use super::{Child, Order, Sig, SupervisorCore, WindDown};
use crate::message::Control;
use crate::time::Nanos;

impl SupervisorCore {
    /// Ctrl-C (or SIGTERM) is in force at `now`: call on every turn of the loop while it
    /// is, until the clock has exited.
    pub fn on_stop_signal(&mut self, now: Nanos) {
        let t = self.cfg.timeouts;
        let first = *self.stop_first.get_or_insert(now);
        let resend = self
            .stop_last
            .is_none_or(|last| now.since(last) > crate::timeouts::ns(t.stop_resend));
        if !self.interrupted || resend {
            self.interrupted = true;
            self.orders.push(Order::Tell(Control::Stop));
            self.stop_last = Some(now);
        }
        if now.since(first) > crate::timeouts::ns(t.stop_kill) && !self.stop_killed {
            if let Some(pid) = self.clock {
                self.orders.push(Order::Signal {
                    pid,
                    sig: Sig::Kill,
                });
                self.stop_killed = true;
            }
        }
    }

    /// The clock is gone: how the others' exit is waited for. The first call starts
    /// the wind-down (after a stop, agents still starting never saw a tick, so they are
    /// sent SIGTERM); call again at each `until` or exit.
    pub fn wind_down(&mut self, now: Nanos) -> WindDown {
        let t = self.cfg.timeouts;
        let (deadline, forced) = match self.winding {
            Some(w) => w,
            None => {
                if self.interrupted {
                    self.signal_others(Sig::Term);
                }
                let w = (now + t.wind_down, false);
                self.winding = Some(w);
                w
            }
        };
        if self.alive + self.bridges_alive == 0 {
            return WindDown::Done;
        }
        if now < deadline {
            return WindDown::Wait { until: deadline };
        }
        if forced {
            return WindDown::Done;
        }
        self.signal_others(Sig::Kill);
        let until = now + t.wind_down_forced;
        self.winding = Some((until, true));
        WindDown::Wait { until }
    }

    /// Signals every live agent and bridge.
    fn signal_others(&mut self, sig: Sig) {
        for (&pid, child) in &self.who {
            if *child != Child::Clock {
                self.orders.push(Order::Signal { pid, sig });
            }
        }
    }
}
