//! Misbehaving agents, end to end, in the manner of dora's fault-tolerance nodes: each
//! test starts a real run in which one agent's law misbehaves (examples/misbehaving.rs,
//! the paper's law gone wrong as `SWARMRT_MISBEHAVE` says), and asserts what the
//! runtime did about it.

use crate::common::*;

use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The misbehaving-law binary: cargo builds examples next to the binaries for tests.
fn misbehaving() -> PathBuf {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_swarmrt"))
        .parent()
        .unwrap()
        .join("examples")
        .join("misbehaving");
    assert!(exe.is_file(), "example not built at {}", exe.display());
    exe
}

/// `misbehaving run ARGS` to the end with agent `how` (`ID:FORM`) misbehaving; the run
/// directory and output, once the run is checked clean.
fn run_clean(
    tmp: &tempfile::TempDir,
    prefix: &str,
    how: &str,
    args: &[&str],
) -> (PathBuf, std::process::Output) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let o = std::process::Command::new(misbehaving())
        .env("SWARMRT_MISBEHAVE", how)
        .arg("run")
        .args(args)
        .args(["--quiet", "--no-plots", "--run", &name, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_clean(&dir, &name);
    (dir, o)
}

fn count(dir: &std::path::Path, kind: &str) -> usize {
    events(dir).iter().filter(|e| e["event"] == kind).count()
}

#[test]
fn a_late_agent_misses_its_deadlines_and_most_often() {
    let tmp = tempdir();
    let (dir, o) = run_clean(
        &tmp,
        "late",
        "4:late:10:40",
        &["nominal-fda", "--mode", "realtime", "--duration", "2"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    // Every 10th tick agent 4 answers 40 ms late: twice its 20 ms budget.
    let misses = s["latency"]["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 8, "{misses} misses");
    let late: Vec<serde_json::Value> = events(&dir)
        .into_iter()
        .filter(|e| e["event"] == "deadline_miss")
        .collect();
    let misses_of = |a: u64| late.iter().filter(|e| e["agent"] == a).count();
    // Its own 40 ms sleeps miss every time; a loaded machine may make others miss too,
    // but never as often.
    assert!(misses_of(4) >= 8, "{} misses of agent 4", misses_of(4));
    assert!(
        (0..10)
            .filter(|&a| a != 4)
            .all(|a| misses_of(a) < misses_of(4)),
        "{late:?}"
    );
    let agents = std::fs::read_to_string(dir.join("latency/agents.csv")).unwrap();
    let row4 = agents.lines().find(|l| l.starts_with("4,")).unwrap();
    assert!(
        row4.split(',').next_back().unwrap().parse::<u64>().unwrap() >= 8,
        "{row4}"
    );
    // Its misses are its own compute: its controller sleeps in its step.
    let own = &s["misses"]["states_by_cause"]["compute_overrun"];
    assert!(own.as_u64().unwrap() >= 8, "{}", s["misses"]);
    // Its neighbours perceived its stale samples: the trajectory is not lockstep's.
    let lockstep = simulate_hash(&tmp, &["nominal-fda", "--duration", "2"]);
    assert_ne!(s["trajectory_sha256"], lockstep.as_str());
}

#[test]
fn a_hung_agent_is_reported_as_a_stall_and_waited_for_or_dropped() {
    let tmp = tempdir();
    let scenario = ["nominal-fda", "--mode", "lockstep", "--duration", "1"];
    // wait: lockstep keeps waiting, so the trajectory is still simulate's.
    let (dir, o) = run_clean(
        &tmp,
        "hang-wait",
        "2:hang:10:1500",
        &[&scenario[..], &["--stall-timeout", "500ms"]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["faults"]["stalls"], 1);
    assert!(s["faults"]["stalled_s"].as_f64().unwrap() >= 0.9);
    let stall = events(&dir)
        .into_iter()
        .find(|e| e["event"] == "stall")
        .unwrap();
    assert_eq!(
        (stall["agent"].as_u64(), stall["step"].as_u64()),
        (Some(2), Some(10))
    );
    assert_eq!(count(&dir, "stall_end"), 1);
    // Honest pace: 1 s of sim time took at least 2 s, and the summary says so.
    assert!(
        s["realtime_factor"].as_f64().unwrap() < 0.75,
        "{}",
        s["realtime_factor"]
    );
    let sim = out(&tmp, "sim");
    assert!(run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        sim.to_str().unwrap()
    ])
    .status
    .success());
    assert_eq!(s["trajectory_sha256"], summary(&sim)["trajectory_sha256"]);
    // drop: it leaves the roster and the run goes on without it.
    let (dir, o) = run_clean(
        &tmp,
        "hang-drop",
        "2:hang:10:1500",
        &[
            &scenario[..],
            &["--stall-timeout", "300ms", "--stall-policy", "drop"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["faults"]["stalls"], 1);
    assert_eq!(s["live_at_end"], 9);
    assert!(events(&dir)
        .iter()
        .any(|e| e["event"] == "death_detected" && e["detected_by"] == "stalled"));
}

#[test]
fn an_agent_publishing_nan_is_refused_and_nobody_perceives_it() {
    let tmp = tempdir();
    let (dir, o) = run_clean(
        &tmp,
        "nan",
        "6:nan:30",
        &["nominal-fda", "--mode", "fast", "--duration", "2"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["faults"]["faulty"], 1);
    assert_eq!(s["live_at_end"], 9, "{:?}", events(&dir));
    let faulty = events(&dir)
        .into_iter()
        .find(|e| e["event"] == "faulty")
        .unwrap();
    assert_eq!(
        (faulty["agent"].as_u64(), faulty["step"].as_u64()),
        (Some(6), Some(31))
    );
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert!(!traj.contains("NaN"), "a NaN reached the record");
    // The others go on exactly as if agent 6 had been killed at step 31.
    let sim = out(&tmp, "sim");
    let o = run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "2",
        "--kill",
        "6@0.62s",
        "--no-plots",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let rows = |d: &std::path::Path| -> Vec<String> {
        std::fs::read_to_string(d.join("trajectories.csv"))
            .unwrap()
            .lines()
            .filter(|l| !l.contains(",6,"))
            .map(String::from)
            .collect()
    };
    let (a, b) = (rows(&dir), rows(&sim));
    assert_eq!(a.len(), b.len());
    assert_eq!(a, b);
}

#[test]
fn an_agent_that_exits_early_is_found_and_the_run_completes() {
    let tmp = tempdir();
    let (dir, o) = run_clean(
        &tmp,
        "exit",
        "1:exit:20",
        &["nominal-fda", "--mode", "lockstep", "--duration", "1"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(
        (s["completed"].as_bool(), s["live_at_end"].as_u64()),
        (Some(true), Some(9)),
        "{:?}",
        events(&dir)
    );
    let death = events(&dir)
        .into_iter()
        .find(|e| e["event"] == "death_detected")
        .unwrap();
    assert_eq!(
        (death["agent"].as_u64(), death["detected_by"].as_str()),
        (Some(1), Some("supervisor"))
    );
}

#[test]
fn a_run_whose_agents_all_die_ends_at_once_with_exit_1() {
    let tmp = tempdir();
    let mut args = vec![
        "nominal-fda",
        "--agents",
        "3",
        "--mode",
        "lockstep",
        "--duration",
        "20",
    ];
    args.extend(["--kill", "0@0.5s", "--kill", "1@0.5s", "--kill", "2@0.5s"]);
    let started = std::time::Instant::now();
    let (o, dir, name) = run_to_end(&tmp, "alldead", &args);
    assert_clean(&dir, &name);
    assert!(
        started.elapsed() < std::time::Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("every agent is dead"), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    assert!(s["fault"].as_str().unwrap().contains("every agent is dead"));
    assert_eq!(count(&dir, "run_failed"), 1);
}

#[test]
fn an_agent_that_cannot_start_stops_every_process_already_started() {
    let tmp = tempdir();
    let name = unique("nostart");
    let dir = out(&tmp, &name);
    let o = std::process::Command::new(misbehaving())
        .env("SWARMRT_MISBEHAVE", "6:nostart")
        .args(["run", "nominal-fda", "--quiet", "--run", &name, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let ended = Instant::now();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("agent 6 (pid") && stderr(&o).contains("before the run's first step"),
        "{}",
        stderr(&o)
    );
    assert!(
        !dir.exists(),
        "a run that never started leaves no run directory"
    );
    // The clock and the other agents were started: within a second none is left.
    while !processes_of(&name).is_empty() && ended.elapsed() < Duration::from_secs(1) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        processes_of(&name).is_empty(),
        "orphans: {:?}",
        processes_of(&name)
    );
    let until = Instant::now() + Duration::from_secs(2);
    while !leftovers(&name).is_empty() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}
