//! The clock host's bridge watching its clock: whether the run exists at all, and
//! whether the clock is gone. The same questions an agent asks while no tick arrives
//! ([`crate::Idle`]), on the same nanosecond time base, decided here and answered by
//! the shell (which looks at the processes).

use crate::time::Nanos;
use crate::timeouts::{ns, Timeouts};

/// What the bridge should look at while no tick arrives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Watch {
    /// Nothing to do.
    Wait,
    /// No tick for `waited_ns` since the start: does a process tick this run? If none
    /// does, the run does not exist. Asked once.
    CheckRun { waited_ns: u64 },
    /// The clock has been silent for `silent_ns`: is its process `clock_pid` gone? If
    /// it is, the bridge tells the other hosts to stop, and lingers.
    CheckClock { silent_ns: u64, clock_pid: u32 },
}

/// The clock host's bridge's view of its clock.
#[derive(Clone, Debug)]
pub struct ClockWatch {
    started: Nanos,
    last_tick: Option<Nanos>,
    clock_pid: u32,
    run_checked: bool,
    run_absent_ns: u64,
    clock_silence_ns: u64,
}

impl ClockWatch {
    /// A bridge that started at `started`.
    pub fn new(started: Nanos, timeouts: &Timeouts) -> Self {
        ClockWatch {
            started,
            last_tick: None,
            clock_pid: 0,
            run_checked: false,
            run_absent_ns: ns(timeouts.run_absent),
            clock_silence_ns: ns(timeouts.bridge_clock_silence),
        }
    }

    /// A tick of the clock `clock_pid` arrived at `now`.
    pub fn on_tick(&mut self, clock_pid: u32, now: Nanos) {
        self.clock_pid = clock_pid;
        self.last_tick = Some(now);
    }

    /// Nothing arrived by `now`.
    pub fn on_idle(&mut self, now: Nanos) -> Watch {
        match self.last_tick {
            None => {
                let waited_ns = now.since(self.started);
                if !self.run_checked && waited_ns > self.run_absent_ns {
                    self.run_checked = true;
                    return Watch::CheckRun { waited_ns };
                }
                Watch::Wait
            }
            Some(last) => {
                let silent_ns = now.since(last);
                if self.clock_pid != 0 && silent_ns > self.clock_silence_ns {
                    Watch::CheckClock {
                        silent_ns,
                        clock_pid: self.clock_pid,
                    }
                } else {
                    Watch::Wait
                }
            }
        }
    }

    /// When [`ClockWatch::on_idle`] will next have something to say, if no tick comes
    /// first (`None`: never, the run was checked and no tick came yet).
    pub fn poll_timeout(&self) -> Option<Nanos> {
        match self.last_tick {
            None if self.run_checked => None,
            None => Some(self.started + self.run_absent_ns + 1),
            Some(last) => Some(last + self.clock_silence_ns + 1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_run_with_no_clock_is_checked_once_after_the_run_absent_time() {
        let t = Timeouts::DEFAULT;
        let mut w = ClockWatch::new(at(5 * MS), &t);
        let absent = ns(t.run_absent);
        assert_eq!(w.on_idle(at(5 * MS + absent)), Watch::Wait);
        assert_eq!(w.poll_timeout(), Some(at(5 * MS + absent + 1)));
        assert_eq!(
            w.on_idle(at(5 * MS + absent + 1)),
            Watch::CheckRun {
                waited_ns: absent + 1
            }
        );
        assert_eq!(
            w.on_idle(at(5 * MS + 2 * absent)),
            Watch::Wait,
            "asked once"
        );
        assert_eq!(w.poll_timeout(), None);
    }

    #[test]
    fn a_silent_clock_is_looked_at_after_the_silence_and_a_tick_resets_it() {
        let t = Timeouts::DEFAULT;
        let silence = ns(t.bridge_clock_silence);
        let mut w = ClockWatch::new(Nanos::ZERO, &t);
        w.on_tick(4242, at(100 * MS));
        assert_eq!(w.on_idle(at(100 * MS + silence)), Watch::Wait);
        assert_eq!(w.poll_timeout(), Some(at(100 * MS + silence + 1)));
        assert_eq!(
            w.on_idle(at(100 * MS + silence + 1)),
            Watch::CheckClock {
                silent_ns: silence + 1,
                clock_pid: 4242
            }
        );
        w.on_tick(4242, at(400 * MS));
        assert_eq!(w.on_idle(at(400 * MS + silence)), Watch::Wait);
        // A run that ticked is never "absent", however long it then stays silent.
        assert!(matches!(
            w.on_idle(at(400 * MS + ns(t.run_absent) * 2)),
            Watch::CheckClock { .. }
        ));
    }
}
