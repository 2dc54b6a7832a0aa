//! When a dead bridge is started again, and when the supervisor stops trying.
//!
//! A bridge that dies after it ran for a while (killed by hand, by a fault) is worth a
//! new one: its successor heals the partition. A bridge that dies soon after each start
//! (its port is taken, its peer is gone, its files are refused) would be restarted for
//! ever, and the hosts behind it would stay cut off while the run went on as if nothing
//! happened. So a host whose bridge died [`Respawns::TRIES`] times in a row, each time
//! within [`Timeouts::bridge_settle`] of its start, is given up, and the run fails.

use std::collections::BTreeMap;

use crate::timeouts::{ns, Timeouts};

/// What to do about a dead bridge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Respawn {
    /// Start a new one at `at` (ns).
    At(u64),
    /// Stop trying: it died this many times in a row, each soon after its start.
    GiveUp { tries: u32 },
}

/// The respawn rule's state: per host, the last start and the quick deaths in a row.
#[derive(Clone, Debug, Default)]
pub struct Respawns {
    timeouts: Timeouts,
    hosts: BTreeMap<u32, (u64, u32)>,
}

impl Respawns {
    /// Quick deaths in a row after which a host's bridge is given up.
    pub const TRIES: u32 = 3;

    pub fn new(timeouts: Timeouts) -> Self {
        Respawns {
            timeouts,
            hosts: BTreeMap::new(),
        }
    }

    /// The bridge of `host` was started at `now`.
    pub fn started(&mut self, host: u32, now: u64) {
        self.hosts.entry(host).or_default().0 = now;
    }

    /// The bridge of `host` died at `now`.
    pub fn died(&mut self, host: u32, now: u64) -> Respawn {
        let t = self.timeouts;
        let (since, quick) = self.hosts.entry(host).or_default();
        if now.saturating_sub(*since) < ns(t.bridge_settle) {
            *quick += 1;
        } else {
            *quick = 1;
        }
        if *quick >= Self::TRIES {
            Respawn::GiveUp { tries: *quick }
        } else {
            Respawn::At(now + ns(t.bridge_respawn))
        }
    }
}

/// Why a run that got going failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The bridge of `host` died `tries` times in a row soon after its start (the last
    /// time with exit `code`): the hosts behind it were cut off for good.
    BridgeGaveUp { host: u32, tries: u32, code: i32 },
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::BridgeGaveUp { host, tries, code } => write!(
                f,
                "the bridge of host {host} died {tries} times in a row within {:?} of its start (last exit {code}); its agents were cut off for good, so the run was stopped",
                Timeouts::DEFAULT.bridge_settle
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_bridge_that_ran_for_a_while_is_always_restarted() {
        let mut r = Respawns::new(Timeouts::DEFAULT);
        let mut now = 0;
        for _ in 0..10 {
            r.started(0, now);
            now += 3_000 * MS;
            assert_eq!(r.died(0, now), Respawn::At(now + 200 * MS));
        }
    }

    #[test]
    fn three_quick_deaths_in_a_row_give_the_host_up() {
        let mut r = Respawns::new(Timeouts::DEFAULT);
        r.started(1, 0);
        r.started(0, 0);
        // A long life, then two quick ones: the first death counts as one.
        assert_eq!(r.died(0, 5_000 * MS), Respawn::At(5_200 * MS));
        r.started(0, 5_200 * MS);
        assert_eq!(r.died(0, 5_300 * MS), Respawn::At(5_500 * MS));
        r.started(0, 5_500 * MS);
        assert_eq!(r.died(0, 5_600 * MS), Respawn::GiveUp { tries: 3 });
        // Another host has its own count.
        assert_eq!(r.died(1, 5_600 * MS), Respawn::At(5_800 * MS));
    }

    #[test]
    fn a_bridge_that_settles_resets_the_count() {
        let mut r = Respawns::new(Timeouts::DEFAULT);
        r.started(0, 0);
        assert_eq!(r.died(0, 10 * MS), Respawn::At(210 * MS));
        r.started(0, 210 * MS);
        assert_eq!(r.died(0, 5_000 * MS), Respawn::At(5_200 * MS));
        r.started(0, 5_200 * MS);
        assert_eq!(r.died(0, 5_210 * MS), Respawn::At(5_410 * MS));
    }
}
