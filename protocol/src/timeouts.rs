//! Every timeout of a run's processes, in one place.
//!
//! The cores and shells read these instead of constants of their own, so that how long
//! each process waits for which other is visible at one glance, and two rules that must
//! agree (a bridge's successor starts before the agents that wait for it give up) can be
//! checked against each other in a test.

use std::time::Duration;

/// How long each process waits before it acts on another's silence or absence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Timeouts {
    /// The clock waits this long for every agent's first state, and an agent this long
    /// for its first tick, before the run's start fails.
    pub startup: Duration,
    /// An agent with no tick for this long asks whether the clock is still there.
    pub agent_clock_silence: Duration,
    /// Before its first tick, an agent repeats its step-0 sample this often.
    pub agent_announce_every: Duration,
    /// A process started for a run (an agent, a bridge) that finds nothing of the run
    /// this long after its start (no clock ticks it, no bridge of the clock's host
    /// answers) gives up: the run does not exist.
    pub run_absent: Duration,
    /// An agent whose ticks came through its host's bridge waits this long for a new
    /// bridge once that one is gone, then exits as if the clock were gone.
    pub agent_bridge_patience: Duration,
    /// The clock host's bridge checks that the clock still exists this long after the
    /// last tick.
    pub bridge_clock_silence: Duration,
    /// After the stop tick, the clock host's bridge waits this long for the other hosts'
    /// bridges to end, and an agent host's bridge for its agents to exit.
    pub bridge_linger: Duration,
    /// A bridge that connects to the clock host's gives up if it reaches nobody, or no
    /// claim of the run answers, within this.
    pub bridge_connect: Duration,
    /// The supervisor waits this long for the clock host's bridge to say where it
    /// listens (its endpoint file) before it fails the run's start.
    pub bridge_listen: Duration,
    /// The supervisor starts a new bridge this long after one died.
    pub bridge_respawn: Duration,
    /// The supervisor counts an agent's or a bridge's death this soon after its start
    /// as a failed start (see [`crate::respawn`]).
    pub respawn_settle: Duration,
    /// The supervisor kills a clock that has shown no sign of life (its loop's beat on
    /// the wake-up page) for this long, or for the stall timeout if that is longer.
    pub clock_stuck: Duration,
    /// After Ctrl-C the supervisor repeats its stop this often (a clock still starting
    /// may not listen yet) ...
    pub stop_resend: Duration,
    /// ... and SIGKILLs the clock if it has not stopped within this.
    pub stop_kill: Duration,
    /// Once the clock is gone, the agents and bridges get this long to exit ...
    pub wind_down: Duration,
    /// ... then they are SIGKILLed, and reaped for at most this long more.
    pub wind_down_forced: Duration,
    /// The last process of a run (or of one host of it) waits up to this long for the
    /// others' iceoryx2 nodes to be gone before it removes the run's files.
    pub cleanup: Duration,
}

impl Timeouts {
    pub const DEFAULT: Timeouts = Timeouts {
        startup: Duration::from_secs(60),
        agent_clock_silence: Duration::from_millis(500),
        agent_announce_every: Duration::from_millis(100),
        run_absent: Duration::from_secs(10),
        agent_bridge_patience: Duration::from_secs(10),
        bridge_clock_silence: Duration::from_millis(200),
        bridge_linger: Duration::from_secs(2),
        bridge_connect: Duration::from_secs(5),
        bridge_listen: Duration::from_secs(10),
        bridge_respawn: Duration::from_millis(200),
        respawn_settle: Duration::from_secs(2),
        clock_stuck: Duration::from_secs(3),
        stop_resend: Duration::from_millis(100),
        stop_kill: Duration::from_millis(800),
        wind_down: Duration::from_secs(2),
        wind_down_forced: Duration::from_secs(1),
        cleanup: Duration::from_secs(2),
    };
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts::DEFAULT
    }
}

/// A duration in ns, as the cores count time.
pub fn ns(d: Duration) -> u64 {
    d.as_nanos().min(u64::MAX as u128) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dead_bridge_is_replaced_long_before_its_agents_give_up() {
        let t = Timeouts::DEFAULT;
        assert!(t.bridge_respawn * 10 < t.agent_bridge_patience);
    }

    #[test]
    fn a_stop_is_repeated_before_the_clock_is_killed() {
        let t = Timeouts::DEFAULT;
        assert!(t.stop_resend * 4 <= t.stop_kill);
    }

    #[test]
    fn ns_saturates() {
        assert_eq!(ns(Duration::from_millis(3)), 3_000_000);
        assert_eq!(ns(Duration::MAX), u64::MAX);
    }
}
