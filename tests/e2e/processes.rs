//! The multi-process runtime end to end, with real processes: lockstep equals simulate,
//! realtime pacing, Ctrl-C, isolation of parallel runs, nothing left behind.

use crate::common::*;

use std::time::{Duration, Instant};

fn run_processes(
    tmp: &tempfile::TempDir,
    run_name: &str,
    args: &[&str],
) -> (std::path::PathBuf, serde_json::Value) {
    let dir = out(tmp, run_name);
    let mut a = vec!["run", "--quiet", "--run", run_name];
    a.extend_from_slice(args);
    a.extend(["--out", dir.to_str().unwrap()]);
    let o = run(&a);
    assert!(
        o.status.success(),
        "{args:?}: {}\n{}",
        stderr(&o),
        stdout(&o)
    );
    let s = summary(&dir);
    assert_clean(&dir, run_name);
    (dir, s)
}

#[test]
fn fast_lockstep_equals_simulate_bit_for_bit() {
    let tmp = tempdir();
    for name in ["nominal-fda", "perturbed-fda"] {
        let run_name = unique("fast");
        let (dir, s) = run_processes(&tmp, &run_name, &[name, "--mode", "fast"]);
        assert_eq!(s["completed"], true);
        assert_eq!(
            s["trajectory_sha256"],
            simulate_hash(&tmp, &[name]),
            "{name}"
        );
        assert_eq!(
            s["trajectory_sha256"],
            sha256(&dir.join("trajectories.csv"))
        );
        assert!(s["steps_per_s"].as_f64().unwrap() > 0.0);
        // One latency entry per agent per step (step 0..=K answers K+1 ticks).
        let lat = &s["latency"]["stages"];
        assert_eq!(lat["compute"]["count"], 10 * 1251);
        assert_eq!(lat["step"]["count"], 1251);
    }
}

#[test]
fn paced_lockstep_equals_simulate_and_takes_real_time() {
    let tmp = tempdir();
    let run_name = unique("lock");
    let started = Instant::now();
    let (_, s) = run_processes(
        &tmp,
        &run_name,
        &[
            "perturbed-fda",
            "--mode",
            "lockstep",
            "--duration",
            "2",
            "--seed",
            "3",
        ],
    );
    let wall = started.elapsed();
    assert_eq!(
        s["trajectory_sha256"],
        simulate_hash(&tmp, &["perturbed-fda", "--duration", "2", "--seed", "3"])
    );
    assert!(
        wall >= Duration::from_secs(2),
        "paced lockstep ran faster than real time: {wall:?}"
    );
}

#[test]
fn realtime_paces_at_dt_and_without_misses_equals_lockstep() {
    let tmp = tempdir();
    let run_name = unique("rt");
    let started = Instant::now();
    let (dir, s) = run_processes(
        &tmp,
        &run_name,
        &["nominal-fda", "--mode", "realtime", "--duration", "3"],
    );
    let wall = started.elapsed();
    assert!(wall >= Duration::from_secs(3), "{wall:?}");
    for figure in ["latency.svg", "trajectories.svg", "metrics.svg"] {
        assert!(dir.join(figure).is_file(), "run did not draw {figure}");
    }
    assert!(
        wall < Duration::from_secs(12),
        "realtime took {wall:?} for 3 s"
    );
    let rt = s["realtime_factor"].as_f64().unwrap();
    assert!((0.8..1.05).contains(&rt), "real-time factor {rt}");
    let lat = &s["latency"];
    assert_eq!(lat["stages"]["tick_jitter"]["count"], 151);
    for stage in LOCAL_STAGES {
        let text =
            std::fs::read_to_string(dir.join("latency").join(format!("{stage}.hgrm"))).unwrap();
        let rows = swarmrt_record::latency::parse_percentile_distribution(&text).unwrap();
        let total = rows.last().unwrap().2;
        assert_eq!(
            total,
            lat["stages"][stage]["count"].as_u64().unwrap(),
            "{stage}.hgrm"
        );
    }
    // Every tick settles in the step histogram, late or not: 151 ticks, 151 entries.
    assert_eq!(lat["stages"]["step"]["count"], 151);
    // One compute entry per agent per tick answered; only a tick an agent overslept
    // entirely has none, and each of those is also a deadline miss.
    let misses = lat["deadline_misses"].as_u64().unwrap();
    let compute = lat["stages"]["compute"]["count"].as_u64().unwrap();
    assert!(
        compute <= 10 * 151 && compute + misses >= 10 * 151,
        "{compute} + {misses}"
    );
    let agents = std::fs::read_to_string(dir.join("latency/agents.csv")).unwrap();
    let per_agent: u64 = agents
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse::<u64>().unwrap())
        .sum();
    // An agent's own count also has the ticks it slept through (each a miss).
    assert!(
        per_agent >= compute && per_agent <= compute + misses,
        "{per_agent} against {compute} + {misses}"
    );
    // Every miss is logged, against its agent and step.
    let logged = events(&dir)
        .iter()
        .filter(|e| e["event"] == "deadline_miss")
        .count() as u64;
    assert_eq!(logged, misses);
    // Without a miss, realtime perceives exactly what lockstep does.
    if misses == 0 {
        assert_eq!(
            s["trajectory_sha256"],
            simulate_hash(&tmp, &["nominal-fda", "--duration", "3"])
        );
    }
}

#[test]
fn ctrl_c_stops_everything_within_a_second_and_keeps_complete_steps() {
    let tmp = tempdir();
    let run_name = unique("int");
    let dir = out(&tmp, &run_name);
    let child = swarmrt()
        .args([
            "run",
            "nominal-fda",
            "--quiet",
            "--mode",
            "realtime",
            "--duration",
            "60",
            "--run",
            &run_name,
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child.id() as i32;
    // SAFETY: SIGINT to our own child.
    unsafe { libc::kill(pid, libc::SIGINT) };
    let sent = Instant::now();
    let o = child.wait_with_output().unwrap();
    let took = sent.elapsed();
    assert!(took < Duration::from_millis(1000), "stopping took {took:?}");
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert!(traj.ends_with('\n'), "torn last row");
    let rows = traj.lines().count() - 1;
    assert!(rows >= 10 * 20, "only {rows} rows after 1.5 s");
    assert_eq!(rows % 10, 0, "a step was written partly");
    // The steps done beside the steps planned (3000 of dt), in the file and printed.
    assert_eq!(s["steps"], 3000);
    let last = rows / 10 - 1;
    assert_eq!(s["last_step"].as_u64(), Some(last as u64));
    let printed = format!("{last} of 3000 steps of 0.02 s");
    assert!(
        stdout(&o).contains(&printed) && stdout(&o).contains("INTERRUPTED"),
        "{printed}: {}",
        stdout(&o)
    );
    assert_eq!(
        s["trajectory_sha256"],
        sha256(&dir.join("trajectories.csv"))
    );
    // The journal of the steps done replays to them.
    assert_eq!(s["journal"]["replays"], true, "{s}");
    assert_clean(&dir, &run_name);
}

#[test]
fn two_runs_at_once_are_isolated() {
    let tmp = tempdir();
    let a = unique("iso-a");
    let b = unique("iso-b");
    let spawn = |name: &str, seed: &str| {
        let dir = out(&tmp, name);
        let child = swarmrt()
            .args([
                "run",
                "perturbed-fda",
                "--quiet",
                "--mode",
                "fast",
                "--duration",
                "4",
                "--seed",
                seed,
                "--run",
                name,
                "--out",
                dir.to_str().unwrap(),
            ])
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        (dir, child)
    };
    let (da, ca) = spawn(&a, "1");
    let (db, cb) = spawn(&b, "2");
    assert!(ca.wait_with_output().unwrap().status.success());
    assert!(cb.wait_with_output().unwrap().status.success());
    assert_eq!(
        summary(&da)["trajectory_sha256"],
        simulate_hash(&tmp, &["perturbed-fda", "--duration", "4", "--seed", "1"])
    );
    assert_eq!(
        summary(&db)["trajectory_sha256"],
        simulate_hash(&tmp, &["perturbed-fda", "--duration", "4", "--seed", "2"])
    );
    assert_clean(&da, &a);
    assert_clean(&db, &b);
}

#[test]
fn piped_output_gets_a_plain_progress_line_every_few_seconds() {
    let tmp = tempdir();
    let name = unique("piped");
    let dir = out(&tmp, &name);
    let o = run(&[
        "run",
        "nominal-fda",
        "--duration",
        "6",
        "--no-plots",
        "--run",
        &name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("  step ")).collect();
    // 6 s of run, a line every 5 s: one, plain text, no escape codes.
    assert_eq!(lines.len(), 1, "{text}");
    assert!(
        lines[0].contains("/300  t = ") && lines[0].contains("misses "),
        "{}",
        lines[0]
    );
    assert!(!text.contains('\u{1b}'), "no terminal codes in a pipe");
    assert!(leftovers(&name).is_empty());
}
