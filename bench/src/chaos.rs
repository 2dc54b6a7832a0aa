//! The chaos soak: many short `swarmrt run`s, each hit once, at a random time, by a
//! SIGKILL or a SIGSTOP/SIGCONT pause of a random process of the run (an agent, the
//! clock, the supervisor, or with `--hosts 2` a bridge of either host). Every run
//! respawns its agents. It counts hangs, stale iceoryx2 files, orphans, torn rows, runs
//! whose exit code does not match what happened to them, runs whose record does not
//! explain a row it lacks, and runs that report success after losing agents for good.

use std::path::Path;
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
    Bridge(u32),
}

/// What a trial does to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Blow {
    Kill,
    /// SIGSTOP, then SIGCONT after this long.
    Pause(Duration),
}

/// The exit code a run must end with after `blow` hit `target`: a dead agent or bridge
/// (respawned) or a pause changes nothing, a dead clock fails the run (1), a dead
/// supervisor is itself killed (128 + 9).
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
    unexplained: usize,
    lost_for_good: usize,
    by_case: std::collections::BTreeMap<String, usize>,
}

/// The processes of a run, from its pids.json.
struct Pids {
    clock: u32,
    agents: Vec<u32>,
    /// Host → its bridge.
    bridges: std::collections::BTreeMap<u32, u32>,
}

/// The pids of a run once its pids.json exists.
fn wait_for_pids(dir: &Path, child: &mut Child) -> Option<Pids> {
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        if let Ok(text) = std::fs::read_to_string(dir.join("pids.json")) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                let pids = |key: &str| -> Vec<(u32, u32)> {
                    v[key]
                        .as_object()
                        .into_iter()
                        .flatten()
                        .filter_map(|(k, p)| Some((k.parse().ok()?, p.as_u64()? as u32)))
                        .collect()
                };
                return Some(Pids {
                    clock: v["clock"].as_u64()? as u32,
                    agents: pids("agents").into_iter().map(|(_, p)| p).collect(),
                    bridges: pids("bridges").into_iter().collect(),
                });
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
    /// Trial `trial`'s plan, from its own seed stream; over `hosts` hosts, a third of
    /// the blows hit a bridge.
    fn draw(trial: usize, duration: f64, hosts: u32) -> Self {
        let mut g = SeedStream::for_agent(trial as u64, 4242);
        let rng = g.rng();
        let target = match rng.random_range(0..10) {
            _ if hosts > 1 && rng.random_bool(1.0 / 3.0) => {
                Target::Bridge(rng.random_range(0..hosts))
            }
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

/// What the soak runs: the length of each run and how many hosts it spans.
#[derive(Clone, Copy)]
pub struct Soak {
    pub trials: usize,
    pub duration: f64,
    pub hosts: u32,
}

/// Runs one trial, and counts in `t` what went wrong.
fn trial(exe: &Path, work: &Path, trial: usize, soak: Soak, t: &mut Tally) -> Result<()> {
    let duration = soak.duration;
    let plan = Plan::draw(trial, duration, soak.hosts);
    let run = format!("chaos-{trial}-{}", std::process::id());
    let dir = work.join(&run);
    let mut cmd = Command::new(exe);
    cmd.args([
        "run",
        "nominal-fda",
        "--duration",
        &duration.to_string(),
        "--respawn",
        "200ms",
        "--quiet",
        "--no-plots",
    ]);
    if soak.hosts > 1 {
        cmd.args(["--hosts", &soak.hosts.to_string()]);
    }
    let mut child = cmd
        .args(["--run", &run, "--out", dir.to_str().unwrap_or_default()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", exe.display()))?;
    let case = plan.case();
    *t.by_case.entry(case.clone()).or_default() += 1;
    t.trials += 1;
    let Some(pids) = wait_for_pids(&dir, &mut child) else {
        eprintln!("trial {trial} ({case}): the run never started");
        t.wrong_exit += 1;
        let _ = child.kill();
        let _ = child.wait();
        return Ok(());
    };
    std::thread::sleep(plan.at);
    let struck = Instant::now();
    let agents = &pids.agents;
    plan.strike(match plan.target {
        Target::Agent => agents[plan.agent.min(agents.len() - 1)],
        Target::Clock => pids.clock,
        Target::Supervisor => child.id(),
        Target::Bridge(h) => pids.bridges.get(&h).copied().unwrap_or(pids.clock),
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
    let what = format!("trial {trial} ({case} at {:?})", plan.at);
    // Every process the run had (respawns included), from its final pids.json.
    let last = wait_for_pids(&dir, &mut child).unwrap_or(pids);
    let processes: Vec<u32> = last
        .agents
        .iter()
        .chain(last.bridges.values())
        .copied()
        .chain([last.clock])
        .collect();
    check_left(&what, &run, &dir, &processes, t);
    if code == 0 {
        let healed_in_time = struck.elapsed() > Duration::from_secs_f64(1.5);
        check_record(&what, &dir, healed_in_time, t);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A run that reports success: its record explains every row it lacks, and (if the
/// blow came long enough before its end for a respawn or a new bridge to heal it) every
/// agent is in the roster at its end.
fn check_record(what: &str, dir: &Path, healed_in_time: bool, t: &mut Tally) {
    match swarmrt_record::audit::unexplained_rows(dir, 5) {
        Ok(u) if u.is_empty() => {}
        Ok(u) => {
            eprintln!("{what}: rows nothing explains: {u:?}");
            t.unexplained += 1;
        }
        Err(e) => {
            eprintln!("{what}: cannot audit the record: {e}");
            t.unexplained += 1;
        }
    }
    let Ok(s) = swarmrt_record::read_summary(dir) else {
        return;
    };
    let live = s.process.as_ref().map_or(s.agents, |p| p.live_at_end);
    if healed_in_time && live < s.agents {
        eprintln!(
            "{what}: success reported with {live} of {} agents at the end",
            s.agents
        );
        t.lost_for_good += 1;
    }
}

/// The exit code of `child` (128 + signal if a signal ended it), if it exits within
/// `limit`.
pub(crate) fn exit_within(child: &mut std::process::Child, limit: Duration) -> Result<Option<i32>> {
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
pub fn chaos(soak: Soak, out: &Path) -> Result<String> {
    let Soak {
        trials, duration, ..
    } = soak;
    let exe = crate::swarmrt_beside()?;
    let work = std::env::temp_dir().join(format!("swarmrt-chaos-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let mut t = Tally::default();
    for i in 0..trials {
        trial(&exe, &work, i, soak, &mut t)?;
        if i % 10 == 9 {
            eprintln!(
                "{} trials: {} hangs, {} wrong exits",
                t.trials, t.hangs, t.wrong_exit
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    let cases: Vec<String> = t.by_case.iter().map(|(c, n)| format!("{n} {c}")).collect();
    let over = if soak.hosts > 1 {
        format!(" over {} hosts", soak.hosts)
    } else {
        String::new()
    };
    let report = format!(
        "Measured {}: {} realtime runs of {duration} s (nominal-fda, 10 agents{over}, `--respawn 200ms`), each hit once at a random time by a \
         SIGKILL or a 0.2–1.5 s SIGSTOP/SIGCONT of a random process ({}).\n\n\
         | trials | hangs | stale iceoryx2 files | orphans | torn rows | wrong exit codes | rows unexplained | success with agents lost for good |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n\
         | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        crate::today(),
        t.trials,
        cases.join(", "),
        t.trials,
        t.hangs,
        t.stale,
        t.orphans,
        t.torn,
        t.wrong_exit,
        t.unexplained,
        t.lost_for_good
    );
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(out, &report)?;
    Ok(report)
}
