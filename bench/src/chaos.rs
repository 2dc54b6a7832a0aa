//! The chaos soak: many short `swarmrt run`s, each hit once, at a random time, by a
//! SIGKILL or a SIGSTOP/SIGCONT pause of a random process of the run (an agent, the
//! clock or the supervisor). It counts hangs, stale iceoryx2 files, orphans, torn rows,
//! and runs whose exit code does not match what happened to them.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::Rng;
use swarmrt_agents::SeedStream;
use swarmrt_runtime::transport;

/// Which process a trial hits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Target {
    Agent,
    Clock,
    Supervisor,
}

/// What a trial does to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Blow {
    Kill,
    /// SIGSTOP, then SIGCONT after this long.
    Pause(Duration),
}

/// The exit code a run must end with after `blow` hit `target`: a dead agent or a
/// pause changes nothing, a dead clock fails the run (1), a dead supervisor is itself
/// killed (128 + 9).
fn expected_exit(target: Target, blow: Blow) -> i32 {
    match (target, blow) {
        (Target::Clock, Blow::Kill) => 1,
        (Target::Supervisor, Blow::Kill) => 128 + libc::SIGKILL,
        _ => 0,
    }
}

#[derive(Default)]
struct Tally {
    trials: usize,
    hangs: usize,
    stale: usize,
    orphans: usize,
    torn: usize,
    wrong_exit: usize,
    by_case: std::collections::BTreeMap<String, usize>,
}

/// The pids of a run once its pids.json exists: clock, then agents.
fn wait_for_pids(dir: &Path, child: &mut Child) -> Option<(u32, Vec<u32>)> {
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        if let Ok(text) = std::fs::read_to_string(dir.join("pids.json")) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                let clock = v["clock"].as_u64()? as u32;
                let agents = v["agents"]
                    .as_object()?
                    .values()
                    .filter_map(|p| p.as_u64())
                    .map(|p| p as u32)
                    .collect();
                return Some((clock, agents));
            }
        }
        if child.try_wait().ok().flatten().is_some() {
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn alive(pid: u32) -> bool {
    // SAFETY: signal 0 only probes; a zombie of ours was reaped by the run.
    unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: a signal to a process of the run under test.
    unsafe { libc::kill(pid as libc::pid_t, sig) };
}

/// Whether trajectories.csv holds a torn line or a torn step (fewer rows than the step
/// before it without a death or a kill in between is allowed: deaths shrink steps).
fn torn(dir: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("trajectories.csv")) else {
        return false;
    };
    if !text.is_empty() && !text.ends_with('\n') {
        return true;
    }
    text.lines().skip(1).any(|l| l.split(',').count() != 12)
}

/// What one trial does: a blow to one process of the run, at a time into it.
struct Plan {
    target: Target,
    blow: Blow,
    at: Duration,
    agent: usize,
}

impl Plan {
    /// Trial `trial`'s plan, from its own seed stream.
    fn draw(trial: usize, duration: f64) -> Self {
        let mut g = SeedStream::for_agent(trial as u64, 4242);
        let rng = g.rng();
        let target = match rng.random_range(0..10) {
            0..=5 => Target::Agent,
            6..=7 => Target::Clock,
            _ => Target::Supervisor,
        };
        let blow = if rng.random_bool(0.5) {
            Blow::Kill
        } else {
            Blow::Pause(Duration::from_millis(rng.random_range(200..1500)))
        };
        let at = Duration::from_secs_f64(rng.random_range(0.2..duration * 0.85));
        let agent = rng.random_range(0..10usize);
        Plan {
            target,
            blow,
            at,
            agent,
        }
    }

    fn case(&self) -> String {
        let blow = if self.blow == Blow::Kill {
            "kill"
        } else {
            "pause"
        };
        format!("{:?} {blow}", self.target)
    }

    /// Deals the blow to process `pid`.
    fn strike(&self, pid: u32) {
        match self.blow {
            Blow::Kill => signal(pid, libc::SIGKILL),
            Blow::Pause(d) => {
                signal(pid, libc::SIGSTOP);
                std::thread::sleep(d);
                signal(pid, libc::SIGCONT);
            }
        }
    }
}

/// Runs one trial, and counts in `t` what went wrong.
fn trial(exe: &Path, work: &Path, trial: usize, duration: f64, t: &mut Tally) -> Result<()> {
    let plan = Plan::draw(trial, duration);
    let run = format!("chaos-{trial}-{}", std::process::id());
    let dir = work.join(&run);
    let mut child = Command::new(exe)
        .args([
            "run",
            "nominal-fda",
            "--duration",
            &duration.to_string(),
            "--quiet",
            "--no-plots",
        ])
        .args(["--run", &run, "--out", dir.to_str().unwrap_or_default()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", exe.display()))?;
    let case = plan.case();
    *t.by_case.entry(case.clone()).or_default() += 1;
    t.trials += 1;
    let Some((clock, agents)) = wait_for_pids(&dir, &mut child) else {
        eprintln!("trial {trial} ({case}): the run never started");
        t.wrong_exit += 1;
        let _ = child.kill();
        let _ = child.wait();
        return Ok(());
    };
    std::thread::sleep(plan.at);
    plan.strike(match plan.target {
        Target::Agent => agents[plan.agent.min(agents.len() - 1)],
        Target::Clock => clock,
        Target::Supervisor => child.id(),
    });
    let Some(code) = exit_within(&mut child, Duration::from_secs_f64(duration + 20.0))? else {
        eprintln!("trial {trial} ({case}): HANG");
        t.hangs += 1;
        let _ = child.kill();
        let _ = child.wait();
        return Ok(());
    };
    let expected = expected_exit(plan.target, plan.blow);
    if code != expected {
        eprintln!(
            "trial {trial} ({case} at {:?}): exit {code}, expected {expected}",
            plan.at
        );
        t.wrong_exit += 1;
    }
    let processes: Vec<u32> = agents.iter().copied().chain([clock]).collect();
    check_left(
        &format!("trial {trial} ({case})"),
        &run,
        &dir,
        &processes,
        t,
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The exit code of `child` (128 + signal if a signal ended it), if it exits within
/// `limit`.
fn exit_within(child: &mut std::process::Child, limit: Duration) -> Result<Option<i32>> {
    let until = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status.code().unwrap_or_else(|| {
                128 + std::os::unix::process::ExitStatusExt::signal(&status).unwrap_or(0)
            })));
        }
        if Instant::now() > until {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// After a trial's run: counts orphans among `processes`, leftover iceoryx2 files and
/// torn rows, and clears what is left.
fn check_left(what: &str, run: &str, dir: &Path, processes: &[u32], t: &mut Tally) {
    // Children of a killed supervisor stop on their own; give them 2 s.
    let settle = Instant::now() + Duration::from_secs(2);
    while Instant::now() < settle
        && (processes.iter().any(|p| alive(*p)) || !transport::leftover_files(run).is_empty())
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    if processes.iter().any(|p| alive(*p)) {
        eprintln!("{what}: orphans");
        t.orphans += 1;
        for p in processes {
            signal(*p, libc::SIGKILL);
        }
    }
    if !transport::leftover_files(run).is_empty() {
        eprintln!("{what}: stale iceoryx2 files");
        t.stale += 1;
        let _ = transport::finish_run(run, Duration::ZERO);
    }
    if torn(dir) {
        eprintln!("{what}: torn rows");
        t.torn += 1;
    }
}

/// Runs the chaos soak with the `swarmrt` binary beside this one; writes the report.
pub fn chaos(trials: usize, duration: f64, out: &Path) -> Result<String> {
    let exe: PathBuf = std::env::current_exe()?
        .parent()
        .map(|d| d.join("swarmrt"))
        .context("no directory of the benchmark binary")?;
    anyhow::ensure!(
        exe.is_file(),
        "{} not found: `cargo build --release` first",
        exe.display()
    );
    let work = std::env::temp_dir().join(format!("swarmrt-chaos-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let mut t = Tally::default();
    for i in 0..trials {
        trial(&exe, &work, i, duration, &mut t)?;
        if i % 10 == 9 {
            eprintln!(
                "{} trials: {} hangs, {} wrong exits",
                t.trials, t.hangs, t.wrong_exit
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    let cases: Vec<String> = t.by_case.iter().map(|(c, n)| format!("{n} {c}")).collect();
    let report = format!(
        "Measured {}: {} realtime runs of {duration} s (nominal-fda, 10 agents), each hit once at a random time by a \
         SIGKILL or a 0.2–1.5 s SIGSTOP/SIGCONT of a random process ({}).\n\n\
         | trials | hangs | stale iceoryx2 files | orphans | torn rows | wrong exit codes |\n\
         | --- | --- | --- | --- | --- | --- |\n\
         | {} | {} | {} | {} | {} | {} |\n",
        crate::today(),
        t.trials,
        cases.join(", "),
        t.trials,
        t.hangs,
        t.stale,
        t.orphans,
        t.torn,
        t.wrong_exit
    );
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(out, &report)?;
    Ok(report)
}
