//! trace.json: a window of a realtime run as a timeline for the Perfetto UI (or
//! chrome://tracing), in Chrome's JSON trace-event format.
//!
//! One track per process: the clock (a span per step, from its tick to its last state),
//! each agent (spans for wake, compute and send of each answer), and the bridges when
//! the run has other hosts. Instants mark what happened: deadline misses, kills,
//! freezes, slow windows, respawns, partitions, the machine's stalls.
//!
//! A whole run at N = 500 would be hundreds of MB, so the recorder keeps a window
//! ([`TraceWindow`]): every step, a range of sim time, or the K worst steps with their
//! neighbours. It holds the newest steps open until the clock has measured each one's
//! latency (tick out → the last live agent's state in: a frozen agent's tick settles
//! only when it answers again), ranks a step by that latency, the one the summary
//! reports, and copies a step's neighbourhood out when it ranks among the worst so
//! far: memory stays K windows and the open steps, whatever the run's length.
//!
//! [`trace`] writes the file, with every complete event nested on its thread.

mod trace;

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};
use swarmrt_protocol::Answer;

use crate::event::EventRecord;
use crate::misses::Miss;

/// Which steps a trace keeps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TraceWindow {
    /// Every step (short runs).
    All,
    /// The steps whose tick time is in `from..=to` (s).
    Range { from: f64, to: f64 },
    /// The `k` steps with the longest latency, each with `around` steps either side;
    /// steps whose windows would overlap count as one, the worst of them.
    Worst { k: usize, around: u64 },
}

impl std::str::FromStr for TraceWindow {
    type Err = String;

    /// `all`, `worst`, `worst:K`, or `FROM..TO` in seconds (`8s..12s` or `8..12`).
    fn from_str(s: &str) -> Result<Self, String> {
        let expected =
            "expected all, worst, worst:K (K in 1..=100) or FROM..TO in seconds (8s..12s)";
        let s = s.trim();
        if s == "all" {
            return Ok(TraceWindow::All);
        }
        if s == "worst" {
            return Ok(TraceWindow::Worst { k: 5, around: 2 });
        }
        if let Some(k) = s.strip_prefix("worst:") {
            return match k.parse::<usize>() {
                Ok(k) if (1..=100).contains(&k) => Ok(TraceWindow::Worst { k, around: 2 }),
                _ => Err(format!("`{s}`: {expected}")),
            };
        }
        let secs = |x: &str| {
            x.trim()
                .trim_end_matches('s')
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
        };
        match s.split_once("..").map(|(a, b)| (secs(a), secs(b))) {
            Some((Some(from), Some(to))) if from <= to => Ok(TraceWindow::Range { from, to }),
            _ => Err(format!("`{s}`: {expected}")),
        }
    }
}

/// Steps held open at most, waiting for their latency: a tick still owed beyond them
/// is ranked as far as it is known (it took at least until the newest tick).
const MAX_OPEN: usize = 500;

/// One step's gather, as the clock hands it over.
#[derive(Clone, Debug, Default)]
pub struct TimelineStep {
    pub step: u64,
    pub published_ns: u64,
    /// The agents the tick went to.
    pub expected: u32,
    /// The answers that came in its gather (some may answer earlier ticks).
    pub answers: Vec<Answer>,
    /// The steps whose latency the clock measured in this gather, with it (ns).
    pub settled: Vec<(u64, u64)>,
}

/// One step as the trace keeps it.
#[derive(Clone, Debug, Default)]
struct Step {
    published_ns: u64,
    /// The agents the tick went to.
    expected: u32,
    /// The answers to this tick, wherever they came in.
    answers: Vec<Answer>,
    /// Tick published → the last answer to it in (ns).
    answered_ns: u64,
    /// The step's latency as the clock measured it, once it has.
    measured_ns: Option<u64>,
    /// Worst mode: it has been ranked.
    ranked: bool,
    /// The run ended with the step still owed an answer: its span lasts to the end.
    unfinished: bool,
}

impl Step {
    /// Its latency: the clock's, or as far as known at `now` (a tick still owed answers
    /// took at least until now).
    fn latency_at(&self, now: u64) -> u64 {
        match self.measured_ns {
            Some(ns) => ns,
            None if self.answers.len() < self.expected as usize => {
                self.answered_ns.max(now.saturating_sub(self.published_ns))
            }
            None => self.answered_ns,
        }
    }

    /// The clock track's span: the measured latency, else the answers'.
    fn span_ns(&self) -> u64 {
        self.measured_ns.unwrap_or(self.answered_ns)
    }

    fn add(&mut self, a: Answer) {
        self.answered_ns = self
            .answered_ns
            .max(a.collected_ns.saturating_sub(self.published_ns));
        self.answers.push(a);
    }
}

/// One of the worst steps so far, and the steps around it.
struct Chosen {
    latency: u64,
    centre: u64,
    /// Its run of consecutive steps longer than dt: one incident, one window.
    incident: u64,
    window: Vec<(u64, Step)>,
}

/// Builds a run's trace as its steps come (on the recorder thread).
pub struct Timeline {
    window: TraceWindow,
    dt: f64,
    /// Steps kept for the trace.
    kept: BTreeMap<u64, Step>,
    /// The newest steps, in step order: for late answers, for the clock's latencies
    /// and for the worst steps' neighbours.
    open: VecDeque<(u64, Step)>,
    /// Worst mode: the steps chosen so far, with their neighbourhoods.
    chosen: Vec<Chosen>,
    events: Vec<EventRecord>,
    misses: Vec<Miss>,
    stalls: Vec<(u64, u64)>,
    /// The first tick of the run: time zero of the trace.
    origin_ns: Option<u64>,
    /// When the run stopped, once it has.
    ended_ns: Option<u64>,
    /// Worst mode: the newest ranked step longer than dt, and its incident.
    last_over: Option<(u64, u64)>,
    incidents: u64,
}

impl Timeline {
    pub fn new(window: TraceWindow, dt: f64) -> Self {
        Timeline {
            window,
            dt,
            kept: BTreeMap::new(),
            open: VecDeque::new(),
            chosen: Vec::new(),
            events: Vec::new(),
            misses: Vec::new(),
            stalls: Vec::new(),
            origin_ns: None,
            ended_ns: None,
            last_over: None,
            incidents: 0,
        }
    }

    /// Steps held open at least: late answers come within a few steps.
    fn min_open(&self) -> usize {
        match self.window {
            TraceWindow::Worst { around, .. } => 2 * around as usize + 4,
            _ => 4,
        }
    }

    /// One step's gather.
    pub fn step(&mut self, s: TimelineStep) {
        self.origin_ns.get_or_insert(s.published_ns);
        let now = s.published_ns;
        self.open.push_back((
            s.step,
            Step {
                published_ns: s.published_ns,
                expected: s.expected,
                ..Step::default()
            },
        ));
        for a in s.answers {
            if let Some(step) = self.find(a.tick) {
                step.add(a);
            }
        }
        for (k, ns) in s.settled {
            if let Some(step) = self.find(k) {
                step.measured_ns = Some(ns);
            }
        }
        if let TraceWindow::Worst { around, .. } = self.window {
            self.rank_ready(around, now);
        }
        self.retire_old(now);
    }

    fn find(&mut self, k: u64) -> Option<&mut Step> {
        let i = self.open.partition_point(|(s, _)| *s < k);
        match self.open.get_mut(i) {
            Some((s, step)) if *s == k => Some(step),
            _ => None,
        }
    }

    /// Worst mode: ranks each step whose latency the clock has measured and whose
    /// neighbours have all come.
    fn rank_ready(&mut self, around: u64, now: u64) {
        let Some(newest) = self.open.back().map(|(k, _)| *k) else {
            return;
        };
        let ready: Vec<u64> = self
            .open
            .iter()
            .filter(|(k, s)| !s.ranked && s.measured_ns.is_some() && k + around <= newest)
            .map(|(k, _)| *k)
            .collect();
        for k in ready {
            self.rank(k, around, now);
        }
    }

    /// Ranks open step `centre` by its latency as known at `now`.
    fn rank(&mut self, centre: u64, around: u64, now: u64) {
        let TraceWindow::Worst { k, .. } = self.window else {
            return;
        };
        let Some(step) = self.find(centre) else {
            return;
        };
        step.ranked = true;
        let latency = step.latency_at(now);
        // Steps over dt in a row (a freeze, a long stall) are one incident.
        let incident = match self.last_over {
            Some((last, id)) if last + 1 == centre => id,
            _ => {
                self.incidents += 1;
                self.incidents
            }
        };
        if latency > (self.dt * 1e9) as u64 {
            self.last_over = Some((centre, incident));
        }
        if !self.ranks(latency, k) {
            return;
        }
        let lo = centre.saturating_sub(around);
        let hi = centre + around;
        let window: Vec<(u64, Step)> = self
            .open
            .iter()
            .filter(|(s, _)| (lo..=hi).contains(s))
            .cloned()
            .collect();
        self.choose(
            Chosen {
                latency,
                centre,
                incident,
                window,
            },
            k,
        );
    }

    /// Lets go of the oldest open steps that nothing waits for any more: their
    /// latency is measured and, in worst mode, every step they neighbour is ranked.
    /// Beyond [`MAX_OPEN`] the oldest goes anyway, ranked as far as known.
    fn retire_old(&mut self, now: u64) {
        while self.open.len() > self.min_open() {
            let Some(front) = self.open.front().map(|(k, _)| *k) else {
                return;
            };
            let waited_for = match self.window {
                TraceWindow::Worst { around, .. } => self
                    .open
                    .iter()
                    .take_while(|(k, _)| *k <= front + around)
                    .any(|(_, s)| !s.ranked),
                _ => self
                    .open
                    .front()
                    .is_some_and(|(_, s)| s.measured_ns.is_none()),
            };
            if waited_for && self.open.len() <= MAX_OPEN {
                return;
            }
            if let TraceWindow::Worst { around, .. } = self.window {
                if self.open.front().is_some_and(|(_, s)| !s.ranked) {
                    self.rank(front, around, now);
                }
            }
            if let Some((k, s)) = self.open.pop_front() {
                self.retire(k, s);
            }
        }
    }

    /// Whether a step of `latency` ranks among the `k` worst so far.
    fn ranks(&self, latency: u64, k: usize) -> bool {
        let weakest = self.chosen.iter().map(|c| c.latency).min().unwrap_or(0);
        self.chosen.len() < k || latency > weakest
    }

    /// Keeps `candidate`, and lets go of the weakest beyond `k`. One incident (the
    /// steps of one freeze are all among the worst), or windows that would overlap,
    /// get one window: the worst step's.
    fn choose(&mut self, candidate: Chosen, k: usize) {
        let reach = match self.window {
            TraceWindow::Worst { around, .. } => 2 * around,
            _ => 0,
        };
        if let Some(c) = self.chosen.iter_mut().find(|c| {
            c.incident == candidate.incident || c.centre.abs_diff(candidate.centre) <= reach
        }) {
            if candidate.latency > c.latency {
                *c = candidate;
            }
            return;
        }
        self.chosen.push(candidate);
        if self.chosen.len() > k {
            if let Some((i, _)) = self
                .chosen
                .iter()
                .enumerate()
                .min_by_key(|(_, c)| (c.latency, std::cmp::Reverse(c.centre)))
            {
                self.chosen.swap_remove(i);
            }
        }
    }

    /// A step leaves the open steps: kept if the window wants it.
    fn retire(&mut self, k: u64, s: Step) {
        let t = k as f64 * self.dt;
        let keep = match self.window {
            TraceWindow::All => true,
            TraceWindow::Range { from, to } => (from..=to).contains(&t),
            TraceWindow::Worst { .. } => {
                // The chosen windows copied it when their centre ranked: now it is final.
                for c in &mut self.chosen {
                    if let Some((_, copy)) = c.window.iter_mut().find(|(w, _)| *w == k) {
                        *copy = s.clone();
                    }
                }
                false
            }
        };
        if keep {
            self.kept.insert(k, s);
        }
    }

    pub fn event(&mut self, e: &EventRecord) {
        self.events.push(e.clone());
    }

    pub fn miss(&mut self, m: &Miss) {
        self.misses.push(*m);
    }

    /// The run stopped at `ns`: steps still owed a state lasted at least until then.
    pub fn end(&mut self, ns: u64) {
        self.ended_ns = Some(ns);
    }

    /// The machine stood still from `start` to `end` (the probe).
    pub fn stall(&mut self, start: u64, end: u64) {
        self.stalls.push((start, end));
    }

    /// The steps the trace keeps, once the run is over: the last ones are ranked as
    /// they are, with the neighbours they have.
    fn finish_steps(&mut self) -> BTreeMap<u64, Step> {
        let newest = self.open.back().map_or(0, |(_, s)| s.published_ns);
        let now = self.ended_ns.unwrap_or(newest).max(newest);
        for (_, s) in self.open.iter_mut() {
            if s.measured_ns.is_none() && s.answers.len() < s.expected as usize {
                s.answered_ns = s.latency_at(now);
                s.unfinished = true;
            }
        }
        if let TraceWindow::Worst { around, .. } = self.window {
            let unranked: Vec<u64> = self
                .open
                .iter()
                .filter(|(_, s)| !s.ranked)
                .map(|(k, _)| *k)
                .collect();
            for k in unranked {
                self.rank(k, around, now);
            }
        }
        while let Some((k, s)) = self.open.pop_front() {
            self.retire(k, s);
        }
        let mut steps = std::mem::take(&mut self.kept);
        for chosen in std::mem::take(&mut self.chosen) {
            for (k, s) in chosen.window {
                steps.entry(k).or_insert(s);
            }
        }
        steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    const MS: u64 = 1_000_000;

    fn answer(agent: u32, tick: u64, published: u64, compute_ms: u64) -> Answer {
        let woke = published + MS / 10;
        Answer {
            agent,
            pid: 100 + agent,
            tick,
            woke_ns: woke,
            computed_ns: woke + compute_ms * MS,
            sent_ns: woke + compute_ms * MS + 5_000,
            collected_ns: woke + compute_ms * MS + 20_000,
            cpu: 2,
            net_tick_ns: 0,
            net_state_ns: 0,
        }
    }

    /// `steps` steps of two agents: agent 1 computes 30 ms at `slow_at`, and is frozen
    /// at `frozen_at` for `frozen_for` steps, whose tick the clock settles when it
    /// answers again.
    fn run_with(
        window: TraceWindow,
        steps: u64,
        slow_at: u64,
        frozen_at: u64,
        frozen_for: u64,
    ) -> BTreeMap<u64, Step> {
        let mut t = Timeline::new(window, 0.02);
        let published = |k: u64| 1_000 * MS + k * 20 * MS;
        for k in 0..steps {
            let c = if k == slow_at { 30 } else { 1 };
            let frozen = (frozen_at..frozen_at + frozen_for).contains(&k);
            let answers = if frozen {
                vec![answer(0, k, published(k), 1)]
            } else {
                vec![answer(0, k, published(k), 1), answer(1, k, published(k), c)]
            };
            let mut settled = Vec::new();
            if !frozen {
                let latency = answers.iter().map(|a| a.collected_ns).max().unwrap();
                settled.push((k, latency - published(k)));
            }
            if k == frozen_at + frozen_for {
                for f in frozen_at..k {
                    settled.push((f, published(k) + MS - published(f)));
                }
            }
            t.step(TimelineStep {
                step: k,
                published_ns: published(k),
                expected: 2,
                answers,
                settled,
            });
        }
        t.finish_steps()
    }

    fn run(window: TraceWindow, steps: u64, slow_at: u64, frozen_at: u64) -> BTreeMap<u64, Step> {
        run_with(window, steps, slow_at, frozen_at, 1)
    }

    #[test]
    fn windows_parse_and_bad_ones_name_what_is_accepted() {
        assert_eq!("all".parse(), Ok(TraceWindow::All));
        assert_eq!("worst".parse(), Ok(TraceWindow::Worst { k: 5, around: 2 }));
        assert_eq!(
            "worst:3".parse(),
            Ok(TraceWindow::Worst { k: 3, around: 2 })
        );
        assert_eq!(
            "8s..12s".parse(),
            Ok(TraceWindow::Range {
                from: 8.0,
                to: 12.0
            })
        );
        for bad in ["worst:0", "12..8", "x", "worst:101", "-1..2"] {
            let e = bad.parse::<TraceWindow>().unwrap_err();
            assert!(e.contains("expected all, worst"), "{e}");
        }
    }

    #[test]
    fn the_worst_steps_are_kept_with_their_neighbours_and_nothing_else() {
        let steps = run(TraceWindow::Worst { k: 1, around: 2 }, 100, 40, 999);
        assert_eq!(
            steps.keys().copied().collect::<Vec<_>>(),
            vec![38, 39, 40, 41, 42]
        );
        assert!(steps[&40].span_ns() > 30 * MS);
        // A tick whose answer came three steps late outranks a slow one.
        let steps = run_with(TraceWindow::Worst { k: 1, around: 2 }, 100, 40, 70, 3);
        assert_eq!(
            steps.keys().copied().collect::<Vec<_>>(),
            vec![68, 69, 70, 71, 72]
        );
        let range = run(TraceWindow::Range { from: 0.5, to: 0.6 }, 100, 40, 999);
        assert_eq!(
            range.keys().copied().collect::<Vec<_>>(),
            (25..=30).collect::<Vec<_>>()
        );
        assert_eq!(run(TraceWindow::All, 10, 4, 999).len(), 10);
    }

    #[test]
    fn a_tick_settled_long_after_its_step_is_ranked_and_drawn_by_the_clocks_latency() {
        // Frozen for 48 steps (0.96 s): far more than the steps a window spans.
        let steps = run_with(TraceWindow::Worst { k: 1, around: 2 }, 200, 40, 100, 48);
        assert_eq!(
            steps.keys().copied().collect::<Vec<_>>(),
            vec![98, 99, 100, 101, 102]
        );
        assert_eq!(steps[&100].span_ns(), 48 * 20 * MS + MS);
        assert_eq!(steps[&101].span_ns(), 47 * 20 * MS + MS);
        // The frozen steps are one incident: the second worst window is the slow step's.
        let steps = run_with(TraceWindow::Worst { k: 2, around: 2 }, 200, 40, 100, 48);
        assert_eq!(
            steps.keys().copied().collect::<Vec<_>>(),
            vec![38, 39, 40, 41, 42, 98, 99, 100, 101, 102]
        );
        // The windows wait for a settled latency, and let go of the steps after it.
        let range = run_with(TraceWindow::Range { from: 1.9, to: 2.1 }, 200, 40, 100, 48);
        assert_eq!(range[&100].span_ns(), 48 * 20 * MS + MS);
    }

    #[test]
    fn the_trace_file_has_a_track_per_process_and_the_slow_compute_on_its_agent() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Timeline::new(TraceWindow::All, 0.02);
        for k in 0..5u64 {
            let published = 1_000 * MS + k * 20 * MS;
            let c = if k == 3 { 30 } else { 1 };
            t.step(TimelineStep {
                step: k,
                published_ns: published,
                expected: 2,
                answers: vec![answer(0, k, published, 1), answer(1, k, published, c)],
                settled: vec![(k, (c + 1) * MS)],
            });
        }
        t.write(dir.path(), 99).unwrap();
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("trace.json")).unwrap())
                .unwrap();
        let events = v["traceEvents"].as_array().unwrap();
        let named = |n: &str| events.iter().filter(|e| e["name"] == n).count();
        assert_eq!(named("process_name"), 4, "clock, machine, 2 agents");
        assert_eq!(named("compute"), 10);
        let slow = events
            .iter()
            .find(|e| e["name"] == "compute" && e["pid"] == 1001 && e["args"]["step"] == 3)
            .unwrap();
        assert_eq!(slow["dur"].as_f64().unwrap(), 30_000.0);
    }
}
