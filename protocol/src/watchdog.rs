//! Whether the clock still lives: its beat, a counter its loop bumps on the wake-up page
//! at least every pass (its waits are bounded), read by the supervisor.
//!
//! A clock SIGSTOPped for good, or hung in a loop, stops beating while its process
//! still exists, which is all that the agents and bridges look at. A beat that has not
//! moved for the limit is news, once; a clock that has not beaten yet (it is starting:
//! the start-up timeout covers that) or that has left its loop for good
//! ([`BEAT_FINISHING`]: it writes its files, which takes what it takes) is not watched.

use crate::time::Nanos;

/// The clock's beat once it has left its loop to write its files.
pub const BEAT_FINISHING: u64 = u64::MAX;

/// The watchdog's state.
#[derive(Clone, Debug, Default)]
pub struct Watchdog {
    /// A beat unmoved for this long is a stuck clock (0: never).
    limit_ns: u64,
    /// The beat as last read, and when it last moved; `None` before the first.
    last: Option<(u64, Nanos)>,
    /// Said once already.
    fired: bool,
}

impl Watchdog {
    pub fn new(limit_ns: u64) -> Self {
        Watchdog {
            limit_ns,
            ..Watchdog::default()
        }
    }

    /// The beat read at `now`: `Some(silent_ns)` the first time it has not moved for
    /// more than the limit.
    pub fn on_beat(&mut self, beat: u64, now: Nanos) -> Option<u64> {
        if beat == 0 {
            return None;
        }
        match self.last {
            Some((last, _)) if last == beat => {}
            _ => {
                self.last = Some((beat, now));
                return None;
            }
        }
        let silent_ns = now.since(self.since()?);
        let watched = self.limit_ns > 0 && beat != BEAT_FINISHING && !self.fired;
        if watched && silent_ns > self.limit_ns {
            self.fired = true;
            return Some(silent_ns);
        }
        None
    }

    /// When a beat that has not moved by then is news: the shell reads the beat at the
    /// latest then (`None`: nothing is watched now).
    pub fn deadline(&self) -> Option<Nanos> {
        let (beat, since) = self.last?;
        let watched = self.limit_ns > 0 && beat != BEAT_FINISHING && !self.fired;
        watched.then(|| since + self.limit_ns + 1)
    }

    /// When the beat last moved.
    pub fn since(&self) -> Option<Nanos> {
        self.last.map(|(_, at)| at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_beat_that_stops_fires_once_past_the_limit() {
        let mut w = Watchdog::new(3_000 * MS);
        assert_eq!(w.on_beat(0, at(100_000 * MS)), None, "not beating yet");
        assert_eq!(w.on_beat(1, at(0)), None);
        assert_eq!(w.on_beat(7, at(1_000 * MS)), None);
        assert_eq!(w.on_beat(7, at(3_900 * MS)), None, "2.9 s is within");
        assert_eq!(w.on_beat(7, at(4_100 * MS)), Some(3_100 * MS));
        assert_eq!(w.on_beat(7, at(9_000 * MS)), None, "once");
        assert_eq!(w.since(), Some(at(1_000 * MS)));
    }

    #[test]
    fn a_finishing_clock_and_a_limit_of_zero_are_never_stuck() {
        let mut w = Watchdog::new(3_000 * MS);
        w.on_beat(5, at(0));
        w.on_beat(BEAT_FINISHING, at(1_000 * MS));
        assert_eq!(w.on_beat(BEAT_FINISHING, at(60_000 * MS)), None);
        let mut off = Watchdog::new(0);
        off.on_beat(5, at(0));
        assert_eq!(off.on_beat(5, at(60_000 * MS)), None);
    }
}
