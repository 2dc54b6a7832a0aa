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
