//! Fault injection end to end, with real processes: scheduled kills equal simulate,
//! external kill -9, respawn and rejoin, clock death, supervisor death, random kills.

use crate::common::*;

use std::path::Path;
use std::time::{Duration, Instant};

fn rows_of(dir: &Path, id: u32) -> Vec<u64> {
    std::fs::read_to_string(dir.join("trajectories.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(2) == Some(&id.to_string()))
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn scheduled_kills_in_lockstep_equal_simulate() {
    let tmp = tempdir();
    let kills = ["--kill", "3@1s", "--kill", "7@2.5s"];
    let sim = out(&tmp, "sim");
    let mut a = vec![
        "simulate",
        "perturbed-fda",
        "--duration",
        "4",
        "--no-plots",
        "--out",
        sim.to_str().unwrap(),
    ];
    a.extend(kills);
    assert!(run(&a).status.success());
    let mut a = vec!["perturbed-fda", "--mode", "fast", "--duration", "4"];
    a.extend(kills);
    let (o, dir, name) = run_to_end(&tmp, "kill", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        summary(&dir)["trajectory_sha256"],
        summary(&sim)["trajectory_sha256"],
        "{}",
        divergence(&dir)
    );
    // Agent 3's last row is the step before its kill (step 50).
    assert_eq!(rows_of(&dir, 3).last(), Some(&49));
    let s = summary(&dir);
    assert_eq!(s["faults"]["kills"], 2);
    assert_eq!(s["faults"]["died"], 0);
    // A kill is known at once: no detection time of 0.00 ms pretends to be measured.
    assert!(s["faults"]["detection_ms_p50"].is_null(), "{}", s["faults"]);
    assert!(
        stdout(&o).contains("2 left the roster: 2 killed on schedule"),
        "{}",
        stdout(&o)
    );
    assert_eq!(s["live_at_end"], 8);
    assert!(events(&dir)
        .iter()
        .any(|e| e["event"] == "kill" && e["agent"] == 7 && e["step"] == 125));
    assert!(leftovers(&name).is_empty());
}

#[test]
fn random_kills_are_reproducible_and_equal_simulate() {
    let tmp = tempdir();
    let sim = out(&tmp, "sim");
    let o = run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "3",
        "--seed",
        "11",
        "--kill-random",
        "2",
        "--no-plots",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scenario = std::fs::read_to_string(sim.join("scenario.toml")).unwrap();
    let kills = scenario.matches("[[kill]]").count();
    assert!(
        kills >= 2,
        "expected random kills in the resolved scenario:\n{scenario}"
    );
    let (mut child, dir, name) = start_run(
        &tmp,
        "rand",
        &[
            "nominal-fda",
            "--mode",
            "fast",
            "--duration",
            "3",
            "--seed",
            "11",
            "--kill-random",
            "2",
        ],
    );
    assert!(wait_timeout(&mut child, Duration::from_secs(60)).success());
    let s = summary(&dir);
    assert_eq!(s["faults"]["kills"], kills);
    assert_eq!(s["trajectory_sha256"], summary(&sim)["trajectory_sha256"]);
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}

#[test]
fn external_kill_is_detected_within_a_step_and_the_run_completes() {
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(&tmp, "ext", &["nominal-fda", "--duration", "3"]);
    let pids = wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(1000));
    let killed_at = monotonic_ns();
    // SAFETY: SIGKILL to agent 4, a grandchild we started.
    unsafe { libc::kill(pids[1 + 4], libc::SIGKILL) };
    assert!(wait_timeout(&mut child, Duration::from_secs(30)).success());
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    assert_eq!(s["faults"]["deaths"], 1);
    let ev = events(&dir);
    let change = ev
        .iter()
        .find(|e| e["event"] == "roster_change" && e["agent"] == 4)
        .expect("roster change");
    let after_ms = (change["wall_ns"].as_u64().unwrap() - killed_at) as f64 / 1e6;
    assert!(
        after_ms <= 20.0,
        "roster updated {after_ms} ms after the kill"
    );
    let detected = ev
        .iter()
        .find(|e| e["event"] == "death_detected" && e["agent"] == 4)
        .unwrap();
    assert!(detected["detection_ms"].as_f64().unwrap() <= 20.0);
    // Every row up to the death is kept, none after. A death seen just after the
    // agent's last sample costs that one row (it needs the u the agent never computed).
    let rows = rows_of(&dir, 4);
    let left = change["step"].as_u64().unwrap();
    let last = *rows.last().unwrap();
    assert!(
        last + 2 >= left && last < left,
        "rows stop at {last}, left at {left}"
    );
    assert_eq!(rows.len() as u64, last + 1, "a gap before the death");
    assert!(summary(&dir)["faults"]["rows_lost"].as_u64().unwrap() <= 1);
    assert_clean(&dir, &name);
}

#[test]
fn a_respawned_agent_rejoins_the_roster() {
    let tmp = tempdir();
    let name = unique("resp");
    let dir = out(&tmp, &name);
    let mut child = swarmrt()
        .args([
            "run",
            "nominal-fda",
            "--duration",
            "3",
            "--respawn",
            "200ms",
        ])
        .args(["--quiet", "--no-plots", "--run", &name, "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pids = wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(800));
    // SAFETY: SIGKILL to agent 2, by hand: no scheduled kill.
    unsafe { libc::kill(pids[1 + 2], libc::SIGKILL) };
    assert!(wait_timeout(&mut child, Duration::from_secs(30)).success());
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let mut text = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut text).unwrap();
    let s = summary(&dir);
    assert_eq!(s["faults"]["respawns"], 1);
    assert_eq!(s["faults"]["rejoins"], 1);
    assert_eq!(s["live_at_end"], 10);
    // Counted as what it was: a death noticed (with its detection time), no kill.
    assert_eq!(
        (s["faults"]["kills"].as_u64(), s["faults"]["died"].as_u64()),
        (Some(0), Some(1))
    );
    assert!(s["faults"]["detection_ms_p50"].as_f64().unwrap() > 0.0);
    assert!(
        text.contains("1 left the roster: 1 died (noticed after p50"),
        "{text}"
    );
    // The console and the events name the new process.
    let new_pid = json(&dir.join("pids.json"))["agents"]["2"]
        .as_i64()
        .unwrap();
    assert_ne!(new_pid, i64::from(pids[1 + 2]));
    assert!(err.contains("a new process starts in 0.20 s"), "{err}");
    assert!(
        err.contains(&format!("agent 2 runs again as pid {new_pid}")),
        "{err}"
    );
    let ev = events(&dir);
    let respawn = ev.iter().find(|e| e["event"] == "respawn").unwrap();
    assert_eq!(
        respawn["pid"].as_i64(),
        Some(new_pid),
        "the new agent's pid"
    );
    let left = ev
        .iter()
        .find(|e| e["event"] == "roster_change" && e["agent"] == 2)
        .unwrap()["step"]
        .as_u64()
        .unwrap();
    let back = ev
        .iter()
        .find(|e| e["event"] == "rejoin" && e["agent"] == 2)
        .unwrap()["step"]
        .as_u64()
        .unwrap();
    assert!(back > left);
    let rows = rows_of(&dir, 2);
    // Its rows stop at the death (the last may be lost: a row needs the u the dead
    // agent never computed) and resume at the rejoin.
    let last_before = *rows.iter().filter(|r| **r < left).max().unwrap();
    assert!(
        last_before + 2 >= left,
        "rows stop at {last_before}, left at {left}"
    );
    assert!(!rows.iter().any(|r| (left..back).contains(r)));
    assert!(
        rows.contains(&back) && rows.contains(&150),
        "rows after rejoin"
    );
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}

#[test]
fn clock_death_makes_every_agent_exit_and_run_fail() {
    let tmp = tempdir();
    let name = unique("clk");
    let dir = out(&tmp, &name);
    let started = Instant::now();
    let o = run(&[
        "run",
        "nominal-fda",
        "--duration",
        "30",
        "--kill-clock-at",
        "0.6s",
        "--quiet",
        "--no-plots",
        "--run",
        &name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(started.elapsed() < Duration::from_secs(10));
    let err = stderr(&o);
    let line = err
        .lines()
        .find(|l| l.contains("the clock died"))
        .expect("fault reported");
    // "every agent had exited N ms after it"
    let ms: f64 = line
        .split("exited ")
        .nth(1)
        .unwrap()
        .split(" ms")
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(ms <= 1000.0, "agents took {ms} ms to notice");
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    assert!(s["last_step"].as_u64().unwrap() >= 25);
    assert_clean(&dir, &name);
}

#[test]
fn supervisor_death_leaves_no_orphan_and_no_file() {
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(&tmp, "sup", &["nominal-fda", "--duration", "30"]);
    let pids = wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    while pids.iter().any(|p| alive(*p)) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    for pid in &pids {
        assert!(!alive(*pid), "process {pid} outlived its supervisor");
    }
    let until = Instant::now() + Duration::from_secs(3);
    while !leftovers(&name).is_empty() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
    assert_eq!(summary(&dir)["completed"], false);
}

#[test]
fn a_hand_started_agent_killed_in_realtime_leaves_the_roster() {
    let tmp = tempdir();
    let name = unique("hand");
    let dir = out(&tmp, &name);
    let scenario = ["nominal-fda", "--duration", "3"];
    let mut clock = swarmrt()
        .args([
            "clock",
            "--mode",
            "realtime",
            "--run",
            &name,
            "--out",
            dir.to_str().unwrap(),
        ])
        .args(scenario)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut agents: Vec<std::process::Child> = (0..10)
        .map(|id| {
            swarmrt()
                .args(["agent", "--run", &name, "--id", &id.to_string()])
                .args(scenario)
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    std::thread::sleep(Duration::from_millis(1200));
    agents[3].kill().unwrap(); // SIGKILL, and nobody supervises it
    assert!(wait_timeout(&mut clock, Duration::from_secs(30)).success());
    for a in &mut agents {
        wait_timeout(a, Duration::from_secs(5));
    }
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    assert_eq!(s["faults"]["deaths"], 1);
    let left = events(&dir)
        .into_iter()
        .find(|e| e["event"] == "death_detected" && e["agent"] == 3)
        .expect("the dead agent was found");
    assert_eq!(left["detected_by"], "pid_gone");
    assert_eq!(s["live_at_end"], 9);
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}
