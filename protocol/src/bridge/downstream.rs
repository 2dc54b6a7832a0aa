//! An agent host's bridge's rules for what comes down from the clock's host, without
//! I/O: which ticks it republishes and when it ends, which signals it carries out, and
//! how long it waits for a lost clock-host bridge.
//!
//! - Every tick is republished as it came, and only then checked: a tick of another
//!   scenario ends the bridge, and this host's agents refuse the tick themselves.
//! - A stop tick ends the bridge once its agents are out.
//! - "The clock is gone" from the clock host's bridge: a stop tick for this host's
//!   agents, and the bridge ends with an error.
//! - The clock host's bridge gone for [`Timeouts::agent_bridge_patience`]: the same. A
//!   new one that comes back in time resets the wait.
//! - No bridge of the clock's host heard of within [`Timeouts::run_absent`] of the
//!   start: the run does not exist (or not at that endpoint), and the bridge ends.
//! - A kill, freeze or thaw is carried out only on this host's own agents, and only once
//!   their process is known.
//!
//! [`Timeouts::agent_bridge_patience`]: crate::Timeouts
//! [`Timeouts::run_absent`]: crate::Timeouts

use crate::time::Nanos;
use std::ops::Range;

use crate::{flags, Signal, TickEntry, TickHeader, TICK_STOP};

/// How an agent host's bridge ends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum End {
    /// The run's stop tick came: wait for the agents, then exit quietly.
    Finished,
    /// The clock host's bridge said the clock is gone.
    ClockGone,
    /// The clock host's bridge has been gone for longer than the patience (ns).
    ClockHostGone { patience_ns: u64 },
    /// A tick of another scenario came.
    ScenarioDiffers,
    /// No bridge of the clock's host for the run within `waited_ns` of the start.
    NoClockHost { waited_ns: u64 },
}

impl End {
    /// Whether the bridge stops its agents with a stop tick before it ends.
    pub fn stops_agents(&self) -> bool {
        matches!(
            self,
            End::ClockGone | End::ClockHostGone { .. } | End::NoClockHost { .. }
        )
    }
}

/// The rules' state: the last tick republished, and since when the clock host's bridge
/// has been gone.
#[derive(Debug)]
pub struct Downstream {
    ids: Range<usize>,
    hash: u64,
    agents: u32,
    patience_ns: u64,
    last: Option<TickHeader>,
    gone_since: Option<Nanos>,
    /// When the rules first ran, and whether the clock host's bridge was ever heard.
    started: Option<Nanos>,
    heard: bool,
    run_absent_ns: u64,
}

impl Downstream {
    /// For the bridge of agents `ids` of a run of `agents` agents with scenario `hash`,
    /// waiting as `t` says.
    pub fn new(ids: Range<usize>, agents: usize, hash: u64, t: &crate::Timeouts) -> Self {
        Downstream {
            ids,
            hash,
            agents: agents as u32,
            patience_ns: crate::timeouts::ns(t.agent_bridge_patience),
            last: None,
            gone_since: None,
            started: None,
            heard: false,
            run_absent_ns: crate::timeouts::ns(t.run_absent),
        }
    }

    /// The clock host's bridge's liveliness changed at `now`.
    pub fn on_clock_host(&mut self, alive: bool, now: Nanos) {
        self.heard |= alive;
        self.gone_since = if alive { None } else { Some(now) };
    }

    /// Nothing came for a while: whether to give up on the clock host's bridge.
    pub fn on_idle(&mut self, now: Nanos) -> Option<End> {
        let started = *self.started.get_or_insert(now);
        let waited_ns = now.since(started);
        if !self.heard && waited_ns > self.run_absent_ns {
            return Some(End::NoClockHost { waited_ns });
        }
        let since = self.gone_since?;
        (now.since(since) > self.patience_ns).then_some(End::ClockHostGone {
            patience_ns: self.patience_ns,
        })
    }

    /// When [`Downstream::on_idle`] next has something to decide if nothing comes
    /// first: the run's absence (until the clock host's bridge is first heard), or the
    /// end of the patience with a clock host's bridge that is gone. `None`: no deadline
    /// (or the rules have not started: call `on_idle` once).
    pub fn poll_timeout(&self) -> Option<Nanos> {
        let absent = (self.started)
            .filter(|_| !self.heard)
            .map(|s| s + self.run_absent_ns + 1);
        let gone = self.gone_since.map(|s| s + self.patience_ns + 1);
        absent.into_iter().chain(gone).min()
    }

    /// A tick was republished (the shell sends it first): whether the bridge ends now.
    pub fn after_tick(&mut self, header: TickHeader) -> Option<End> {
        self.heard = true;
        if header.scenario_hash != self.hash {
            return Some(End::ScenarioDiffers);
        }
        self.last = Some(header);
        (header.flags & TICK_STOP != 0).then_some(End::Finished)
    }

    /// The clock host's bridge said the clock is gone.
    pub fn on_clock_gone(&self) -> End {
        End::ClockGone
    }

    /// How many of this host's agents answer the tick with these entries: those in the
    /// roster.
    pub fn answers(&self, entries: &[TickEntry]) -> u32 {
        self.ids
            .clone()
            .filter(|&j| entries.get(j).is_some_and(|e| e.is(flags::ALIVE)))
            .count() as u32
    }

    /// The signal to send for `signal` to agent `agent`, whose process is `pid` (0: not
    /// known yet): the process and the signal, if it is one of this host's agents.
    pub fn signal(&self, agent: usize, pid: u32, signal: Option<Signal>) -> Option<(u32, Signal)> {
        (self.ids.contains(&agent) && pid != 0)
            .then_some(())
            .and(signal)
            .map(|s| (pid, s))
    }

    /// The stop tick for this host's agents: the last tick's step and roster epoch,
    /// flagged stop.
    pub fn stop_tick(&self) -> TickHeader {
        TickHeader {
            flags: TICK_STOP,
            scenario_hash: self.hash,
            agents: self.agents,
            ..self.last.unwrap_or_default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const HASH: u64 = 0xabc;
    const SECOND: u64 = 1_000_000_000;

    fn core() -> Downstream {
        Downstream::new(5..10, 10, HASH, &crate::Timeouts::DEFAULT)
    }

    fn tick(step: u64) -> TickHeader {
        TickHeader {
            step,
            scenario_hash: HASH,
            agents: 10,
            ..TickHeader::default()
        }
    }

    #[test]
    fn a_lost_clock_host_bridge_is_waited_for_then_given_up() {
        let mut d = core();
        assert_eq!(d.on_idle(at(100 * SECOND)), None, "never lost");
        d.on_clock_host(false, at(SECOND));
        assert_eq!(d.on_idle(at(11 * SECOND)), None, "exactly the patience");
        let end = d.on_idle(at(11 * SECOND + 1)).unwrap();
        assert_eq!(
            end,
            End::ClockHostGone {
                patience_ns: 10 * SECOND
            }
        );
        assert!(end.stops_agents());
        // A new bridge in time resets the wait.
        d.on_clock_host(true, at(5 * SECOND));
        assert_eq!(d.on_idle(at(100 * SECOND)), None);
    }

    #[test]
    fn without_a_clock_host_bridge_in_ten_seconds_the_run_does_not_exist() {
        let mut c = core();
        assert_eq!(c.on_idle(at(SECOND)), None);
        assert_eq!(c.on_idle(at(10 * SECOND)), None);
        assert_eq!(
            c.on_idle(at(11 * SECOND + 1)),
            Some(End::NoClockHost {
                waited_ns: 10 * SECOND + 1
            })
        );
        // Heard once, it is waited for by the patience rule instead.
        let mut c = core();
        c.on_idle(at(0));
        c.on_clock_host(true, at(SECOND));
        assert_eq!(c.on_idle(at(60 * SECOND)), None);
    }

    #[test]
    fn the_bridge_says_when_its_rules_next_decide() {
        let mut c = core();
        assert_eq!(c.poll_timeout(), None, "not started");
        c.on_idle(at(SECOND));
        assert_eq!(
            c.poll_timeout(),
            Some(at(11 * SECOND + 1)),
            "the run's absence"
        );
        assert_eq!(c.on_idle(at(11 * SECOND)), None);
        assert!(c.on_idle(at(11 * SECOND + 1)).is_some());
        let mut c = core();
        c.on_idle(at(0));
        c.on_clock_host(true, at(SECOND));
        assert_eq!(c.poll_timeout(), None, "heard and there: nothing to decide");
        c.on_clock_host(false, at(3 * SECOND));
        assert_eq!(
            c.poll_timeout(),
            Some(at(13 * SECOND + 1)),
            "the patience's end"
        );
        assert!(c.on_idle(at(13 * SECOND + 1)).is_some());
    }

    #[test]
    fn a_stop_tick_finishes_and_a_foreign_scenario_ends() {
        let mut d = core();
        assert_eq!(d.after_tick(tick(0)), None);
        let mut stop = tick(7);
        stop.flags |= TICK_STOP;
        assert_eq!(d.after_tick(stop), Some(End::Finished));
        assert!(!End::Finished.stops_agents());
        let mut foreign = tick(8);
        foreign.scenario_hash = HASH + 1;
        let end = core().after_tick(foreign).unwrap();
        assert_eq!(end, End::ScenarioDiffers);
    }

    #[test]
    fn the_stop_tick_for_the_agents_carries_the_last_step() {
        let mut d = core();
        assert_eq!(d.stop_tick().step, 0, "before any tick");
        let mut t = tick(41);
        t.epoch = 3;
        d.after_tick(t);
        let stop = d.stop_tick();
        assert_eq!((stop.step, stop.epoch, stop.flags), (41, 3, TICK_STOP));
        assert_eq!((stop.scenario_hash, stop.agents), (HASH, 10));
        assert!(d.on_clock_gone().stops_agents());
    }

    #[test]
    fn signals_reach_only_this_hosts_known_agents() {
        let d = core();
        assert_eq!(
            d.signal(6, 1234, Some(Signal::Freeze)),
            Some((1234, Signal::Freeze))
        );
        assert_eq!(
            d.signal(4, 1234, Some(Signal::Kill)),
            None,
            "another host's"
        );
        assert_eq!(d.signal(6, 0, Some(Signal::Kill)), None, "no process yet");
        assert_eq!(d.signal(6, 1234, None), None, "not a signal");
    }

    #[test]
    fn only_this_hosts_agents_in_the_roster_answer() {
        let d = core();
        let mut entries = vec![TickEntry::default(); 10];
        for j in [1, 5, 6, 9] {
            entries[j].state.flags = flags::VALID | flags::ALIVE;
        }
        assert_eq!(d.answers(&entries), 3);
        assert_eq!(d.answers(&entries[..6]), 1, "a short tick");
    }
}
