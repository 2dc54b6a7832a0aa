//! The fault soak: many short realtime runs, each with a random kill schedule (the
//! clock's SIGKILLs) and random external `kill -9`s from here, half of them with
//! respawn. It counts hangs, failed runs and stale iceoryx2 files, and measures how long
//! every death took to reach the roster.

use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::Result;
use rand::Rng;
use swarmrt_agents::SeedStream;
use swarmrt_runtime::supervisor::{self, Quiet, RunOptions};
use swarmrt_runtime::transport;
use swarmrt_runtime::wire::monotonic_ns;
use swarmrt_scenario::{Mode, Scenario};

#[derive(Default)]
struct Tally {
    trials: usize,
    hangs: usize,
    failed: usize,
    stale_runs: usize,
    scheduled: u64,
    external: usize,
    respawns: u64,
    rejoins: u64,
    /// Kill → roster update, ms, for every death.
    detection_ms: Vec<f64>,
}

fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// The scenario of trial `trial`: a random kill schedule of 1 kill/s from its seed.
fn trial_scenario(trial: usize, duration: f64) -> Result<Scenario> {
    let mut s = Scenario::builtin("nominal-fda").ok_or_else(|| anyhow::anyhow!("built-in"))?;
    s.duration = duration;
    s.seed = trial as u64;
    s.name = "soak".into();
    s.kills = swarmrt_scenario::scenario::random_kills(s.agents, duration, s.dt, 1.0, s.seed);
    s.validate()?;
    Ok(s)
}

/// External kills: 1 or 2 agents not on the schedule, at random wall times (s), sorted.
fn external_plan(s: &Scenario, trial: usize, duration: f64) -> Vec<(usize, f64)> {
    let mut g = SeedStream::for_agent(trial as u64, 999);
    let rng = g.rng();
    let scheduled: Vec<usize> = s.kills.iter().map(|k| k.agent).collect();
    let mut victims: Vec<usize> = (0..s.agents).filter(|a| !scheduled.contains(a)).collect();
    let count = rng.random_range(1..=2usize).min(victims.len());
    let mut plan: Vec<(usize, f64)> = (0..count)
        .map(|_| {
            let v = victims.swap_remove(rng.random_range(0..victims.len()));
            (v, rng.random_range(0.3..duration * 0.8))
        })
        .collect();
    plan.sort_by(|a, b| a.1.total_cmp(&b.1));
    plan
}

/// The agent pids of a run, once its pids.json exists (empty after 20 s without).
fn wait_for_pids(dir: &Path) -> Vec<u64> {
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(20) {
        let parsed = std::fs::read_to_string(dir.join("pids.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        if let Some(v) = parsed {
            return v["agents"]
                .as_object()
                .map(|a| a.values().filter_map(|p| p.as_u64()).collect())
                .unwrap_or_default();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Vec::new()
}

/// Kills the planned agents at their times; returns (agent, when) of each kill.
fn kill_on_plan(plan: &[(usize, f64)], pids: &[u64]) -> Vec<(usize, u64)> {
    let t0 = Instant::now();
    let mut kills_ns = Vec::new();
    for (agent, at) in plan {
        std::thread::sleep(Duration::from_secs_f64(*at).saturating_sub(t0.elapsed()));
        if let Some(pid) = pids.get(*agent) {
            kills_ns.push((*agent, monotonic_ns()));
            // SAFETY: SIGKILL to an agent process of this trial.
            unsafe { libc::kill(*pid as libc::pid_t, libc::SIGKILL) };
        }
    }
    kills_ns
}

impl Tally {
    /// Counts a finished trial: its faults and every death's detection latency.
    fn add(&mut self, summary: swarmrt_record::Summary, dir: &Path, kills_ns: &[(usize, u64)]) {
        let f = summary.process.map(|p| p.faults).unwrap_or_default();
        self.scheduled += f.kills;
        self.respawns += f.respawns;
        self.rejoins += f.rejoins;
        let ev = events(dir);
        for e in &ev {
            // Scheduled kills (the clock's own); external ones are measured below.
            if e["event"] == "death_detected" && e["detected_by"] == "scheduled" {
                if let Some(ms) = e["detection_ms"].as_f64() {
                    self.detection_ms.push(ms);
                }
            }
        }
        // External kills: from our kill to the clock's roster update.
        for (agent, at) in kills_ns {
            let change = ev.iter().find(|e| {
                e["event"] == "roster_change"
                    && e["agent"] == *agent
                    && e["wall_ns"].as_u64().unwrap_or(0) >= *at
            });
            if let Some(change) = change {
                let ns = change["wall_ns"].as_u64().unwrap_or(*at) - at;
                self.detection_ms.push(ns as f64 / 1e6);
            }
        }
    }

    /// The markdown report.
    fn report(mut self, duration: f64) -> String {
        self.detection_ms.sort_by(f64::total_cmp);
        let d = &self.detection_ms;
        let pct = |q: f64| {
            d.get(((d.len() as f64 - 1.0) * q).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        let date = crate::today();
        format!(
            "Measured {date}: {} realtime trials of {duration} s (nominal-fda, 10 agents), each with a random kill schedule \
             (1 kill/s, executed by the clock) and 1–2 external `kill -9`s at random times; every other trial with `--respawn 200ms`.\n\n\
             | trials | hangs | failed runs | runs with stale iceoryx2 files | scheduled kills | external kills | respawns | rejoins | deaths measured | detection p50 | p99 | worst |\n\
             | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n\
             | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2} ms | {:.2} ms | {:.2} ms |\n",
            self.trials, self.trials, self.hangs, self.failed, self.stale_runs, self.scheduled, self.external,
            self.respawns, self.rejoins, d.len(), pct(0.5), pct(0.99), d.last().copied().unwrap_or(f64::NAN)
        )
    }
}

/// Runs the soak and writes the markdown report to `out`.
pub fn soak(trials: usize, duration: f64, out: &Path) -> Result<String> {
    let work = std::env::temp_dir().join(format!("swarmrt-soak-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let exe = std::env::current_exe()?;
    let mut t = Tally::default();
    for trial in 0..trials {
        let s = trial_scenario(trial, duration)?;
        let run = format!("soak-{trial}-{}", std::process::id());
        let dir = work.join(&run);
        let mut opts = RunOptions::new(Mode::Realtime, &dir, &exe);
        opts.run = Some(run.clone());
        opts.respawn = (trial % 2 == 1).then(|| Duration::from_millis(200));
        let plan = external_plan(&s, trial, duration);
        let (done_tx, done_rx) = mpsc::channel();
        let (s2, opts2) = (s.clone(), opts.clone());
        std::thread::spawn(move || {
            let _ = done_tx
                .send(supervisor::run(&s2, &opts2, &mut Quiet).map(|r| (r.summary, r.leftovers)));
        });
        let kills_ns = kill_on_plan(&plan, &wait_for_pids(&dir));
        t.trials += 1;
        t.external += kills_ns.len();
        match done_rx.recv_timeout(Duration::from_secs_f64(duration + 30.0)) {
            Err(_) => {
                t.hangs += 1;
                eprintln!("trial {trial}: HANG");
                continue;
            }
            Ok(Err(e)) => {
                t.failed += 1;
                eprintln!("trial {trial}: failed: {e}");
            }
            Ok(Ok((summary, leftovers))) => {
                t.stale_runs += usize::from(!leftovers.is_empty());
                t.add(summary, &dir, &kills_ns);
            }
        }
        if !transport::leftover_files(&run).is_empty() {
            t.stale_runs += 1;
        }
        let _ = std::fs::remove_dir_all(&dir);
        if trial % 10 == 9 {
            eprintln!(
                "{} trials, {} hangs, {} failed",
                t.trials, t.hangs, t.failed
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    let report = t.report(duration);
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(out, &report)?;
    Ok(report)
}
