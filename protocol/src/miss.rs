//! Why a deadline was missed: the record of one late state or one step over budget, the
//! rule that gives it a cause, and the run's tally of causes.
//!
//! Every stamp is CLOCK_MONOTONIC, which the clock and the agents of a machine share,
//! so a late state splits into the parts of its way:
//! - `wake`: tick published → the agent has woken and read it (the scheduler);
//! - `compute`: perceive → control → integrate, with the `slow` fault's extra work;
//! - `send`: compute done → the state handed to iceoryx2;
//! - `collect`: handed over → the clock has it.
//!
//! The rule ([`cause`]) is documented in docs/latency.md ("Why a deadline was missed").

use crate::time::Nanos;
use serde::{Deserialize, Serialize};

use crate::event::Detection;
use crate::message::StateSample;

/// Why a state was late (or a step over budget).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The agent woke late for its tick: it waited for a CPU.
    LateWake,
    /// The agent's compute ran past the budget (an injected `slow` window included).
    ComputeOverrun,
    /// The state left late after its compute, or left in time and reached the clock
    /// late: the transport and the clock's collection.
    Publish,
    /// The machine itself stopped longer than the state's slack: the probe, which
    /// nothing on the machine outranks, woke that much late in the state's window.
    MachineStall,
    /// The run froze the agent (`--freeze`).
    Frozen,
    /// The agent died (or was killed) before it answered.
    Dead,
    /// The agent's host was cut off (its bridge was lost) before it answered.
    Partitioned,
    /// No answer came, and the agent neither died nor was frozen by the run: it hung by
    /// itself (a stall the run did not inject, dropped by `--stall-policy drop`), or the
    /// run ended first.
    Unanswered,
}

impl Cause {
    pub const ALL: [Cause; 8] = [
        Cause::LateWake,
        Cause::ComputeOverrun,
        Cause::Publish,
        Cause::MachineStall,
        Cause::Frozen,
        Cause::Dead,
        Cause::Partitioned,
        Cause::Unanswered,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Cause::LateWake => "late_wake",
            Cause::ComputeOverrun => "compute_overrun",
            Cause::Publish => "publish",
            Cause::MachineStall => "machine_stall",
            Cause::Frozen => "frozen",
            Cause::Dead => "dead",
            Cause::Partitioned => "partitioned",
            Cause::Unanswered => "unanswered",
        }
    }
}

/// A state's way from its tick to the clock, in ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Breakdown {
    pub wake_ns: u64,
    pub compute_ns: u64,
    pub send_ns: u64,
    pub collect_ns: u64,
}

impl Breakdown {
    /// The parts of state `w`, answering a tick published at `published`, collected by
    /// the clock at `collected`. Another host's network legs are left out of wake and
    /// collect (they are their own stages).
    pub fn of(w: &StateSample, published: Nanos, collected: Nanos) -> Self {
        let wake = w.t_woke_ns.saturating_sub(published.as_ns());
        Breakdown {
            wake_ns: wake.saturating_sub(u64::from(w.net_tick_ns)),
            compute_ns: w.t_computed_ns.saturating_sub(w.t_woke_ns),
            send_ns: w.t_sent_ns.saturating_sub(w.t_computed_ns),
            collect_ns: collected
                .since(w.sent_at())
                .saturating_sub(u64::from(w.net_state_ns)),
        }
    }

    /// The agent's own response: tick published → its state handed over.
    pub fn response_ns(&self) -> u64 {
        self.wake_ns + self.compute_ns + self.send_ns
    }
}

/// How a late state's wait ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WaitEnd {
    /// It came, with these parts; `sent_late`: it left the agent after the deadline.
    Answered { parts: Breakdown, sent_late: bool },
    /// The agent answered a later tick instead: it slept through this one.
    Overtaken,
    /// The agent left the roster first, found so.
    Left(Detection),
    /// Nothing came before the run ended.
    Unanswered,
}

/// The cause of a late state, by the documented rule, in order:
/// 1. the agent left the roster first: `dead` (`partitioned` for a lost host,
///    `unanswered` for a stall dropped by policy);
/// 2. the run froze it: `frozen`;
/// 3. the machine stalled in its window at least as long as the state was late:
///    `machine_stall` (without the stall it would have been in time);
/// 4. it left the agent in time and reached the clock late: `publish`;
/// 5. otherwise the largest part of its own response: `late_wake`, `compute_overrun`
///    or `publish` (send); a tick it slept through is a `late_wake`;
/// 6. a `late_wake` while the agent was still busy with a late answer to an earlier
///    tick (`busy`: that answer's cause) is that cause: a slow compute makes the next
///    wake late too;
/// 7. nothing came: `unanswered`.
pub fn cause(
    outcome: WaitEnd,
    frozen: bool,
    stall_ns: u64,
    late_ns: u64,
    busy: Option<Cause>,
) -> Cause {
    if let WaitEnd::Left(how) = outcome {
        return match how {
            Detection::Partition => Cause::Partitioned,
            Detection::Stalled => Cause::Unanswered,
            _ => Cause::Dead,
        };
    }
    if frozen {
        return Cause::Frozen;
    }
    if stall_ns > 0 && stall_ns >= late_ns {
        return Cause::MachineStall;
    }
    let late_wake = busy.unwrap_or(Cause::LateWake);
    match outcome {
        WaitEnd::Answered {
            sent_late: false, ..
        } => Cause::Publish,
        WaitEnd::Answered { parts: b, .. } => {
            if b.compute_ns >= b.wake_ns && b.compute_ns >= b.send_ns {
                Cause::ComputeOverrun
            } else if b.wake_ns >= b.send_ns {
                late_wake
            } else {
                Cause::Publish
            }
        }
        WaitEnd::Overtaken => late_wake,
        WaitEnd::Unanswered | WaitEnd::Left(_) => Cause::Unanswered,
    }
}

/// What a record is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissKind {
    /// One agent's state was not in by its deadline.
    State,
    /// A step's latency (tick published → last state in) exceeded the budget; the agent
    /// is the one whose state came last.
    Step,
}

/// One late state or one step over budget: a row of misses.csv.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Miss {
    pub kind: MissKind,
    /// The tick's step.
    pub step: u64,
    pub agent: usize,
    /// How late: past the deadline (a state), past the budget (a step), in ns.
    pub late_ns: u64,
    /// The parts of the state's way, when it came.
    pub parts: Option<Breakdown>,
    /// The CPU the agent sent it from, when it came.
    pub cpu: Option<u32>,
    /// The machine's worst stall in the state's window (ns; 0: none seen or no probe).
    pub stall_ns: u64,
    pub cause: Cause,
}

/// The machine's stalls the probe reported, kept for a while: what overlapped a window.
#[derive(Clone, Debug, Default)]
pub struct Stalls {
    /// (start, end), by end. The probe's threads (one per CPU) report in turn, so a
    /// stall can end before the last one reported: it is put in its place.
    recent: std::collections::VecDeque<(Nanos, Nanos)>,
}

impl Stalls {
    /// How long stalls are kept: longer than any state's wait (the ledger's grace).
    const KEEP_NS: u64 = 5_000_000_000;

    /// The machine stood still from `start` to `end`.
    pub fn add(&mut self, start: Nanos, end: Nanos) {
        let at = self.recent.partition_point(|&(_, e)| e <= end);
        self.recent.insert(at, (start, end));
        let newest = self.recent.back().map_or(end, |&(_, e)| e);
        while self
            .recent
            .front()
            .is_some_and(|&(_, e)| e + Self::KEEP_NS < newest)
        {
            self.recent.pop_front();
        }
    }

    /// The longest part of one stall inside `from..to` (ns).
    ///
    /// Only the stalls that end after `from` can overlap, and they are the last ones:
    /// a late state asks about its own step, so this looks at the few stalls of the
    /// last steps, not at every stall of the last seconds (in a storm of misses on a
    /// machine that stalls often, the clock asked this for every late state).
    pub fn worst_in(&self, from: Nanos, to: Nanos) -> u64 {
        let first = self.recent.partition_point(|&(_, e)| e <= from);
        self.recent
            .range(first..)
            .map(|&(s, e)| e.min(to).since(s.max(from)))
            .max()
            .unwrap_or(0)
    }
}

/// The run's misses, summed up as rtla's auto-analysis does: the share of each cause,
/// the worst step with its parts, the agents most often late.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissAnalysis {
    /// Late states by cause (every cause, zeros included, in [`Cause::ALL`] order).
    pub states_by_cause: std::collections::BTreeMap<Cause, u64>,
    /// Steps over budget by the cause of their last state.
    pub steps_by_cause: std::collections::BTreeMap<Cause, u64>,
    /// The step furthest over budget (or, with none, the latest state).
    pub worst: Option<Miss>,
    /// Up to 5 agents with the most late states: (agent, late states), most first.
    pub most_late: Vec<(usize, u64)>,
    /// Late states by agent.
    #[serde(skip)]
    by_agent: std::collections::BTreeMap<usize, u64>,
}

impl Default for MissAnalysis {
    fn default() -> Self {
        let zero = || Cause::ALL.iter().map(|&c| (c, 0)).collect();
        MissAnalysis {
            states_by_cause: zero(),
            steps_by_cause: zero(),
            worst: None,
            most_late: Vec::new(),
            by_agent: Default::default(),
        }
    }
}

impl MissAnalysis {
    /// The analysis of `misses`.
    pub fn of<'a>(misses: impl IntoIterator<Item = &'a Miss>) -> Self {
        let mut a = MissAnalysis::default();
        for m in misses {
            a.add(m);
        }
        a.finished()
    }

    /// Counts one more record.
    pub fn add(&mut self, m: &Miss) {
        let by = match m.kind {
            MissKind::State => {
                *self.by_agent.entry(m.agent).or_insert(0) += 1;
                &mut self.states_by_cause
            }
            MissKind::Step => &mut self.steps_by_cause,
        };
        *by.entry(m.cause).or_insert(0) += 1;
        let rank = |m: &Miss| (m.kind == MissKind::Step, m.late_ns);
        if self.worst.as_ref().is_none_or(|w| rank(m) > rank(w)) {
            self.worst = Some(*m);
        }
    }

    /// The analysis as reported: with the agents most often late ranked.
    pub fn finished(mut self) -> Self {
        let mut late: Vec<(usize, u64)> = self.by_agent.iter().map(|(&a, &n)| (a, n)).collect();
        late.sort_by(|x, y| y.1.cmp(&x.1).then(x.0.cmp(&y.0)));
        late.truncate(5);
        self.most_late = late;
        self
    }

    /// Agent `agent`'s late states.
    pub fn late_states_of(&self, agent: usize) -> u64 {
        self.by_agent.get(&agent).copied().unwrap_or(0)
    }

    /// Late states in all.
    pub fn states(&self) -> u64 {
        self.states_by_cause.values().sum()
    }

    /// The late states' causes with a share, most first (causes with none left out).
    pub fn shares(&self) -> Vec<(Cause, u64, f64)> {
        let total = self.states().max(1) as f64;
        let mut v: Vec<(Cause, u64, f64)> = self
            .states_by_cause
            .iter()
            .filter(|(_, &n)| n > 0)
            .map(|(&c, &n)| (c, n, n as f64 / total))
            .collect();
        v.sort_by_key(|x| std::cmp::Reverse(x.1));
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    fn parts(wake: u64, compute: u64, send: u64) -> Breakdown {
        Breakdown {
            wake_ns: wake * MS,
            compute_ns: compute * MS,
            send_ns: send * MS,
            collect_ns: 0,
        }
    }

    fn answered(b: Breakdown) -> WaitEnd {
        WaitEnd::Answered {
            parts: b,
            sent_late: true,
        }
    }

    #[test]
    fn the_largest_part_of_a_late_state_is_its_cause() {
        assert_eq!(
            cause(answered(parts(1, 30, 0)), false, 0, 11 * MS, None),
            Cause::ComputeOverrun
        );
        assert_eq!(
            cause(answered(parts(25, 1, 0)), false, 0, 6 * MS, None),
            Cause::LateWake
        );
        assert_eq!(
            cause(answered(parts(2, 1, 22)), false, 0, 5 * MS, None),
            Cause::Publish
        );
        // Left in time, came late: the way to the clock.
        let in_time = WaitEnd::Answered {
            parts: parts(5, 1, 0),
            sent_late: false,
        };
        assert_eq!(cause(in_time, false, 0, MS, None), Cause::Publish);
        assert_eq!(
            cause(WaitEnd::Overtaken, false, 0, MS, None),
            Cause::LateWake
        );
        assert_eq!(
            cause(WaitEnd::Unanswered, false, 0, MS, None),
            Cause::Unanswered
        );
        // Still busy with its own overrun: the late wake and the skipped tick are it.
        let busy = Some(Cause::ComputeOverrun);
        assert_eq!(
            cause(answered(parts(12, 1, 0)), false, 0, MS, busy),
            Cause::ComputeOverrun
        );
        assert_eq!(
            cause(WaitEnd::Overtaken, false, 0, MS, busy),
            Cause::ComputeOverrun
        );
        assert_eq!(
            cause(answered(parts(2, 1, 22)), false, 0, MS, busy),
            Cause::Publish
        );
    }

    #[test]
    fn leaving_the_roster_and_a_freeze_come_before_the_timing_and_a_long_stall_before_the_parts() {
        let slow = answered(parts(1, 30, 0));
        let left = |d| cause(WaitEnd::Left(d), true, 99 * MS, MS, None);
        assert_eq!(left(Detection::Supervisor), Cause::Dead);
        assert_eq!(left(Detection::Scheduled), Cause::Dead);
        assert_eq!(left(Detection::Partition), Cause::Partitioned);
        assert_eq!(left(Detection::Stalled), Cause::Unanswered);
        assert_eq!(cause(slow, true, 99 * MS, MS, None), Cause::Frozen);
        // A stall as long as the lateness explains it; a shorter one does not.
        assert_eq!(
            cause(slow, false, 12 * MS, 11 * MS, None),
            Cause::MachineStall
        );
        assert_eq!(
            cause(slow, false, 10 * MS, 11 * MS, None),
            Cause::ComputeOverrun
        );
    }

    #[test]
    fn a_breakdown_splits_the_way_and_leaves_the_network_out() {
        let w = StateSample {
            t_woke_ns: 1_500,
            t_computed_ns: 1_800,
            t_sent_ns: 1_850,
            net_tick_ns: 200,
            net_state_ns: 100,
            ..Default::default()
        };
        let b = Breakdown::of(&w, at(1_000), at(2_000));
        assert_eq!(
            (b.wake_ns, b.compute_ns, b.send_ns, b.collect_ns),
            (300, 300, 50, 50)
        );
        assert_eq!(b.response_ns(), 650);
    }

    #[test]
    fn stalls_give_their_longest_overlap_with_a_window_and_age_out() {
        let mut s = Stalls::default();
        s.add(at(100), at(400));
        s.add(at(1_000), at(1_100));
        assert_eq!(s.worst_in(at(300), at(2_000)), 100);
        assert_eq!(s.worst_in(at(0), at(350)), 250);
        assert_eq!(s.worst_in(at(500), at(900)), 0);
        s.add(at(10_000_000_000), at(10_000_000_001));
        assert_eq!(s.worst_in(at(0), at(2_000)), 0, "old stalls are forgotten");
    }

    #[test]
    fn stalls_reported_out_of_order_are_found_as_a_scan_of_all_of_them_finds_them() {
        // Two CPUs' probes report in turn: ends do not arrive in order, and a long
        // stall can end after short ones that started later.
        let mut s = Stalls::default();
        let mut all = Vec::new();
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for k in 0..400u64 {
            let start = k * 1_000_000 + next() % 3_000_000;
            let end = start + 200_000 + next() % 8_000_000;
            s.add(at(start), at(end));
            all.push((start, end));
        }
        let scan = |from: u64, to: u64| {
            all.iter()
                .map(|&(s, e): &(u64, u64)| e.min(to).saturating_sub(s.max(from)))
                .max()
                .unwrap_or(0)
        };
        for _ in 0..2_000 {
            let from = next() % 410_000_000;
            let to = from + next() % 40_000_000;
            assert_eq!(s.worst_in(at(from), at(to)), scan(from, to), "{from}..{to}");
        }
    }

    #[test]
    fn the_analysis_shares_causes_ranks_agents_and_keeps_the_worst_step() {
        let m = |kind, agent, late_ns, cause| Miss {
            kind,
            step: late_ns,
            agent,
            late_ns,
            parts: None,
            cpu: None,
            stall_ns: 0,
            cause,
        };
        let misses = [
            m(MissKind::State, 4, 30, Cause::ComputeOverrun),
            m(MissKind::State, 4, 20, Cause::ComputeOverrun),
            m(MissKind::State, 2, 90, Cause::Frozen),
            m(MissKind::Step, 4, 10, Cause::ComputeOverrun),
            m(MissKind::State, 1, 5, Cause::LateWake),
        ];
        let a = MissAnalysis::of(&misses);
        assert_eq!(a.states(), 4);
        assert_eq!(a.states_by_cause[&Cause::ComputeOverrun], 2);
        assert_eq!(a.steps_by_cause[&Cause::ComputeOverrun], 1);
        assert_eq!(a.states_by_cause.len(), Cause::ALL.len());
        assert_eq!(a.shares()[0], (Cause::ComputeOverrun, 2, 0.5));
        assert_eq!(a.most_late, vec![(4, 2), (1, 1), (2, 1)]);
        let worst = a.worst.unwrap();
        assert_eq!(
            (worst.kind, worst.late_ns),
            (MissKind::Step, 10),
            "a step ranks first"
        );
    }
}
