//! A bridge after the stop: how long it waits for what it waits on before it ends.
//!
//! The clock host's bridge waits for the other hosts' bridges to end (they do once
//! their agents have), so the stop has reached them before its session closes; an agent
//! host's bridge waits for its agents to exit. Neither event wakes the bridge (the
//! claims go on another thread, the agents are not its children), so its shell looks
//! again and again; this core says, on the cores' time, whether to go
//! on waiting.

use crate::time::Nanos;
use crate::timeouts::Timeouts;

/// What the bridge does after it looked at what it waits on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lingering {
    /// Some are still there and the patience lasts: look again no later than `until`.
    Wait { until: Nanos },
    /// Nothing is left to wait for: end now.
    Done,
    /// The patience ran out with `left` still there: end anyway.
    GaveUp { left: usize },
}

/// The wait after the stop of one bridge.
#[derive(Clone, Copy, Debug)]
pub struct Linger {
    until: Nanos,
}

impl Linger {
    /// The stop was seen at `now`; the bridge waits at most `timeouts.bridge_linger`.
    pub fn new(now: Nanos, timeouts: &Timeouts) -> Self {
        Linger {
            until: now + timeouts.bridge_linger,
        }
    }

    /// At `now`, `left` of what the bridge waits on are still there.
    pub fn on_look(&self, now: Nanos, left: usize) -> Lingering {
        if left == 0 {
            Lingering::Done
        } else if now >= self.until {
            Lingering::GaveUp { left }
        } else {
            Lingering::Wait { until: self.until }
        }
    }

    /// When the patience runs out.
    pub fn poll_timeout(&self) -> Option<Nanos> {
        Some(self.until)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    const MS: u64 = 1_000_000;

    fn at(ms: u64) -> Nanos {
        Nanos::from_ns(ms * MS)
    }

    fn linger(patience_ms: u64) -> Linger {
        let t = Timeouts {
            bridge_linger: Duration::from_millis(patience_ms),
            ..Timeouts::default()
        };
        Linger::new(at(1_000), &t)
    }

    #[test]
    fn it_ends_as_soon_as_nothing_is_left() {
        let l = linger(2_000);
        assert_eq!(l.on_look(at(1_000), 0), Lingering::Done);
        assert_eq!(
            l.on_look(at(1_500), 2),
            Lingering::Wait { until: at(3_000) }
        );
        assert_eq!(l.on_look(at(1_600), 0), Lingering::Done);
    }

    #[test]
    fn it_gives_up_when_the_patience_runs_out_and_says_how_many_were_left() {
        let l = linger(2_000);
        assert_eq!(l.poll_timeout(), Some(at(3_000)));
        assert_eq!(
            l.on_look(at(3_000) - 1, 1),
            Lingering::Wait { until: at(3_000) }
        );
        assert_eq!(l.on_look(at(3_000), 3), Lingering::GaveUp { left: 3 });
        // Nothing left wins over a patience run out: that is a clean end.
        assert_eq!(l.on_look(at(9_000), 0), Lingering::Done);
    }

    #[test]
    fn no_patience_looks_once() {
        let l = linger(0);
        assert_eq!(l.on_look(at(1_000), 1), Lingering::GaveUp { left: 1 });
        assert_eq!(l.on_look(at(1_000), 0), Lingering::Done);
    }
}
