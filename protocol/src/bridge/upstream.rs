//! The clock host's bridge's rules for what comes up from the other hosts, without I/O:
//! whose states it passes on, how it restamps them, and which agents a lost or
//! restarted bridge takes out of the roster.
//!
//! - A state is passed on only from the host that claims its agent. Each (host, agent)
//!   refusal is reported once.
//! - A passed state is flagged remote and carries the run's secret. Its network stages
//!   come from the clock-offset estimate, and its agent-host stamps are shifted onto
//!   this host's clock.
//! - "Agent j's process is gone" counts only from j's own host.
//! - A host whose claim ends is partitioned: each of its agents leaves the roster.
//! - A restarted bridge of the clock's host lost what the other hosts answered in the
//!   meantime, so every agent that is not on the clock's host leaves, and rejoins from
//!   the next tick it hears.

use std::collections::{HashMap, HashSet};
use std::ops::Range;

use crate::{flags, Control, Nanos, StateSample};

use super::claims::Claims;
use super::frame::StateStamps;
use super::offset::Offset;

/// What to do with a state from another host.
#[derive(Clone, Debug, PartialEq)]
pub enum Admission {
    /// Publish this, restamped, on the clock's state service.
    Pass(StateSample),
    /// Drop it. `report`: this is the first refusal of that agent from that host.
    Refuse { report: bool },
}

/// The rules' state: the refusals reported so far, and one clock offset per host.
#[derive(Debug, Default)]
pub struct Upstream {
    refused: HashSet<(u32, u32)>,
    offsets: HashMap<u32, Offset>,
}

impl Upstream {
    /// A state of agent `sample.id` from `host`, leaving this bridge at `out`. The
    /// stamps it restamps are other hosts' too: their arithmetic is on the wire's
    /// nanoseconds.
    pub fn on_state(
        &mut self,
        claims: &Claims,
        host: u32,
        mut sample: StateSample,
        stamps: StateStamps,
        token: u64,
        out: Nanos,
    ) -> Admission {
        let out_ns = out.as_ns();
        if !claims.owns(host, sample.state.id as usize) {
            let report = self.refused.insert((host, sample.state.id));
            return Admission::Refuse { report };
        }
        sample.state.flags |= flags::REMOTE;
        sample.token = token;
        if stamps.tick_raw_ns != 0 {
            let state_raw = out_ns as i64 - stamps.bridge_in_ns as i64;
            let ways = self.offsets.entry(host).or_default().exchange(
                stamps.tick_raw_ns,
                state_raw,
                stamps.same_clock == 1,
            );
            sample.net_tick_ns = ways.tick_ns.min(u32::MAX as u64) as u32;
            sample.net_state_ns = ways.state_ns.min(u32::MAX as u64) as u32;
            for t in [
                &mut sample.t_woke_ns,
                &mut sample.t_computed_ns,
                &mut sample.t_sent_ns,
            ] {
                *t = t.saturating_add_signed(ways.shift_ns);
            }
        }
        Admission::Pass(sample)
    }

    /// A frame from `host` that would not decode: report it once per host.
    pub fn on_bad_frame(&mut self, host: u32) -> bool {
        self.refused.insert((host, u32::MAX))
    }
}

/// `host` says agent `agent` (process `pid`) is gone: the clock's news only if the
/// agent is that host's.
pub fn gone(claims: &Claims, host: u32, agent: u32, pid: u32, now: Nanos) -> Option<Control> {
    claims.owns(host, agent as usize).then_some(Control::Dead {
        agent,
        pid,
        exited_ns: now.as_ns(),
    })
}

/// A host's claim ended on `lost` (what [`Claims::remove`] returned): each of its
/// agents (of a run of `agents`) leaves the roster.
pub fn partitioned(lost: Option<Range<usize>>, agents: usize) -> Vec<Control> {
    lost.into_iter()
        .flatten()
        .filter(|&j| j < agents)
        .map(|j| Control::Partitioned { agent: j as u32 })
        .collect()
}

/// A restarted clock-host bridge whose host has `own`: every other agent leaves.
pub fn rejoined(own: &Range<usize>, agents: usize) -> Vec<Control> {
    partitioned(Some(0..agents), agents)
        .into_iter()
        .filter(
            |c| matches!(c, Control::Partitioned { agent } if !own.contains(&(*agent as usize))),
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    use crate::bridge::claims::Claim;
    use crate::AgentState;

    fn claims() -> Claims {
        let mut c = Claims::default();
        c.add(Claim { host: 1, ids: 5..8 }).unwrap();
        c.add(Claim {
            host: 2,
            ids: 8..10,
        })
        .unwrap();
        c
    }

    fn sample(id: u32) -> StateSample {
        StateSample {
            state: AgentState {
                id,
                ..AgentState::default()
            },
            t_woke_ns: 1_000,
            t_computed_ns: 2_000,
            t_sent_ns: 3_000,
            ..StateSample::default()
        }
    }

    #[test]
    fn a_state_passes_only_from_the_host_that_claims_its_agent() {
        let mut up = Upstream::default();
        let c = claims();
        let none = StateStamps::default();
        let Admission::Pass(s) = up.on_state(&c, 1, sample(6), none, 42, at(9_000)) else {
            panic!("host 1 has agent 6");
        };
        assert!(s.is(flags::REMOTE));
        assert_eq!(s.token, 42, "the run's secret, not the host's");
        assert_eq!(
            up.on_state(&c, 2, sample(6), none, 42, at(9_000)),
            Admission::Refuse { report: true }
        );
        assert_eq!(
            up.on_state(&c, 2, sample(6), none, 42, at(9_000)),
            Admission::Refuse { report: false },
            "reported once"
        );
        assert!(up.on_bad_frame(3) && !up.on_bad_frame(3));
    }

    #[test]
    fn a_state_on_one_clock_gets_its_two_ways_and_keeps_its_stamps() {
        let mut up = Upstream::default();
        // The tick took 300 µs out; the state left the agent host's bridge at 10 ms
        // and leaves this one at 10.25 ms: 250 µs back.
        let stamps = StateStamps {
            tick_raw_ns: 300_000,
            bridge_in_ns: 10_000_000,
            same_clock: 1,
            ..StateStamps::default()
        };
        let Admission::Pass(s) = up.on_state(&claims(), 1, sample(5), stamps, 0, at(10_250_000))
        else {
            panic!()
        };
        assert_eq!((s.net_tick_ns, s.net_state_ns), (300_000, 250_000));
        assert_eq!(
            (s.t_woke_ns, s.t_computed_ns, s.t_sent_ns),
            (1_000, 2_000, 3_000)
        );
    }

    #[test]
    fn gone_counts_only_from_the_agents_host() {
        let c = claims();
        assert_eq!(
            gone(&c, 1, 7, 77, at(5)),
            Some(Control::Dead {
                agent: 7,
                pid: 77,
                exited_ns: 5
            })
        );
        assert_eq!(gone(&c, 2, 7, 77, at(5)), None);
    }

    #[test]
    fn a_lost_host_partitions_its_agents_and_only_those_of_the_run() {
        let mut c = claims();
        let lost = c.remove(&Claim { host: 1, ids: 5..8 });
        assert_eq!(
            partitioned(lost, 10),
            (5..8)
                .map(|agent| Control::Partitioned { agent })
                .collect::<Vec<_>>()
        );
        assert!(!c.owns(1, 5), "its states are refused from now on");
        assert_eq!(partitioned(Some(8..12), 10).len(), 2);
        assert!(partitioned(None, 10).is_empty());
    }

    #[test]
    fn a_restarted_clock_host_bridge_partitions_every_other_host() {
        assert_eq!(
            rejoined(&(0..5), 10),
            (5..10)
                .map(|agent| Control::Partitioned { agent })
                .collect::<Vec<_>>()
        );
    }
}
