//! When a dead process is started again, and when the supervisor stops trying: one
//! policy for agents and bridges.
//!
//! A process that dies after it ran for a while (killed by hand, by a fault) is worth a
//! new one: an agent rejoins, a bridge's successor heals the partition. One that dies
//! soon after each start (its files refused, its run directory gone, its law failing at
//! start, its port taken) would be restarted for ever while the run went on as if
//! nothing happened. So a process that died [`Respawns::TRIES`] times in a row, each
//! time within [`Timeouts::respawn_settle`] of its start, is given up, and the run
//! fails.

use std::collections::BTreeMap;

use crate::time::Nanos;
use crate::timeouts::{ns, Timeouts};

/// What to do about a dead process.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Respawn {
    /// Start a new one at this moment.
    At(Nanos),
    /// Stop trying: it died this many times in a row, each soon after its start.
    GiveUp { tries: u32 },
}

/// The respawn rule's state: per process (an agent's id, a bridge's host), the last
/// start and the quick deaths in a row.
#[derive(Clone, Debug)]
pub struct Respawns<K> {
    timeouts: Timeouts,
    starts: BTreeMap<K, (Nanos, u32)>,
}

impl<K: Ord + Copy> Respawns<K> {
    /// Quick deaths in a row after which a process is given up.
    pub const TRIES: u32 = 3;

    pub fn new(timeouts: Timeouts) -> Self {
        Respawns {
            timeouts,
            starts: BTreeMap::new(),
        }
    }

    /// `key` was started at `now`.
    pub fn started(&mut self, key: K, now: Nanos) {
        self.starts.entry(key).or_default().0 = now;
    }

    /// `key` was ended on purpose (a scheduled kill): not a failed start.
    pub fn ended(&mut self, key: K) {
        self.starts.entry(key).or_default().1 = 0;
    }

    /// `key` died at `now`; a new one would start `after` ns later.
    pub fn died(&mut self, key: K, now: Nanos, after: u64) -> Respawn {
        let t = self.timeouts;
        let (since, quick) = self.starts.entry(key).or_default();
        if now.since(*since) < ns(t.respawn_settle) {
            *quick += 1;
        } else {
            *quick = 1;
        }
        if *quick >= Self::TRIES {
            Respawn::GiveUp { tries: *quick }
        } else {
            Respawn::At(now + after)
        }
    }
}

/// Why a run that got going failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The bridge of `host` died `tries` times in a row soon after its start (the last
    /// time with exit `code`): the hosts behind it were cut off for good.
    /// `settle_ms`: the [`Timeouts::respawn_settle`] its deaths came within.
    BridgeGaveUp {
        host: u32,
        tries: u32,
        code: i32,
        settle_ms: u64,
    },
    /// Agent `id` died `tries` times in a row soon after its start (the last time with
    /// exit `code`): its respawns cannot succeed.
    AgentGaveUp {
        id: usize,
        tries: u32,
        code: i32,
        settle_ms: u64,
    },
    /// The clock (process `pid`) did nothing for `silent_ms`: SIGSTOPped (`stopped`)
    /// or hung. It was killed, and the run stopped.
    ClockStuck {
        pid: u32,
        stopped: bool,
        silent_ms: u64,
    },
}

impl Failure {
    /// The bridge of `host` gave up after `tries` quick deaths, judged by `t`.
    pub fn bridge_gave_up(host: u32, tries: u32, code: i32, t: &Timeouts) -> Self {
        let settle_ms = t.respawn_settle.as_millis() as u64;
        Failure::BridgeGaveUp {
            host,
            tries,
            code,
            settle_ms,
        }
    }

    /// Agent `id` gave up after `tries` quick deaths, judged by `t`.
    pub fn agent_gave_up(id: usize, tries: u32, code: i32, t: &Timeouts) -> Self {
        let settle_ms = t.respawn_settle.as_millis() as u64;
        Failure::AgentGaveUp {
            id,
            tries,
            code,
            settle_ms,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let settle = |ms: &u64| std::time::Duration::from_millis(*ms);
        match self {
            Failure::BridgeGaveUp {
                host,
                tries,
                code,
                settle_ms,
            } => write!(
                f,
                "the bridge of host {host} died {tries} times in a row within {:?} of its start (last exit {code}); its agents were cut off for good, so the run was stopped",
                settle(settle_ms)
            ),
            Failure::AgentGaveUp {
                id,
                tries,
                code,
                settle_ms,
            } => write!(
                f,
                "agent {id} died {tries} times in a row within {:?} of its start (last exit {code}, see its lines on stderr); its respawns cannot succeed, so the run was stopped",
                settle(settle_ms)
            ),
            Failure::ClockStuck {
                pid,
                stopped,
                silent_ms,
            } => write!(
                f,
                "the clock (pid {pid}) {} for {:.1} s; it was killed and the run stopped",
                if *stopped {
                    "was stopped (SIGSTOP) and made no progress"
                } else {
                    "hung: it made no progress"
                },
                *silent_ms as f64 / 1e3
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_bridge_that_ran_for_a_while_is_always_restarted() {
        let mut r = Respawns::<u32>::new(Timeouts::DEFAULT);
        let mut now = Nanos::ZERO;
        for _ in 0..10 {
            r.started(0, now);
            now += 3_000 * MS;
            assert_eq!(r.died(0, now, 200 * MS), Respawn::At(now + 200 * MS));
        }
    }

    #[test]
    fn three_quick_deaths_in_a_row_give_the_host_up() {
        let mut r = Respawns::<u32>::new(Timeouts::DEFAULT);
        r.started(1, at(0));
        r.started(0, at(0));
        // A long life, then two quick ones: the first death counts as one.
        assert_eq!(
            r.died(0, at(5_000 * MS), 200 * MS),
            Respawn::At(at(5_200 * MS))
        );
        r.started(0, at(5_200 * MS));
        assert_eq!(
            r.died(0, at(5_300 * MS), 200 * MS),
            Respawn::At(at(5_500 * MS))
        );
        r.started(0, at(5_500 * MS));
        assert_eq!(
            r.died(0, at(5_600 * MS), 200 * MS),
            Respawn::GiveUp { tries: 3 }
        );
        // Another host has its own count.
        assert_eq!(
            r.died(1, at(5_600 * MS), 200 * MS),
            Respawn::At(at(5_800 * MS))
        );
    }

    #[test]
    fn a_bridge_that_settles_resets_the_count() {
        let mut r = Respawns::<u32>::new(Timeouts::DEFAULT);
        r.started(0, at(0));
        assert_eq!(r.died(0, at(10 * MS), 200 * MS), Respawn::At(at(210 * MS)));
        r.started(0, at(210 * MS));
        assert_eq!(
            r.died(0, at(5_000 * MS), 200 * MS),
            Respawn::At(at(5_200 * MS))
        );
        r.started(0, at(5_200 * MS));
        assert_eq!(
            r.died(0, at(5_210 * MS), 200 * MS),
            Respawn::At(at(5_410 * MS))
        );
    }

    #[test]
    fn a_scheduled_end_is_not_a_failed_start() {
        let mut r = Respawns::<u32>::new(Timeouts::DEFAULT);
        r.started(4, at(0));
        assert_eq!(r.died(4, at(10 * MS), 0), Respawn::At(at(10 * MS)));
        r.started(4, at(10 * MS));
        assert_eq!(r.died(4, at(20 * MS), 0), Respawn::At(at(20 * MS)));
        r.ended(4);
        r.started(4, at(20 * MS));
        // Counted from the scheduled end: one, not three.
        assert_eq!(r.died(4, at(30 * MS), 0), Respawn::At(at(30 * MS)));
    }
}
