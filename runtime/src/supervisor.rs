//! The supervisor: `swarmrt run` itself. It spawns the clock and one process per agent,
//! watches them, reports deaths to the clock, forwards Ctrl-C, and leaves nothing behind.
//!
//! Children get `PR_SET_PDEATHSIG(SIGKILL)` (no orphan outlives a killed supervisor) and
//! their own process groups (a terminal Ctrl-C reaches only the supervisor, which stops
//! the run in order). A reaper thread blocks in `waitpid`, so deaths are seen at once.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crossbeam::channel::{self, Receiver};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use crate::clock::Mode;
use crate::error::{Error, Result};
use crate::host::stop_flag;
use crate::init;
use crate::record::{
    create_run_dir, read_summary, recover_summary, write_resolved_scenario, Summary,
};
use crate::scenario::Scenario;
use crate::transport::{self, ipc, Services};
use crate::wire::{flags, monotonic_ns, WireSample};

/// How `swarmrt run` runs.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub mode: Mode,
    /// The run name (services, files); default: `<scenario>-<pid>`.
    pub run: Option<String>,
    pub out: PathBuf,
    /// The binary that has the `clock` and `agent` subcommands (normally `swarmrt`).
    pub exe: PathBuf,
    /// Show a progress bar (only when stdout is a terminal).
    pub progress: bool,
    /// Restart a dead agent after this delay (it resumes from its last sample).
    pub respawn: Option<Duration>,
    /// SIGKILL the clock once the run reaches this sim time (fault injection).
    pub kill_clock_at: Option<f64>,
}

impl RunOptions {
    pub fn new(mode: Mode, out: &Path, exe: &Path) -> Self {
        RunOptions {
            mode,
            run: None,
            out: out.to_path_buf(),
            exe: exe.to_path_buf(),
            progress: false,
            respawn: None,
            kill_clock_at: None,
        }
    }
}

/// What `run` observed.
#[derive(Clone, Debug)]
pub struct RunReport {
    pub summary: Summary,
    pub run: String,
    pub clock_pid: u32,
    pub agent_pids: Vec<u32>,
    pub interrupted: bool,
    /// iceoryx2 files of the run still present after cleanup (should be empty).
    pub leftovers: Vec<PathBuf>,
    pub clock_exit: Option<i32>,
}

/// The default run name of a scenario: `<name>-<pid>`, in the run-name alphabet.
pub fn default_run_name(scenario: &str) -> String {
    let base: String = scenario
        .chars()
        .take(24)
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{base}-{}", std::process::id())
}

/// A child exit seen by the reaper: pid, exit code (or 128 + signal), when.
pub type Exit = (u32, i32, u64);

/// A thread that reaps every child and reports (pid, exit code, when).
pub fn spawn_reaper() -> Receiver<Exit> {
    let (tx, rx) = channel::unbounded();
    std::thread::Builder::new()
        .name("reaper".into())
        .spawn(move || loop {
            let mut status = 0;
            // SAFETY: waitpid on our own children; status is ours.
            let pid = unsafe { libc::waitpid(-1, &mut status, 0) };
            if pid < 0 {
                if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                    continue;
                }
                break; // ECHILD: no children left
            }
            let code = if libc::WIFEXITED(status) {
                libc::WEXITSTATUS(status)
            } else if libc::WIFSIGNALED(status) {
                128 + libc::WTERMSIG(status)
            } else {
                continue;
            };
            if tx.send((pid as u32, code, monotonic_ns())).is_err() {
                break;
            }
        })
        .ok();
    rx
}

/// Starts one child in its own process group. If we die it gets SIGTERM, on which it
/// stops cleanly (the clock then tells the agents and removes the run's files). Never
/// `wait()` on it through std: reap it with `waitpid`.
pub fn spawn(exe: &Path, args: &[String]) -> Result<u32> {
    let parent = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    cmd.process_group(0);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died before prctl took effect.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .map_err(|e| Error::Fault(format!("cannot start {}: {e}", exe.display())))?;
    // The reaper thread collects it; never wait() on the Child.
    Ok(child.id())
}

fn kill(pid: u32, signal: i32) {
    // SAFETY: plain syscall on our own child.
    unsafe { libc::kill(pid as libc::pid_t, signal) };
}

/// Runs `scenario` as separate processes into `opts.out`.
pub fn run(scenario: &Scenario, opts: &RunOptions) -> Result<RunReport> {
    let run = opts
        .run
        .clone()
        .unwrap_or_else(|| default_run_name(&scenario.name));
    transport::check_run_name(&run)?;
    transport::raise_fd_limit();
    let initial = init::initial_state(scenario)?;
    create_run_dir(&opts.out)?;
    let scenario_file = write_resolved_scenario(&opts.out, scenario, &initial)?;
    // A crashed earlier run of the same name may have left resources.
    transport::cleanup_run(&run)?;
    let stop = stop_flag();

    let config = transport::config(&run)?;
    let node = transport::node(&config, "supervisor")?;
    let services = Services::open(&node, &run, scenario.agents)?;
    let progress = services
        .progress
        .subscriber_builder()
        .create()
        .map_err(ipc("progress subscriber"))?;
    let to_clock = services.state_publisher()?;
    let wake_clock = Services::notifier(&services.state_ready)?;
    let tell_clock = |w: WireSample| {
        if let Ok(loan) = to_clock.loan_uninit() {
            let _ = loan.write_payload(w).send();
            let _ = wake_clock.notify();
        }
    };

    let scenario_arg = scenario_file.display().to_string();
    let out_arg = opts.out.display().to_string();
    let clock_pid = spawn(
        &opts.exe,
        &[
            "clock".into(),
            scenario_arg.clone(),
            "--run".into(),
            run.clone(),
            "--mode".into(),
            opts.mode.name().into(),
            "--out".into(),
            out_arg,
            "--spawned".into(),
        ],
    )?;
    let mut agent_pids = Vec::with_capacity(scenario.agents);
    let mut who: HashMap<u32, Option<usize>> = HashMap::new();
    who.insert(clock_pid, None);
    for id in 0..scenario.agents {
        let pid = spawn(
            &opts.exe,
            &[
                "agent".into(),
                scenario_arg.clone(),
                "--run".into(),
                run.clone(),
                "--id".into(),
                id.to_string(),
            ],
        )?;
        agent_pids.push(pid);
        who.insert(pid, Some(id));
    }
    let reaper = spawn_reaper();
    std::fs::write(
        opts.out.join("pids.json"),
        serde_json::to_string_pretty(&json!({"supervisor": std::process::id(), "clock": clock_pid, "agents": agent_pids, "run": run}))
            .unwrap_or_default(),
    )?;

    let bar = if opts.progress && std::io::stdout().is_terminal() {
        let bar = ProgressBar::new(scenario.steps());
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{bar:30}] step {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar
    } else {
        ProgressBar::hidden()
    };

    let mut alive: usize = scenario.agents;
    let mut clock_exit = None;
    let mut clock_died_ns = 0;
    let mut interrupted = false;
    let mut stop_sent_at: Option<Instant> = None;
    let mut clock_killed = false;
    let mut last_step = 0u64;
    // (when, agent) of pending restarts.
    let mut respawns: Vec<(Instant, usize)> = Vec::new();
    let ticker = channel::tick(Duration::from_millis(10));
    let mut last_progress = Instant::now();
    while clock_exit.is_none() {
        channel::select! {
            recv(reaper) -> msg => {
                let Ok((pid, code, at)) = msg else { break };
                match who.get(&pid) {
                    Some(None) => {
                        clock_exit = Some(code);
                        clock_died_ns = at;
                    }
                    Some(Some(id)) => {
                        alive -= 1;
                        // Tell the clock at once: it leaves the roster from the next step.
                        tell_clock(WireSample { id: *id as u32, flags: flags::DEAD, pid, t_woke_ns: at, t_sent_ns: monotonic_ns(), ..Default::default() });
                        if let Some(after) = opts.respawn.filter(|_| !interrupted) {
                            respawns.push((Instant::now() + after, *id));
                        }
                        // A scheduled kill is the clock's doing, not news.
                        let scheduled = code == 128 + libc::SIGKILL && scenario.kills.iter().any(|k| k.agent == *id);
                        if code != 0 && !interrupted && !scheduled {
                            // Printed even without a progress bar: a lost agent is news.
                            bar.suspend(|| eprintln!("swarmrt: agent {id} (pid {pid}) exited with {code}; the run goes on without it"));
                        }
                    }
                    None => {}
                }
            }
            recv(ticker) -> _ => {
                for (_, id) in respawns.iter().filter(|(when, _)| *when <= Instant::now()) {
                    let args = vec!["agent".into(), scenario_arg.clone(), "--run".into(), run.clone(), "--id".into(), id.to_string(), "--rejoin".into()];
                    match spawn(&opts.exe, &args) {
                        Ok(pid) => {
                            who.insert(pid, Some(*id));
                            agent_pids.push(pid);
                            alive += 1;
                            tell_clock(WireSample { id: *id as u32, flags: flags::RESPAWNED, pid, ..Default::default() });
                        }
                        Err(e) => bar.suspend(|| eprintln!("swarmrt: cannot respawn agent {id}: {e}")),
                    }
                }
                respawns.retain(|(when, _)| *when > Instant::now());
                let mut newest = None;
                while let Ok(Some(p)) = progress.receive() {
                    newest = Some(*p);
                }
                if let Some(p) = newest {
                    last_step = p.step;
                    if let Some(t) = opts.kill_clock_at {
                        if !clock_killed && p.step as f64 * scenario.dt >= t {
                            kill(clock_pid, libc::SIGKILL);
                            clock_killed = true;
                        }
                    }
                }
                if let Some(p) = newest.filter(|_| last_progress.elapsed() >= Duration::from_millis(50)) {
                    last_progress = Instant::now();
                    bar.set_position(p.step);
                    bar.set_message(format!(
                        "t = {:.2} s  gamma {:.3}  live {}  misses {}  worst step {:.2} ms",
                        p.step as f64 * scenario.dt, p.gamma, p.live, p.misses, p.worst_step_ns as f64 / 1e6
                    ));
                }
            }
        }
        if stop.load(Ordering::SeqCst) && stop_sent_at.is_none() {
            interrupted = true;
            tell_clock(WireSample {
                flags: flags::STOP,
                ..Default::default()
            });
            stop_sent_at = Some(Instant::now());
        }
        if stop_sent_at.is_some_and(|t| t.elapsed() > Duration::from_millis(1500)) {
            kill(clock_pid, libc::SIGKILL); // unresponsive clock
        }
    }
    bar.finish_and_clear();

    // The clock is gone: agents were told to stop (or notice a dead clock on their
    // own); give them a moment, then force.
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut agents_gone_ns = monotonic_ns();
    while alive > 0 {
        let left = deadline.saturating_duration_since(Instant::now());
        match reaper.recv_timeout(left) {
            Ok((pid, _, at)) => {
                if matches!(who.get(&pid), Some(Some(_))) {
                    alive -= 1;
                    agents_gone_ns = at;
                }
            }
            Err(_) => {
                for pid in &agent_pids {
                    kill(*pid, libc::SIGKILL);
                }
                while let Ok((pid, _, _)) = reaper.recv_timeout(Duration::from_secs(1)) {
                    if matches!(who.get(&pid), Some(Some(_))) {
                        alive -= 1;
                    }
                    if alive == 0 {
                        break;
                    }
                }
                break;
            }
        }
    }
    drop(progress);
    drop(to_clock);
    drop(wake_clock);
    drop(services);
    drop(node);
    let leftovers = transport::finish_run(&run, Duration::from_secs(1))?;

    let clock_fault = match clock_exit {
        Some(code) if code != 0 && code != 130 => Some(code),
        _ => None,
    };
    if let Some(code) = clock_fault {
        // The clock died: keep what it wrote, and say so.
        let after_ms = agents_gone_ns.saturating_sub(clock_died_ns) as f64 / 1e6;
        let fault = format!(
            "the clock died (exit {code}) near step {last_step}; every agent had exited {after_ms:.0} ms after it"
        );
        if !opts.out.join("summary.json").exists() {
            recover_summary(
                &opts.out,
                scenario,
                &format!("run {}", opts.mode.name()),
                &fault,
            )?;
        }
        return Err(Error::Fault(format!(
            "{fault}; the run files in {} keep every complete step{}",
            opts.out.display(),
            if leftovers.is_empty() {
                ""
            } else {
                " (some iceoryx2 files remain)"
            }
        )));
    }
    let summary = read_summary(&opts.out)?;
    Ok(RunReport {
        summary,
        run,
        clock_pid,
        agent_pids,
        interrupted,
        leftovers,
        clock_exit,
    })
}
