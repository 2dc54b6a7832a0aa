//! What the runtime knew of each agent at each step, as one colour: the rule behind the
//! page's agent colours, fed the run's events, late states and stale samples in any
//! order, asked one step at a time.
//!
//! The same tracker serves a finished run (everything is known, every window closed) and
//! a live run (a freeze still open colours every step sent since it began); a late state
//! learnt after its step was sent comes back as a correction ([`Tracker::late`]).

use std::collections::{BTreeSet, HashMap};

use swarmrt_protocol::event::{Change, Detection, Event};

/// An agent's state at one step, most telling first: a step with two of them shows the
/// one that comes first here.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Status {
    /// Out of the roster: killed, died, dropped or failed, until it respawns.
    Dead = 4,
    /// Out of the roster with its host: the bridge to it was lost.
    Partitioned = 6,
    /// Stopped by an injected freeze (SIGSTOP), until its thaw.
    Frozen = 3,
    /// Its state of this step missed the deadline (or the step has no row of it).
    Late = 1,
    /// The tick of this step carried an older sample of it.
    Stale = 2,
    /// A new process of it, from its respawn until one second after it rejoined.
    Respawned = 5,
    /// In the roster and on time.
    Ok = 0,
}

impl Status {
    /// Every status, in the order of the page's legend.
    pub const ALL: [Status; 7] = [
        Status::Ok,
        Status::Late,
        Status::Stale,
        Status::Frozen,
        Status::Dead,
        Status::Respawned,
        Status::Partitioned,
    ];

    /// The name the page and its legend use.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "on time",
            Status::Late => "late",
            Status::Stale => "stale",
            Status::Frozen => "frozen",
            Status::Dead => "dead",
            Status::Respawned => "respawned",
            Status::Partitioned => "partitioned",
        }
    }

    /// Of the states that apply, the one shown.
    fn rank(self) -> u8 {
        match self {
            Status::Dead => 0,
            Status::Partitioned => 1,
            Status::Frozen => 2,
            Status::Late => 3,
            Status::Stale => 4,
            Status::Respawned => 5,
            Status::Ok => 6,
        }
    }
}

/// A window of steps `[from, to)`; `to` is `None` while it is open.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Window {
    status: Status,
    from: u64,
    to: Option<u64>,
}

impl Window {
    fn covers(&self, step: u64) -> bool {
        step >= self.from && self.to.is_none_or(|to| step < to)
    }
}

/// Builds each agent's [`Status`] per step from what the run recorded.
#[derive(Clone, Debug)]
pub struct Tracker {
    agents: usize,
    /// Steps of one second: how long a respawned agent stays marked after its rejoin.
    second: u64,
    windows: HashMap<usize, Vec<Window>>,
    late: BTreeSet<(u64, usize)>,
    stale: BTreeSet<(u64, usize)>,
}

impl Tracker {
    /// A tracker for `agents` agents, stepping every `dt` seconds.
    pub fn new(agents: usize, dt: f64) -> Self {
        Tracker {
            agents,
            second: (1.0 / dt).round().max(1.0) as u64,
            windows: HashMap::new(),
            late: BTreeSet::new(),
            stale: BTreeSet::new(),
        }
    }

    fn open(&mut self, agent: usize, status: Status, from: u64) {
        let list = self.windows.entry(agent).or_default();
        if list.iter().any(|w| w.status == status && w.to.is_none()) {
            return;
        }
        list.push(Window {
            status,
            from,
            to: None,
        });
    }

    fn close(&mut self, agent: usize, status: Status, to: u64) {
        if let Some(list) = self.windows.get_mut(&agent) {
            for w in list
                .iter_mut()
                .filter(|w| w.status == status && w.to.is_none())
            {
                w.to = Some(to.max(w.from));
            }
        }
    }

    /// Takes one event of events.jsonl into account.
    pub fn event(&mut self, event: &Event) {
        match *event {
            Event::Freeze { agent, step, .. } => self.open(agent, Status::Frozen, step),
            Event::Thaw { agent, step } => self.close(agent, Status::Frozen, step),
            Event::Kill { agent, step, .. } => self.open(agent, Status::Dead, step),
            Event::DeathDetected {
                agent,
                step,
                detected_by,
                ..
            } => {
                if detected_by == Detection::Partition {
                    self.open(agent, Status::Partitioned, step);
                } else {
                    self.open(agent, Status::Dead, step);
                }
                // A death ends a freeze: SIGKILL needs no thaw.
                self.close(agent, Status::Frozen, step);
            }
            Event::Respawn { agent, step, .. } => {
                self.close(agent, Status::Dead, step);
                self.close(agent, Status::Partitioned, step);
                self.open(agent, Status::Respawned, step);
            }
            Event::Rejoin { agent, step, .. } => {
                self.close(agent, Status::Respawned, step + self.second);
            }
            Event::RosterChange {
                agent,
                change: Change::Joined,
                step,
                ..
            } => {
                // A host that came back, or an agent that rejoined without a respawn.
                self.close(agent, Status::Dead, step);
                self.close(agent, Status::Partitioned, step);
            }
            _ => {}
        }
    }

    /// Agent `agent`'s state of step `step` was late (a state row of misses.csv).
    pub fn late(&mut self, step: u64, agent: usize) {
        self.late.insert((step, agent));
    }

    /// The tick of step `step` carried an older sample of `agent` (the journal's
    /// `entry T J S` with S < T).
    pub fn stale(&mut self, step: u64, agent: usize) {
        self.stale.insert((step, agent));
    }

    /// Agent `agent`'s state at step `step`, `has_row` saying whether trajectories.csv
    /// has a row of it there.
    pub fn status(&self, step: u64, agent: usize, has_row: bool) -> Status {
        let mut best = if has_row { Status::Ok } else { Status::Late };
        let mut consider = |s: Status| {
            if s.rank() < best.rank() {
                best = s;
            }
        };
        if let Some(list) = self.windows.get(&agent) {
            for w in list.iter().filter(|w| w.covers(step)) {
                consider(w.status);
            }
        }
        if self.late.contains(&(step, agent)) {
            consider(Status::Late);
        }
        if self.stale.contains(&(step, agent)) {
            consider(Status::Stale);
        }
        best
    }

    /// The states of every agent at `step` (`rows[i]`: agent i has a row there), as the
    /// page's bytes.
    pub fn row(&self, step: u64, rows: &[bool]) -> Vec<u8> {
        (0..self.agents)
            .map(|i| self.status(step, i, rows.get(i).copied().unwrap_or(false)) as u8)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker() -> Tracker {
        Tracker::new(4, 0.02)
    }

    #[test]
    fn a_freeze_colours_its_steps_until_the_thaw_and_is_open_until_then() {
        let mut t = tracker();
        t.event(&Event::Freeze {
            agent: 2,
            step: 100,
            duration_ms: 600.0,
        });
        assert_eq!(t.status(99, 2, true), Status::Ok);
        assert_eq!(t.status(100, 2, true), Status::Frozen);
        assert_eq!(
            t.status(5_000, 2, true),
            Status::Frozen,
            "open until thawed"
        );
        t.event(&Event::Thaw {
            agent: 2,
            step: 130,
        });
        assert_eq!(t.status(129, 2, true), Status::Frozen);
        assert_eq!(t.status(130, 2, true), Status::Ok);
        assert_eq!(t.status(110, 1, true), Status::Ok, "only its agent");
    }

    #[test]
    fn a_death_outranks_a_late_state_and_a_respawn_shows_until_a_second_after_rejoin() {
        let mut t = tracker();
        t.late(150, 1);
        t.event(&Event::Kill {
            agent: 1,
            pid: 9,
            step: 150,
        });
        t.event(&Event::DeathDetected {
            agent: 1,
            pid: 9,
            detected_by: Detection::Scheduled,
            step: 150,
            detection_ms: None,
        });
        assert_eq!(t.status(150, 1, false), Status::Dead);
        t.event(&Event::Respawn {
            agent: 1,
            pid: 10,
            step: 175,
        });
        t.event(&Event::Rejoin {
            agent: 1,
            pid: 10,
            step: 177,
        });
        assert_eq!(t.status(174, 1, false), Status::Dead);
        assert_eq!(t.status(175, 1, false), Status::Late, "no row yet");
        assert_eq!(t.status(178, 1, true), Status::Respawned);
        assert_eq!(t.status(177 + 50, 1, true), Status::Ok);
    }

    #[test]
    fn a_partition_lasts_until_the_host_joins_again() {
        let mut t = tracker();
        t.event(&Event::DeathDetected {
            agent: 3,
            pid: 0,
            detected_by: Detection::Partition,
            step: 40,
            detection_ms: Some(3.0),
        });
        assert_eq!(t.status(60, 3, false), Status::Partitioned);
        t.event(&Event::RosterChange {
            agent: 3,
            change: Change::Joined,
            step: 80,
            epoch: 3,
            live: 4,
        });
        assert_eq!(t.status(80, 3, true), Status::Ok);
    }

    #[test]
    fn late_outranks_stale_and_a_missing_row_reads_late() {
        let mut t = tracker();
        t.stale(10, 0);
        assert_eq!(t.status(10, 0, true), Status::Stale);
        t.late(10, 0);
        assert_eq!(t.status(10, 0, true), Status::Late);
        assert_eq!(t.row(11, &[true, false, true, true]), vec![0, 1, 0, 0]);
    }
}
