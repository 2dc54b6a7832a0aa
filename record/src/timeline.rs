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
//! neighbours. For the worst steps it keeps the last few steps in a ring and copies a
//! step's neighbourhood out when that step ranks among the worst so far: memory stays
//! K windows, whatever the run's length.

use std::collections::{BTreeMap, VecDeque};
use std::io::{self, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use swarmrt_protocol::Answer;

use crate::event::EventRecord;
use crate::misses::{Miss, MissKind};

/// Which steps a trace keeps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TraceWindow {
    /// Every step (short runs).
    All,
    /// The steps whose tick time is in `from..=to` (s).
    Range { from: f64, to: f64 },
    /// The `k` steps with the longest latency, each with `around` steps either side.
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

/// One step as the trace keeps it.
#[derive(Clone, Debug, Default)]
struct Step {
    published_ns: u64,
    /// The agents the tick went to.
    expected: u32,
    /// The answers to this tick, wherever they came in.
    answers: Vec<Answer>,
    /// Tick published → the last answer in (ns).
    latency_ns: u64,
}

impl Step {
    /// Its latency as far as known at `now`: a tick still owed answers took at least
    /// until now (a frozen agent's tick is among the worst though its answer never
    /// came in the ring's time).
    fn latency_at(&self, now: u64) -> u64 {
        if self.answers.len() < self.expected as usize {
            self.latency_ns.max(now.saturating_sub(self.published_ns))
        } else {
            self.latency_ns
        }
    }

    fn add(&mut self, a: Answer) {
        self.latency_ns = self
            .latency_ns
            .max(a.collected_ns.saturating_sub(self.published_ns));
        self.answers.push(a);
    }
}

/// One of the worst steps so far, and the steps around it.
struct Chosen {
    latency: u64,
    centre: u64,
    window: Vec<(u64, Step)>,
}

/// Builds a run's trace as its steps come (on the recorder thread).
pub struct Timeline {
    window: TraceWindow,
    dt: f64,
    /// Steps kept for the trace.
    kept: BTreeMap<u64, Step>,
    /// The newest steps, for a late answer and for the worst steps' neighbours.
    ring: VecDeque<(u64, Step)>,
    /// Worst mode: the steps chosen so far, with their neighbourhoods.
    chosen: Vec<Chosen>,
    events: Vec<EventRecord>,
    misses: Vec<Miss>,
    stalls: Vec<(u64, u64)>,
    /// The first tick of the run: time zero of the trace.
    origin_ns: Option<u64>,
}

impl Timeline {
    pub fn new(window: TraceWindow, dt: f64) -> Self {
        Timeline {
            window,
            dt,
            kept: BTreeMap::new(),
            ring: VecDeque::new(),
            chosen: Vec::new(),
            events: Vec::new(),
            misses: Vec::new(),
            stalls: Vec::new(),
            origin_ns: None,
        }
    }

    fn ring_len(&self) -> usize {
        match self.window {
            // Late answers come within a few steps; neighbours on both sides.
            TraceWindow::Worst { around, .. } => 2 * around as usize + 4,
            _ => 4,
        }
    }

    /// Tick `step` went out at `published_ns` to `expected` agents; `answers` came in
    /// its gather.
    pub fn step(&mut self, step: u64, published_ns: u64, expected: u32, answers: Vec<Answer>) {
        self.origin_ns.get_or_insert(published_ns);
        self.ring.push_back((
            step,
            Step {
                published_ns,
                expected,
                ..Step::default()
            },
        ));
        for a in answers {
            if let Some((_, s)) = self.ring.iter_mut().rev().find(|(k, _)| *k == a.tick) {
                s.add(a);
            }
        }
        if let TraceWindow::Worst { around, .. } = self.window {
            self.rank_centre(around);
        }
        while self.ring.len() > self.ring_len() {
            if let Some((k, s)) = self.ring.pop_front() {
                self.retire(k, s);
            }
        }
    }

    /// Worst mode: the step `around` steps back now has all its neighbours in the ring.
    fn rank_centre(&mut self, around: u64) {
        let TraceWindow::Worst { k, .. } = self.window else {
            return;
        };
        let Some((newest, now)) = self.ring.back().map(|(k, s)| (*k, s.published_ns)) else {
            return;
        };
        let Some(centre) = newest.checked_sub(around + 1) else {
            return;
        };
        let Some(latency) = self
            .ring
            .iter()
            .find(|(s, _)| *s == centre)
            .map(|(_, s)| s.latency_at(now))
        else {
            return;
        };
        if !self.ranks(latency, k) {
            return;
        }
        let lo = centre.saturating_sub(around);
        let hi = centre + around;
        let window: Vec<(u64, Step)> = self
            .ring
            .iter()
            .filter(|(s, _)| (lo..=hi).contains(s))
            .cloned()
            .collect();
        self.choose(latency, centre, window, k);
    }

    /// Whether a step of `latency` ranks among the `k` worst so far.
    fn ranks(&self, latency: u64, k: usize) -> bool {
        let weakest = self.chosen.iter().map(|c| c.latency).min().unwrap_or(0);
        self.chosen.len() < k || latency > weakest
    }

    /// Keeps `window` around `centre`, and lets go of the weakest beyond `k`.
    fn choose(&mut self, latency: u64, centre: u64, window: Vec<(u64, Step)>, k: usize) {
        self.chosen.push(Chosen {
            latency,
            centre,
            window,
        });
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

    /// A step leaves the ring: kept if the window wants it.
    fn retire(&mut self, k: u64, s: Step) {
        let t = k as f64 * self.dt;
        let keep = match self.window {
            TraceWindow::All => true,
            TraceWindow::Range { from, to } => (from..=to).contains(&t),
            TraceWindow::Worst { .. } => false,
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

    /// The machine stood still from `start` to `end` (the probe).
    pub fn stall(&mut self, start: u64, end: u64) {
        self.stalls.push((start, end));
    }

    /// The steps the trace keeps, once the run is over.
    fn finish_steps(&mut self) -> BTreeMap<u64, Step> {
        while let Some((k, s)) = self.ring.pop_front() {
            // The last steps never had all their neighbours: ranked as they are.
            if let TraceWindow::Worst { k: want, .. } = self.window {
                if self.ranks(s.latency_ns, want) {
                    self.choose(s.latency_ns, k, vec![(k, s.clone())], want);
                }
            }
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

    /// Writes `trace.json` into `dir`; `clock_pid` names the clock's track.
    pub fn write(mut self, dir: &Path, clock_pid: u32) -> io::Result<()> {
        let steps = self.finish_steps();
        let origin = self.origin_ns.unwrap_or(0);
        let us = |ns: u64| ns.saturating_sub(origin) as f64 / 1e3;
        let mut out: Vec<Value> = Vec::new();
        let track = |name: String, pid: u64, order: u64| {
            [
                json!({"ph":"M","name":"process_name","pid":pid,"tid":pid,"args":{"name":name}}),
                json!({"ph":"M","name":"process_sort_index","pid":pid,"tid":pid,"args":{"sort_index":order}}),
            ]
        };
        const CLOCK: u64 = 1;
        const MACHINE: u64 = 2;
        const BRIDGES: u64 = 3;
        let agent_track = |j: u64| 1000 + j;
        out.extend(track(format!("clock (pid {clock_pid})"), CLOCK, 0));
        out.extend(track("machine (probe)".into(), MACHINE, 1));
        let remote = steps
            .values()
            .flat_map(|s| &s.answers)
            .any(|a| a.net_tick_ns != 0 || a.net_state_ns != 0);
        if remote {
            out.extend(track("bridges (network between hosts)".into(), BRIDGES, 2));
        }
        // Each agent's processes, in order (a respawned agent has several).
        let mut agents: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for a in steps.values().flat_map(|s| &s.answers) {
            let pids = agents.entry(a.agent).or_default();
            if !pids.contains(&a.pid) {
                pids.push(a.pid);
            }
        }
        for (&j, pids) in &agents {
            let pids: Vec<String> = pids.iter().map(u32::to_string).collect();
            out.extend(track(
                format!("agent {j} (pid {})", pids.join(", ")),
                agent_track(u64::from(j)),
                10 + u64::from(j),
            ));
        }
        let (Some(first), Some(last)) = (steps.values().next(), steps.values().next_back()) else {
            return write_json(dir, &out);
        };
        let from = first.published_ns;
        let to = last.published_ns + (self.dt * 1e9) as u64 + last.latency_ns;
        for (k, s) in &steps {
            out.push(
                json!({"ph":"X","name":format!("step {k}"),"cat":"step","pid":CLOCK,"tid":CLOCK,
                "ts":us(s.published_ns),"dur":s.latency_ns as f64/1e3,
                "args":{"step":k,"latency_ms":s.latency_ns as f64/1e6}}),
            );
            for a in &s.answers {
                let pid = agent_track(u64::from(a.agent));
                let published = s.published_ns + u64::from(a.net_tick_ns);
                let args = json!({"step":k,"cpu":a.cpu.checked_sub(1)});
                for (name, from, to) in [
                    ("wake", published, a.woke_ns),
                    ("compute", a.woke_ns, a.computed_ns),
                    ("send", a.computed_ns, a.sent_ns),
                ] {
                    out.push(
                        json!({"ph":"X","name":name,"cat":"agent","pid":pid,"tid":pid,
                        "ts":us(from),"dur":to.saturating_sub(from) as f64/1e3,"args":args}),
                    );
                }
                // Another host's answer: its tick's and its state's way over the network,
                // as its bridges measured them (bridge in → bridge out).
                if a.net_tick_ns != 0 || a.net_state_ns != 0 {
                    let args = json!({"step":k,"agent":a.agent});
                    for (name, from, ns) in [
                        ("tick out", s.published_ns, a.net_tick_ns),
                        ("state back", a.sent_ns, a.net_state_ns),
                    ] {
                        out.push(
                            json!({"ph":"X","name":name,"cat":"network","pid":BRIDGES,"tid":BRIDGES,
                            "ts":us(from),"dur":f64::from(ns)/1e3,"args":args}),
                        );
                    }
                }
            }
        }
        let inside = |ns: u64| (from..=to).contains(&ns);
        // Deadline misses are drawn from their records, which carry the cause.
        for e in &self.events {
            if matches!(e.event, crate::event::Event::DeadlineMiss { .. }) {
                continue;
            }
            let v = serde_json::to_value(e).unwrap_or(Value::Null);
            let name = v["event"].as_str().unwrap_or("event").to_string();
            let pid = v["agent"].as_u64().map_or(CLOCK, agent_track);
            let span_ms = match name.as_str() {
                "freeze" => v["duration_ms"].as_f64(),
                "slow" => v["steps"].as_f64().map(|n| n * self.dt * 1e3),
                _ => None,
            };
            // A fault's span is drawn if it overlaps the window, an instant if inside.
            let end = e.wall_ns + (span_ms.unwrap_or(0.0) * 1e6) as u64;
            if end < from || e.wall_ns > to {
                continue;
            }
            match span_ms {
                Some(ms) => out.push(
                    json!({"ph":"X","name":name,"cat":"fault","pid":pid,"tid":pid,
                    "ts":us(e.wall_ns),"dur":ms*1e3,"args":v}),
                ),
                None => out.push(
                    json!({"ph":"i","s":"p","name":name,"cat":"event","pid":pid,"tid":pid,
                    "ts":us(e.wall_ns),"args":v}),
                ),
            }
        }
        for m in &self.misses {
            let Some(s) = steps.get(&m.step) else {
                continue;
            };
            let (name, pid) = match m.kind {
                MissKind::State => ("late state", agent_track(m.agent as u64)),
                MissKind::Step => ("step over budget", CLOCK),
            };
            let at = s.published_ns + (self.dt * 1e9) as u64;
            out.push(
                json!({"ph":"i","s":"p","name":name,"cat":"miss","pid":pid,"tid":pid,
                "ts":us(at),"args":{"step":m.step,"agent":m.agent,"cause":m.cause.name(),
                "late_ms":m.late_ns as f64/1e6}}),
            );
        }
        for &(a, b) in self.stalls.iter().filter(|(a, b)| inside(*a) || inside(*b)) {
            out.push(
                json!({"ph":"X","name":"machine stall","cat":"machine","pid":MACHINE,"tid":MACHINE,
                "ts":us(a),"dur":b.saturating_sub(a) as f64/1e3}),
            );
        }
        write_json(dir, &out)
    }
}

fn write_json(dir: &Path, events: &[Value]) -> io::Result<()> {
    let path = dir.join("trace.json");
    let named = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let mut f = io::BufWriter::new(crate::safe::create(&path)?);
    let doc = json!({"displayTimeUnit":"ms","traceEvents":events});
    serde_json::to_writer(&mut f, &doc).map_err(|e| named(io::Error::other(e)))?;
    f.flush().map_err(named)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn run(window: TraceWindow, steps: u64, slow_at: u64, frozen_at: u64) -> BTreeMap<u64, Step> {
        let mut t = Timeline::new(window, 0.02);
        for k in 0..steps {
            let published = 1_000 * MS + k * 20 * MS;
            let c = if k == slow_at { 30 } else { 1 };
            let answers = if k == frozen_at {
                vec![answer(0, k, published, 1)]
            } else {
                vec![answer(0, k, published, 1), answer(1, k, published, c)]
            };
            t.step(k, published, 2, answers);
        }
        t.finish_steps()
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
        assert!(steps[&40].latency_ns > 30 * MS);
        // A tick that never got its answer outranks a slow one.
        let steps = run(TraceWindow::Worst { k: 1, around: 2 }, 100, 40, 70);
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
    fn the_trace_file_has_a_track_per_process_and_the_slow_compute_on_its_agent() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Timeline::new(TraceWindow::All, 0.02);
        for k in 0..5u64 {
            let published = 1_000 * MS + k * 20 * MS;
            let c = if k == 3 { 30 } else { 1 };
            t.step(
                k,
                published,
                2,
                vec![answer(0, k, published, 1), answer(1, k, published, c)],
            );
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
