//! Why a deadline was missed, with real processes: the agents' own timing, misses.csv
//! with a cause per miss, the auto-analysis in the summary, the timeline trace and the
//! latency-over-time figure.

use crate::common::*;

/// (agent, cause) of each late state of misses.csv.
fn late_states(dir: &std::path::Path) -> Vec<(u64, String)> {
    let text = std::fs::read_to_string(dir.join("misses.csv")).expect("misses.csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("kind,step,t,agent,late_ms,cause,wake_ms,compute_ms,send_ms,collect_ms,cpu,stall_ms")
    );
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == "state")
        .map(|f| (f[3].parse().unwrap(), f[5].to_string()))
        .collect()
}

#[test]
fn a_slow_and_a_frozen_agent_stand_out_and_their_misses_carry_their_causes() {
    let tmp = tempdir();
    let name = unique("why");
    let dir = out(&tmp, &name);
    // Agent 4 computes 30 ms more from 1 s for 1 s; agent 2 is frozen at 2.5 s for
    // 0.6 s. The trace keeps 1.0 s to 1.3 s of the slow window.
    let o = run(&[
        "run",
        "perturbed-fda",
        "--duration",
        "4",
        "--slow",
        "4@1s:1s:30",
        "--freeze",
        "2@2.5s:0.6s",
        "--trace",
        "1s..1.3s",
        "--quiet",
        "--run",
        &name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let s = summary(&dir);
    // The worst agents: by misses, and by their own response p99.
    let worst = &s["latency"]["worst_agents"];
    let ids = |key: &str, k: usize| -> Vec<u64> {
        worst[key].as_array().unwrap()[..k]
            .iter()
            .map(|a| a["agent"].as_u64().unwrap())
            .collect()
    };
    let mut top = ids("by_misses", 2);
    top.sort();
    assert_eq!(top, [2, 4], "{worst}");
    let mut top = ids("by_p99", 2);
    top.sort();
    assert_eq!(top, [2, 4], "{worst}");
    let median = worst["median_response_p99_us"].as_f64().unwrap();
    for a in worst["by_p99"].as_array().unwrap()[..2].iter() {
        let p99 = a["response_p99_us"].as_f64().unwrap();
        assert!(
            p99 > 10.0 * median,
            "agent {a}: its own p99 against the median {median}"
        );
    }
    // Each miss has a cause: the slow agent's its compute, the frozen one's the freeze.
    let late = late_states(&dir);
    for (agent, cause, at_least) in [(4, "compute_overrun", 40), (2, "frozen", 25)] {
        let all: Vec<&String> = late
            .iter()
            .filter(|(a, _)| *a == agent)
            .map(|(_, c)| c)
            .collect();
        let hit = all.iter().filter(|c| **c == cause).count();
        assert!(
            hit >= at_least && hit * 10 >= all.len() * 9,
            "agent {agent}: {all:?}"
        );
    }
    let analysis = &s["misses"];
    assert_eq!(
        analysis["states_by_cause"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum::<u64>(),
        s["latency"]["deadline_misses"].as_u64().unwrap(),
        "one record per late state"
    );
    assert!(analysis["worst"]["kind"] == "step", "{analysis}");
    let printed = stdout(&o);
    assert!(printed.contains("  misses        "), "{printed}");
    assert!(printed.contains("  worst agents  by misses: "), "{printed}");
    // The trace: the slow compute on agent 4's track, 30 ms or more.
    let trace = json(&dir.join("trace.json"));
    let events = trace["traceEvents"].as_array().unwrap();
    let track = trace_track(events, "agent 4 ");
    let slow: Vec<f64> = events
        .iter()
        .filter(|e| e["name"] == "compute" && e["pid"] == track)
        .map(|e| e["dur"].as_f64().unwrap())
        .collect();
    assert!(
        !slow.is_empty() && slow.iter().all(|d| *d >= 30_000.0),
        "{slow:?}"
    );
    let fault = events
        .iter()
        .find(|e| e["name"] == "slow")
        .expect("the slow window");
    assert_eq!(fault["pid"], track);
    assert_eq!(
        fault["dur"].as_f64(),
        Some(1e6),
        "the slow window: 1 s, in µs"
    );
    assert!(events.iter().any(|e| e["name"] == "late state"
        && e["pid"] == track
        && e["args"]["cause"] == "compute_overrun"));
    assert!(dir.join("latency-time.svg").exists());
}

/// A complete event of trace.json: start, end (µs) and what it is.
type Span = (f64, f64, String);

/// Complete events on one thread of trace.json that overlap without nesting (Perfetto
/// drops them): (thread, one span, the other).
fn unnested(events: &[serde_json::Value]) -> Vec<String> {
    use std::collections::BTreeMap;
    let mut by_thread: BTreeMap<(u64, u64), Vec<Span>> = BTreeMap::new();
    for e in events.iter().filter(|e| e["ph"] == "X") {
        let ts = e["ts"].as_f64().unwrap();
        let end = ts + e["dur"].as_f64().unwrap();
        let thread = (e["pid"].as_u64().unwrap(), e["tid"].as_u64().unwrap());
        let name = format!("{} {}", e["name"], e["args"]["step"]);
        by_thread.entry(thread).or_default().push((ts, end, name));
    }
    let mut bad = Vec::new();
    // 1 ns of slack: ts and dur are µs with three decimals.
    let eps = 1e-3;
    for (thread, mut spans) in by_thread {
        spans.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
        let mut open: Vec<Span> = Vec::new();
        for s in spans {
            while open.last().is_some_and(|o| o.1 <= s.0 + eps) {
                open.pop();
            }
            if let Some(o) = open.last() {
                if s.1 > o.1 + eps {
                    bad.push(format!("{thread:?}: {o:?} and {s:?}"));
                }
            }
            open.push(s);
        }
    }
    bad
}

#[test]
fn the_stage_table_the_trace_and_the_figure_agree_on_a_frozen_agent() {
    let tmp = tempdir();
    let name = unique("omit");
    let dir = out(&tmp, &name);
    // Agent 3 computes 30 ms more from 1 s for 0.5 s; agent 7 is frozen at 2 s for
    // 0.8 s, 40 ticks it sleeps through.
    let o = run(&[
        "run",
        "perturbed-fda",
        "--duration",
        "4",
        "--slow",
        "3@1s:0.5s:30",
        "--freeze",
        "7@2s:0.8s",
        "--trace",
        "worst",
        "--quiet",
        "--run",
        &name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let s = summary(&dir);
    let stages = &s["latency"]["stages"];
    // Every tick owed counts once in each agent stage: the ticks slept through too.
    let ticks = stages["step"]["count"].as_u64().unwrap();
    for stage in ["wake", "compute", "send", "collect", "response"] {
        assert_eq!(
            stages[stage]["count"].as_u64().unwrap(),
            ticks * 10,
            "{stage}: {stages}"
        );
    }
    // The combined response max is the frozen agent's own (3 against 2 digits).
    let agents = std::fs::read_to_string(dir.join("latency/agents.csv")).unwrap();
    let own_max: f64 = agents
        .lines()
        .find(|l| l.starts_with("7,"))
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .unwrap();
    let max = stages["response"]["max_us"].as_f64().unwrap();
    assert!(own_max > 700_000.0, "agent 7's own max {own_max} µs");
    assert!(
        (max - own_max).abs() < own_max * 0.01,
        "{max} against {own_max}"
    );
    // The trace: every complete event nests on its thread, the worst step is in it,
    // drawn as long as the clock measured it.
    let trace = json(&dir.join("trace.json"));
    let events = trace["traceEvents"].as_array().unwrap();
    let bad = unnested(events);
    assert!(
        bad.is_empty(),
        "{} unnested: {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    let worst = &s["misses"]["worst"];
    assert_eq!(worst["agent"], 7, "{worst}");
    let budget_us = s["latency"]["budget_us"].as_f64().unwrap();
    let late_us = worst["late_ns"].as_f64().unwrap() / 1e3;
    let span = events
        .iter()
        .find(|e| e["cat"] == "step" && e["args"]["step"] == worst["step"])
        .unwrap_or_else(|| panic!("the worst step {} is not in the trace", worst["step"]));
    let dur = span["dur"].as_f64().unwrap();
    assert!(
        (dur - (late_us + budget_us)).abs() < 1.0,
        "step span {dur} µs against {late_us} µs over a {budget_us} µs budget"
    );
    // The slow agent's next wake overlaps its compute: it went to a lane of its own.
    assert!(
        events.iter().any(|e| e["name"] == "thread_name"
            && e["args"]["name"]
                .as_str()
                .is_some_and(|n| n.starts_with("overlapping"))),
        "no lane"
    );
    // metrics.csv says how many agents each row is of: the rows lost to the freeze
    // (and to any late state) are the agents missing from it.
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let missing: u64 = metrics
        .lines()
        .skip(1)
        .map(|l| 10 - l.rsplit(',').next().unwrap().parse::<u64>().unwrap())
        .sum();
    assert!(missing > 0, "the freeze lost rows");
    assert_eq!(missing, s["faults"]["rows_lost"].as_u64().unwrap());
    // latency-time.svg names both faults over their windows.
    let svg = std::fs::read_to_string(dir.join("latency-time.svg")).unwrap();
    for label in ["agent 3 slow +30 ms", "agent 7 frozen"] {
        assert!(svg.contains(label), "latency-time.svg lacks {label}");
    }
}

#[test]
fn a_clean_realtime_run_has_an_empty_misses_file_and_bad_windows_are_refused() {
    let tmp = tempdir();
    let (o, dir, name) = run_to_end(
        &tmp,
        "clean",
        &["nominal-fda", "--duration", "1", "--agents", "4"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(leftovers(&name).is_empty());
    let s = summary(&dir);
    let misses = s["latency"]["deadline_misses"].as_u64().unwrap();
    assert_eq!(late_states(&dir).len() as u64, misses);
    assert!(!dir.join("trace.json").exists(), "only with --trace");
    // The probe runs by default where SCHED_FIFO 99 is allowed; it says what it saw.
    if let Some(p) = s["probe"].as_object() {
        assert!(p["wakeups"].as_u64().unwrap() > 100, "{p:?}");
    }
    for (args, says) in [
        (&["--trace", "worst:0"][..], "--trace"),
        (&["--trace", "3s..1s"][..], "expected all, worst"),
        (
            &["--mode", "fast", "--probe", "on"][..],
            "--probe = on: only a realtime run",
        ),
    ] {
        let mut a = vec!["run", "nominal-fda", "--quiet"];
        a.extend(args);
        let o = run(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let first = stderr(&o).lines().next().unwrap_or_default().to_string();
        assert!(first.contains(says), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn break_on_stops_the_run_at_the_bad_step_and_keeps_its_files_and_trace() {
    let tmp = tempdir();
    // Agent 3 is frozen at 1 s for 0.5 s: step 50 waits, and the rule breaks 100 ms on.
    let (o, dir, name) = run_to_end(
        &tmp,
        "break",
        &[
            "perturbed-fda",
            "--duration",
            "10",
            "--freeze",
            "3@1s:0.5s",
            "--break-on",
            "step > 100ms",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let e = stderr(&o);
    assert!(
        e.contains("break on `step > 100ms`: step 50 still waited for a state"),
        "{e}"
    );
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    assert_eq!(s["broke"]["step"], 50, "{}", s["broke"]);
    assert!(s["last_step"].as_u64().unwrap() < 60, "{}", s["last_step"]);
    assert!(events(&dir)
        .iter()
        .any(|e| e["event"] == "break" && e["step"] == 50));
    // The trace was kept without --trace, with the step that broke the rule in it, at
    // least as long as the rule.
    let trace = json(&dir.join("trace.json"));
    let step = trace["traceEvents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["cat"] == "step" && e["args"]["step"] == 50)
        .cloned()
        .expect("step 50 in trace.json");
    assert!(step["dur"].as_f64().unwrap() >= 100_000.0, "{step}");
    // A bad rule: one line, exit 2, before anything starts.
    for bad in ["step>100ms", "step > 100", "misses > -1"] {
        let o = run(&[
            "run",
            "--break-on",
            bad,
            "--out",
            out(&tmp, "x").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        // clap's first line names the flag and the form; then its usage hint.
        let first = stderr(&o).lines().next().unwrap_or_default().to_string();
        assert!(
            first.contains("--break-on") && first.contains(bad),
            "{first}"
        );
    }
    assert!(!out(&tmp, "x").exists());
}

#[test]
fn run_fail_if_gates_the_run_on_its_own_figures() {
    let tmp = tempdir();
    // A bound every run holds, and one every run breaks (a step p50 over 1 µs).
    let (o, dir, name) = run_to_end(
        &tmp,
        "gate",
        &[
            "nominal-fda",
            "--duration",
            "1",
            "--fail-if",
            "misses > 100000",
            "--fail-if",
            "step.p50 > 1",
            "--check-replay",
            "off",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let e = stderr(&o);
    assert!(
        e.contains("the run fails `step.p50 > 1`: step.p50 = "),
        "{e}"
    );
    assert!(!e.contains("misses > 100000"), "{e}");
    assert!(dir.join("summary.json").exists(), "the files are kept");
    let (o, _, _) = run_to_end(
        &tmp,
        "gate",
        &[
            "nominal-fda",
            "--duration",
            "1",
            "--fail-if",
            "misses.not_machine > 100000",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("gate passed: the run fails none of `misses.not_machine > 100000`"),
        "{}",
        stdout(&o)
    );
    // A ratio has no reference here: refused in one line that says where it works.
    let o = run(&["run", "--fail-if", "step.p99 > 1.1x"]);
    assert_eq!(o.status.code(), Some(2));
    let first = stderr(&o).lines().next().unwrap_or_default().to_string();
    assert!(
        first.contains("a ratio needs a reference run: gate it with `swarmrt compare"),
        "{first}"
    );
}
