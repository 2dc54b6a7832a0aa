//! Timing faults (`--freeze`, `--slow`), the deadline budget, the real-time knobs and the
//! interval logs, with real processes.

use crate::common::*;

/// `run` with `args` into a fresh run directory; returns (dir, output).
fn run_with(
    tmp: &tempfile::TempDir,
    prefix: &str,
    args: &[&str],
) -> (std::path::PathBuf, std::process::Output) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let mut a = vec![
        "run",
        "nominal-fda",
        "--quiet",
        "--no-plots",
        "--run",
        &name,
    ];
    a.extend(["--out", dir.to_str().unwrap()]);
    a.extend(args);
    let o = run(&a);
    assert!(leftovers(&name).is_empty(), "files left by {name}");
    (dir, o)
}

#[test]
fn stalls_and_slow_agents_in_lockstep_equal_simulate() {
    let tmp = tempdir();
    let faults = ["--freeze", "3@1s:0.3s", "--slow", "2@0.5s:1s:3"];
    let sim = simulate_hash(
        &tmp,
        &[&["nominal-fda", "--duration", "2"][..], &faults].concat(),
    );
    let mut a = vec!["--mode", "lockstep", "--duration", "2"];
    a.extend(faults);
    let (dir, o) = run_with(&tmp, "stall", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["trajectory_sha256"], sim.as_str());
    assert_eq!(s["faults"]["frozen"], 1);
    assert_eq!(s["faults"]["slow_steps"], 50);
    let ev = events(&dir);
    let freeze = ev.iter().find(|e| e["event"] == "freeze").expect("freeze");
    assert_eq!(
        (freeze["agent"].as_u64(), freeze["step"].as_u64()),
        (Some(3), Some(50))
    );
    let thaw = ev.iter().find(|e| e["event"] == "thaw").expect("thaw");
    let frozen_ms =
        (thaw["wall_ns"].as_u64().unwrap() - freeze["wall_ns"].as_u64().unwrap()) as f64 / 1e6;
    assert!(
        (290.0..600.0).contains(&frozen_ms),
        "frozen for {frozen_ms} ms"
    );
    let slow = ev.iter().find(|e| e["event"] == "slow").expect("slow");
    assert_eq!(
        (slow["agent"].as_u64(), slow["steps"].as_u64()),
        (Some(2), Some(50))
    );
    // The burnt time is in the compute stage: its p99 is past 3 ms.
    let p99 = s["latency"]["stages"]["compute"]["p99_us"]
        .as_f64()
        .unwrap();
    assert!(p99 >= 3000.0, "compute p99 {p99} µs");
    // The stall cost wall time that lockstep did not rush back.
    assert!(s["realtime_factor"].as_f64().unwrap() < 0.95);
}

/// A frozen agent keeps the ticks of its delay queue borrowed (20 steps of delay here):
/// four frozen at overlapping times must not exhaust the clock's tick pool.
#[test]
fn agents_frozen_at_overlapping_times_keep_their_ticks_and_the_run_goes_on() {
    let tmp = tempdir();
    // Few agents: the other timing tests run beside it and judge realtime deadlines.
    let mut a = vec!["perturbed-fda", "--duration", "3", "--agents", "8"];
    for stall in ["1@0.5s:1s", "3@0.8s:1s", "5@1.1s:1s", "7@1.4s:1s"] {
        a.extend(["--freeze", stall]);
    }
    let (o, dir, name) = run_to_end(&tmp, "frozen4", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(leftovers(&name).is_empty(), "files left by {name}");
    let s = summary(&dir);
    assert_eq!(s["faults"]["frozen"], 4);
    assert_eq!(s["completed"], true);
}

#[test]
fn a_slow_agent_misses_a_budget_shorter_than_dt_in_realtime() {
    let tmp = tempdir();
    let a = [
        "--duration",
        "2",
        "--slow",
        "4@0.5s:0.4s:8",
        "--budget",
        "5",
    ];
    let (dir, o) = run_with(&tmp, "slow", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["realtime"]["budget_ms"], 5.0);
    let misses = s["latency"]["deadline_misses"].as_u64().unwrap();
    // 20 slow steps of at least 8 ms against a 5 ms budget: agent 4 misses each (an
    // agent queued behind it on a busy core may miss too).
    assert!(misses >= 20, "misses {misses}");
    assert!(s["latency"]["steps_over_budget"].as_u64().unwrap() >= 20);
    let by_agent: Vec<u64> = events(&dir)
        .iter()
        .filter(|e| e["event"] == "deadline_miss")
        .map(|e| e["agent"].as_u64().unwrap())
        .collect();
    assert!(
        by_agent.iter().filter(|&&a| a == 4).count() >= 20,
        "{by_agent:?}"
    );
    // A miss of the budget alone changes nothing: with every state in by its next tick
    // the trajectory is lockstep's. (A loaded machine may push a slow state past the
    // next tick; the run says so, and then the trajectory may differ.)
    let stale = s["latency"]["stale_samples"].as_u64().unwrap();
    if stale == 0 {
        let sim = simulate_hash(&tmp, &["nominal-fda", "--duration", "2"]);
        assert_eq!(s["trajectory_sha256"], sim.as_str());
    } else {
        eprintln!("{stale} states missed their next tick: trajectory not compared");
    }
}

#[test]
fn a_budget_over_dt_and_bad_fault_forms_are_refused_in_one_line() {
    let cases: [(&[&str], &str); 4] = [
        (
            &["--budget", "30"],
            "--budget = 30: must be in (0, 20] ms (at most dt)",
        ),
        (&["--freeze", "3@1s"], "expected ID@T:DUR"),
        (
            &["--freeze", "12@1s:1s"],
            "fault[0].agent = 12: must be an agent id in 0..=9",
        ),
        (
            &["--slow", "1@1s:1s:0"],
            "fault[0].extra_ms = 0: must be in (0, 10000] ms",
        ),
    ];
    for (args, want) in cases {
        let mut a = vec!["run", "nominal-fda", "--duration", "1"];
        a.extend(args);
        let o = run(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn rt_settings_are_applied_and_recorded() {
    let tmp = tempdir();
    let a = [
        "--duration",
        "0.5",
        "--priority",
        "10",
        "--agent-priority",
        "5",
        "--affinity",
        "0",
        "--agent-affinity",
        "0-1",
        "--mlockall",
    ];
    let (dir, o) = run_with(&tmp, "rt", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    let rt = &summary(&dir)["realtime"];
    assert_eq!(rt["priority"], 10);
    assert_eq!(rt["agent_priority"], 5);
    assert_eq!(rt["affinity"], "0");
    assert_eq!(rt["agent_affinity"], "0-1");
    assert_eq!(rt["mlockall"], true);
    assert_eq!(rt["budget_ms"], 20.0);
}

#[test]
fn the_settings_reach_the_processes() {
    // A hand-started agent with a priority and an affinity: read them back from /proc.
    let name = unique("rtproc");
    let mut child = swarmrt()
        .args(["agent", "nominal-fda", "--run", &name, "--id", "0"])
        .args(["--priority", "7", "--affinity", "1"])
        .spawn()
        .unwrap();
    let pid = child.id();
    let stat = wait_for(|| {
        let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        let fields: Vec<String> = s
            .rsplit(')')
            .next()?
            .split_whitespace()
            .map(String::from)
            .collect();
        // fields[0] is field 3 (state): rt_priority is field 40, policy 41.
        (fields.len() > 39 && fields[37] == "7").then_some(fields)
    });
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let _ = child.kill();
    let _ = child.wait();
    swarmrt_runtime::transport::finish_run(&name, std::time::Duration::ZERO).unwrap();
    let fields = stat.expect("the agent's priority never showed in /proc");
    assert_eq!(fields[38], "1", "policy SCHED_FIFO");
    assert!(
        status
            .lines()
            .any(|l| l.starts_with("Cpus_allowed_list:") && l.ends_with("\t1")),
        "{status}"
    );
    assert!(leftovers(&name).is_empty());
}

#[test]
fn a_priority_the_machine_refuses_is_one_line_before_anything_starts() {
    // Without CAP_SYS_NICE and with RLIMIT_RTPRIO 0, SCHED_FIFO is refused.
    use std::os::unix::process::CommandExt;
    let tmp = tempdir();
    let dir = out(&tmp, "refused");
    let name = unique("noprio");
    let mut cmd = swarmrt();
    cmd.args([
        "run",
        "nominal-fda",
        "--duration",
        "1",
        "--priority",
        "50",
        "--run",
        &name,
    ])
    .args(["--out", dir.to_str().unwrap()]);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            // CAP_SYS_NICE is capability 23.
            libc::prctl(libc::PR_CAPBSET_DROP, 23, 0, 0, 0);
            let lim = libc::rlimit {
                rlim_cur: 0,
                rlim_max: 0,
            };
            libc::setrlimit(libc::RLIMIT_RTPRIO, &lim);
            Ok(())
        });
    }
    let o = cmd.output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--priority 50: SCHED_FIFO refused"), "{err}");
    assert!(!dir.join("trajectories.csv").exists(), "nothing started");
    assert!(leftovers(&name).is_empty());
}

#[test]
fn every_stage_has_an_interval_log() {
    let tmp = tempdir();
    let (dir, o) = run_with(&tmp, "hlog", &["--duration", "2.5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for stage in LOCAL_STAGES {
        let text = std::fs::read_to_string(dir.join(format!("latency/{stage}.hlog"))).unwrap();
        assert!(text.contains("[Unit = nanoseconds"), "{stage}");
        let intervals = text
            .lines()
            .filter(|l| !l.starts_with('#') && l.contains("HISTF"))
            .count();
        // 2.5 s of run: two whole intervals and the rest.
        assert_eq!(intervals, 3, "{stage}: {text}");
    }
}

/// A realtime freeze longer than the rows' grace leaves the frozen agent in the roster
/// but out of some rows: every such row is counted, reported as one event per run of
/// rows, and printed.
#[test]
fn rows_written_without_a_frozen_agent_are_counted_reported_and_printed() {
    let tmp = tempdir();
    let (dir, o) = run_with(
        &tmp,
        "rowslost",
        &["--duration", "4", "--freeze", "2@1s:1.5s"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    let lost = s["faults"]["rows_lost"].as_u64().unwrap();
    assert!(lost > 0, "a 1.5 s freeze outlasts the 50 steps of grace");
    let gaps: Vec<(u64, u64)> = events(&dir)
        .iter()
        .filter(|e| e["event"] == "rows_lost")
        .map(|e| (e["agent"].as_u64().unwrap(), e["rows"].as_u64().unwrap()))
        .collect();
    assert_eq!(gaps.iter().map(|g| g.1).sum::<u64>(), lost, "{gaps:?}");
    assert!(gaps.iter().all(|g| g.0 == 2), "{gaps:?}");
    assert_eq!(s["faults"]["deaths"], 0, "agent 2 never left the roster");
    let out = stdout(&o);
    assert!(out.contains(&format!("rows lost     {lost}:")), "{out}");
    // Agent 2's rows end and resume: none is made up.
    let csv = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let rows_of_2 = csv
        .lines()
        .filter(|l| l.split(',').nth(2) == Some("2"))
        .count();
    assert_eq!(
        rows_of_2 as u64 + lost,
        201,
        "rows 0..=200 of agent 2 in all"
    );
}
