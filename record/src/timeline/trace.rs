//! Writes a [`Timeline`] as trace.json (Chrome's JSON trace-event format).
//!
//! Perfetto drops complete events (`"ph":"X"`) that overlap on one thread without
//! nesting. Such overlaps are real here: a step longer than dt overlaps the next one on
//! the clock's track, and a slow agent's next tick is out (its wake begins) while it
//! still computes. So every span is built in integer nanoseconds first, and [`nest`]
//! moves a span that would overlap another on its thread to the first further thread
//! ("lane") of the same track where it nests: nothing is dropped, and what overlapped
//! is plain to see. Fault windows (slow, freeze) get a thread of their own.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{self, Write};
use std::path::Path;

use serde_json::{json, Value};

use super::Timeline;
use crate::event::Event;
use crate::misses::MissKind;

const CLOCK: u64 = 1;
const MACHINE: u64 = 2;
const BRIDGES: u64 = 3;
/// A track's fault thread is its process id plus this; lane l of a thread adds l times
/// [`LANE`]. Track ids stay far below both.
const FAULTS: u64 = 500_000;
const LANE: u64 = 1_000_000;

fn agent_track(j: u64) -> u64 {
    1000 + j
}

/// One complete event, in ns of CLOCK_MONOTONIC.
struct Span {
    pid: u64,
    tid: u64,
    name: String,
    cat: &'static str,
    from_ns: u64,
    to_ns: u64,
    args: Value,
}

impl Span {
    fn on(pid: u64, name: &str, cat: &'static str, from_ns: u64, to_ns: u64, args: Value) -> Self {
        Span {
            pid,
            tid: pid,
            name: name.to_string(),
            cat,
            from_ns,
            to_ns: to_ns.max(from_ns),
            args,
        }
    }
}

/// Gives each span a thread of its track on which it nests: the span's own thread if
/// it fits there, else the first lane where it does. Returns the lanes opened, as
/// (pid, tid of the lane, tid it came from, lane number).
fn nest(spans: &mut [Span]) -> BTreeSet<(u64, u64, u64, u64)> {
    let mut by_thread: BTreeMap<(u64, u64), Vec<usize>> = BTreeMap::new();
    for (i, s) in spans.iter().enumerate() {
        by_thread.entry((s.pid, s.tid)).or_default().push(i);
    }
    let mut opened = BTreeSet::new();
    for ((pid, tid), mut idx) in by_thread {
        // A parent before what it holds: by start, the longer first.
        idx.sort_by_key(|&i| (spans[i].from_ns, std::cmp::Reverse(spans[i].to_ns)));
        // Per lane, the ends of the spans still open there, innermost last.
        let mut lanes: Vec<Vec<u64>> = Vec::new();
        for i in idx {
            let (from, to) = (spans[i].from_ns, spans[i].to_ns);
            let mut chosen = None;
            for (l, open) in lanes.iter_mut().enumerate() {
                while open.last().is_some_and(|&end| end <= from) {
                    open.pop();
                }
                if open.last().is_none_or(|&end| to <= end) {
                    chosen = Some(l);
                    break;
                }
            }
            let l = chosen.unwrap_or_else(|| {
                lanes.push(Vec::new());
                lanes.len() - 1
            });
            lanes[l].push(to);
            if l > 0 {
                spans[i].tid = tid + l as u64 * LANE;
                opened.insert((pid, spans[i].tid, tid, l as u64));
            }
        }
    }
    opened
}

fn track(name: String, pid: u64, order: u64) -> [Value; 2] {
    [
        json!({"ph":"M","name":"process_name","pid":pid,"tid":pid,"args":{"name":name}}),
        json!({"ph":"M","name":"process_sort_index","pid":pid,"tid":pid,"args":{"sort_index":order}}),
    ]
}

fn thread(pid: u64, tid: u64, name: String) -> Value {
    json!({"ph":"M","name":"thread_name","pid":pid,"tid":tid,"args":{"name":name}})
}

type Steps = BTreeMap<u64, super::Step>;

/// The tracks: the clock, the machine, the bridges when a host is remote, and each
/// agent with its processes (a respawned agent has several).
fn tracks(steps: &Steps, clock_pid: u32) -> Vec<Value> {
    let mut out = Vec::new();
    out.extend(track(format!("clock (pid {clock_pid})"), CLOCK, 0));
    out.push(thread(CLOCK, CLOCK, "steps".into()));
    out.extend(track("machine (probe)".into(), MACHINE, 1));
    let remote = steps
        .values()
        .flat_map(|s| &s.answers)
        .any(|a| a.net_tick_ns != 0 || a.net_state_ns != 0);
    if remote {
        out.extend(track("bridges (network between hosts)".into(), BRIDGES, 2));
    }
    let mut agents: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for a in steps.values().flat_map(|s| &s.answers) {
        let pids = agents.entry(a.agent).or_default();
        if !pids.contains(&a.pid) {
            pids.push(a.pid);
        }
    }
    for (&j, pids) in &agents {
        let pids: Vec<String> = pids.iter().map(u32::to_string).collect();
        let pid = agent_track(u64::from(j));
        out.extend(track(
            format!("agent {j} (pid {})", pids.join(", ")),
            pid,
            10 + u64::from(j),
        ));
        out.push(thread(pid, pid, "answers".into()));
    }
    out
}

/// Each step's span on the clock's track, and each answer's wake, compute and send on
/// its agent's (with an answer from another host, its network legs on the bridges').
fn step_spans(steps: &Steps) -> Vec<Span> {
    let mut spans = Vec::new();
    for (k, s) in steps {
        let latency = s.span_ns();
        let args = if s.unfinished {
            json!({"step":k,"latency_ms":latency as f64/1e6,
                "unfinished":"still owed a state when the run ended: at least this long"})
        } else {
            json!({"step":k,"latency_ms":latency as f64/1e6})
        };
        let (from, to) = (s.published_ns, s.published_ns + latency);
        spans.push(Span::on(
            CLOCK,
            &format!("step {k}"),
            "step",
            from,
            to,
            args,
        ));
        for a in &s.answers {
            let pid = agent_track(u64::from(a.agent));
            let published = s.published_ns + u64::from(a.net_tick_ns);
            let args = json!({"step":k,"cpu":a.cpu.checked_sub(1)});
            for (name, from, to) in [
                ("wake", published, a.woke_ns),
                ("compute", a.woke_ns, a.computed_ns),
                ("send", a.computed_ns, a.sent_ns),
            ] {
                spans.push(Span::on(pid, name, "agent", from, to, args.clone()));
            }
            // Another host's answer: its tick's and its state's way over the network,
            // as its bridges measured them (bridge in → bridge out).
            if a.net_tick_ns != 0 || a.net_state_ns != 0 {
                let args = json!({"step":k,"agent":a.agent});
                for (name, from, ns) in [
                    ("tick out", s.published_ns, a.net_tick_ns),
                    ("state back", a.sent_ns, a.net_state_ns),
                ] {
                    let to = from + u64::from(ns);
                    spans.push(Span::on(BRIDGES, name, "network", from, to, args.clone()));
                }
            }
        }
    }
    spans
}

impl Timeline {
    /// Writes `trace.json` into `dir`; `clock_pid` names the clock's track.
    pub fn write(mut self, dir: &Path, clock_pid: u32) -> io::Result<()> {
        let steps = self.finish_steps();
        let origin = self.origin_ns.unwrap_or(0);
        let us = |ns: u64| ns.saturating_sub(origin) as f64 / 1e3;
        let mut out = tracks(&steps, clock_pid);
        let (Some(first), Some(last)) = (steps.values().next(), steps.values().next_back()) else {
            return write_json(dir, &out);
        };
        let window = (
            first.published_ns,
            last.published_ns + (self.dt * 1e9) as u64 + last.span_ns(),
        );
        let mut spans = step_spans(&steps);
        out.extend(self.events_in(window, &us, &mut spans));
        out.extend(self.misses_of(&steps, &us));
        let inside = |ns: u64| (window.0..=window.1).contains(&ns);
        for &(a, b) in self.stalls.iter().filter(|(a, b)| inside(*a) || inside(*b)) {
            spans.push(Span::on(
                MACHINE,
                "machine stall",
                "machine",
                a,
                b,
                Value::Null,
            ));
        }
        let fault_threads: BTreeSet<(u64, u64)> = spans
            .iter()
            .filter(|s| s.cat == "fault")
            .map(|s| (s.pid, s.tid))
            .collect();
        for (pid, tid) in fault_threads {
            out.push(thread(pid, tid, "faults".into()));
        }
        for (pid, tid, of, lane) in nest(&mut spans) {
            let base = if of == pid { "" } else { "faults, " };
            out.push(thread(pid, tid, format!("{base}overlapping (lane {lane})")));
        }
        for s in spans {
            let mut e = json!({"ph":"X","name":s.name,"cat":s.cat,"pid":s.pid,"tid":s.tid,
                "ts":us(s.from_ns),"dur":(s.to_ns - s.from_ns) as f64/1e3});
            if !s.args.is_null() {
                e["args"] = s.args;
            }
            out.push(e);
        }
        write_json(dir, &out)
    }

    /// The events that touch `window` (ns): a fault's window as a span on its agent's
    /// fault thread (into `spans`), anything else as an instant (returned). Deadline
    /// misses are drawn from their records, which carry the cause.
    fn events_in(
        &self,
        window: (u64, u64),
        us: &dyn Fn(u64) -> f64,
        spans: &mut Vec<Span>,
    ) -> Vec<Value> {
        let mut out = Vec::new();
        for e in &self.events {
            if matches!(e.event, Event::DeadlineMiss { .. }) {
                continue;
            }
            let v = serde_json::to_value(e).unwrap_or(Value::Null);
            let name = v["event"].as_str().unwrap_or("event").to_string();
            let pid = v["agent"].as_u64().map_or(CLOCK, agent_track);
            let span_ms = match &e.event {
                Event::Freeze { duration_ms, .. } => Some(*duration_ms),
                Event::Slow { steps, .. } => Some(*steps as f64 * self.dt * 1e3),
                _ => None,
            };
            let end = e.wall_ns + (span_ms.unwrap_or(0.0) * 1e6) as u64;
            if end < window.0 || e.wall_ns > window.1 {
                continue;
            }
            match span_ms {
                Some(_) => {
                    let mut span = Span::on(pid, &name, "fault", e.wall_ns, end, v);
                    span.tid = pid + FAULTS;
                    spans.push(span);
                }
                None => out.push(
                    json!({"ph":"i","s":"p","name":name,"cat":"event","pid":pid,"tid":pid,
                    "ts":us(e.wall_ns),"args":v}),
                ),
            }
        }
        out
    }

    /// An instant per late state (its agent's track) and step over budget (the
    /// clock's) of the kept steps, at the step's deadline, with its cause.
    fn misses_of(&self, steps: &Steps, us: &dyn Fn(u64) -> f64) -> Vec<Value> {
        let mut out = Vec::new();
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
        out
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

    fn span(tid: u64, from_ns: u64, to_ns: u64) -> Span {
        let mut s = Span::on(7, "s", "agent", from_ns, to_ns, Value::Null);
        s.tid = tid;
        s
    }

    #[test]
    fn overlapping_spans_move_to_a_lane_where_they_nest_and_nested_ones_stay() {
        let mut spans = vec![
            span(7, 0, 100),
            span(7, 10, 20),   // inside the first: stays
            span(7, 20, 30),   // adjacent to the one before, inside the first: stays
            span(7, 90, 150),  // overlaps the first without nesting: lane 1
            span(7, 100, 120), // the first is over: back on its thread
            span(7, 95, 140),  // inside the lane-1 span: lane 1
        ];
        let opened = nest(&mut spans);
        let tids: Vec<u64> = spans.iter().map(|s| s.tid).collect();
        assert_eq!(tids, [7, 7, 7, 7 + LANE, 7, 7 + LANE]);
        assert_eq!(
            opened.into_iter().collect::<Vec<_>>(),
            [(7, 7 + LANE, 7, 1)]
        );
    }
}
