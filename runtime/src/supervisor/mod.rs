//! The supervisor: `swarmrt run` itself. It spawns the clock and one process per agent,
//! watches them, tells the clock of deaths and respawns, forwards Ctrl-C, and leaves
//! nothing behind.
//!
//! Children get `PR_SET_PDEATHSIG(SIGTERM)` (on which they stop cleanly, so no orphan
//! outlives a killed supervisor) and their own process groups (a terminal Ctrl-C reaches
//! only the supervisor, which stops the run in order). A reaper thread blocks in
//! `waitpid`, so deaths are seen at once. What a person sees of the run is an
//! [`Observer`]'s business: the library prints nothing.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crossbeam::channel::{self, Receiver};
use swarmrt_protocol::cleanup::{cleanup, Leaving};
use swarmrt_protocol::supervise::{Child, Order, SupervisorConfig, SupervisorCore, WindDown};
use swarmrt_protocol::timeouts::ns;
use swarmrt_protocol::{Control, ControlMessage, Nanos, Timeouts};
use swarmrt_record::safe::RunDirHandle;
use swarmrt_record::{create_run_dir, write_resolved_scenario, Summary};
use swarmrt_scenario::{init, Mode, Scenario, ScenarioSource};

use crate::clock::ClockSettings;
use crate::error::{Error, Result};
use crate::process::{new_token, private_files, spawn_reaper, Exit};
use crate::rt::RtSettings;
use crate::transport::wake::Wakeups;
use crate::transport::{self, ipc, Services, Sizes};
use crate::wire::{now, wait_for, WireControl, WireProgress};

/// How often the supervisor reads the clock's progress (it comes on a subscriber that
/// nothing wakes): `--kill-clock-at` lands within this of its step, and the bar moves.
const PROGRESS_EVERY: Duration = Duration::from_millis(10);

/// Where the supervisor hears of the clock's steps.
type ProgressSubscriber = iceoryx2::port::subscriber::Subscriber<transport::Svc, WireProgress, ()>;

mod checks;
mod hosts;
mod launches;
mod observer;
mod report;
mod start;

pub use hosts::{key_file, Hosts};
pub use observer::{Observer, Pids, Quiet};
use report::{conclude, write_pids};

/// How `swarmrt run` runs.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub mode: Mode,
    /// The run name (services, files); default: [`default_run_name`].
    pub run: Option<String>,
    pub out: PathBuf,
    /// The binary that has the `clock` and `agent` subcommands (normally `swarmrt`).
    pub exe: PathBuf,
    /// Restart a dead agent after this delay (it resumes from its last sample).
    pub respawn: Option<Duration>,
    /// SIGKILL the clock once the run reaches this sim time (fault injection).
    pub kill_clock_at: Option<f64>,
    /// The controller's name, for a summary recovered after the clock died.
    pub controller: String,
    /// The clock's settings, handed to it as they are.
    pub clock: ClockSettings,
    /// The agents' real-time settings ([`crate::rt`]).
    pub agent_rt: RtSettings,
    /// How the swarm is split over hosts (one by default): see [`Hosts`].
    pub hosts: Hosts,
    /// Fork the agents from one zygote process of `exe` ([`crate::zygote`]) instead of
    /// starting `exe` once per agent: for a law whose start-up is costly (Python).
    pub zygote: bool,
    /// Passed to the clock: serve the live page on this listening socket, which the
    /// caller bound and keeps open until the run ends (`run --live`).
    pub live_fd: Option<i32>,
    /// Every wait of the run's processes (the start-up's among them): the supervisor's
    /// own, and handed to each process it starts.
    pub timeouts: Timeouts,
}

impl RunOptions {
    pub fn new(mode: Mode, out: &Path, exe: &Path) -> Self {
        RunOptions {
            mode,
            run: None,
            out: out.to_path_buf(),
            exe: exe.to_path_buf(),
            respawn: None,
            kill_clock_at: None,
            controller: "flocking".into(),
            clock: ClockSettings::default(),
            agent_rt: RtSettings::default(),
            hosts: Hosts::One,
            zygote: false,
            live_fd: None,
            timeouts: Timeouts::default(),
        }
    }
}

/// What `run` observed.
#[derive(Clone, Debug)]
pub struct RunReport {
    pub summary: Summary,
    pub pids: Pids,
    pub interrupted: bool,
    /// iceoryx2 files of the run still present after cleanup (should be empty).
    pub leftovers: Vec<PathBuf>,
    pub clock_exit: Option<i32>,
}

/// The default run name of a scenario: `<name>-<pid>-<6 random hex digits>`, in the
/// run-name alphabet. The random part makes it unguessable: another user cannot make
/// its files in advance.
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
    let random = crate::process::new_token() & 0xff_ffff;
    format!("{base}-{}-{random:06x}", std::process::id())
}

/// One running run, as the supervisor sees it: the rules are its [`SupervisorCore`];
/// this shell spawns, signals, talks to the clock and shows.
struct Supervision<'a> {
    scenario: &'a Scenario,
    opts: &'a RunOptions,
    /// The resolved scenario file every process reads.
    scenario_file: ScenarioSource,
    /// The run's secret, handed to the clock and every agent.
    token: u64,
    pids: Pids,
    /// Each host's agents (host 0 first) and the bridges' meeting point.
    blocks: Vec<std::ops::Range<usize>>,
    listen: String,
    /// The bridge binary, for a run over several hosts.
    bridge_exe: Option<PathBuf>,
    /// What forks the agents, if they are forked ([`RunOptions::zygote`]).
    zygote: Option<crate::zygote::Zygote>,
    core: SupervisorCore,
}

impl<'a> Supervision<'a> {
    fn new(scenario: &'a Scenario, opts: &'a RunOptions, run: &str, scenario_file: &Path) -> Self {
        let core = SupervisorCore::new(SupervisorConfig {
            respawn_ns: opts.respawn.map(ns),
            kill_clock_at_step: opts
                .kill_clock_at
                .map(|t| swarmrt_scenario::first_step_at(t, scenario.dt)),
            scheduled_kills: scenario.kills.iter().map(|k| k.agent).collect(),
            remote_agents: opts.hosts.remote_agents(scenario.agents),
            clock_stuck_ns: ns(opts
                .timeouts
                .clock_stuck
                .max(opts.clock.stall_timeout.unwrap_or_default())),
            timeouts: opts.timeouts,
        });
        Supervision {
            scenario,
            opts,
            scenario_file: ScenarioSource::file(scenario_file.display().to_string()),
            token: new_token(),
            pids: Pids {
                run: run.to_string(),
                supervisor: std::process::id(),
                ..Pids::default()
            },
            blocks: opts.hosts.blocks(scenario.agents),
            listen: String::new(),
            bridge_exe: None,
            zygote: None,
            core,
        }
    }

    /// Carries out what the core ordered, and what that makes it order in turn.
    fn carry_out(&mut self, tell: &impl Fn(Control), ui: &mut dyn Observer) {
        loop {
            let orders = self.core.take_orders();
            if orders.is_empty() {
                return;
            }
            for order in orders {
                match order {
                    Order::Tell(c) => tell(c),
                    Order::Signal { pid, sig } => crate::process::send(pid, sig),
                    Order::AgentDied {
                        id,
                        pid,
                        code,
                        respawn_ns,
                    } => ui.agent_died(id, pid, code, respawn_ns.map(Duration::from_nanos)),
                    Order::BridgeDied { host, pid, code } => ui.bridge_died(host, pid, code),
                    Order::Failed(failure) => ui.failed(&failure),
                    Order::InspectClock { pid, .. } => {
                        let stopped = crate::process::stopped(pid);
                        self.core.clock_stuck(stopped, now());
                    }
                    Order::Restart { child, rejoin } => match self.start_child(child, rejoin) {
                        Ok(pid) => {
                            ui.restarted(child, pid);
                            // Kept current for whoever injects faults by hand.
                            let _ = write_pids(&self.opts.out, &self.pids);
                        }
                        Err(e) => {
                            let id = match child {
                                Child::Agent(id) => id,
                                Child::Bridge(host) => self.blocks[host as usize].start,
                                Child::Clock => 0,
                            };
                            ui.respawn_failed(id, &e);
                        }
                    },
                }
            }
        }
    }

    /// Until the clock exits: reaps, ticks the core, forwards progress and Ctrl-C, and
    /// carries out the core's orders. It wakes for an exit, a stop signal, the core's
    /// next deadline ([`SupervisorCore::poll_timeout`]), or to read the clock's
    /// progress, which nothing notifies: every [`PROGRESS_EVERY`].
    fn watch(
        &mut self,
        reaper: &Receiver<Exit>,
        progress: &ProgressSubscriber,
        wake: &Wakeups,
        stop: &AtomicBool,
        tell: &impl Fn(Control),
        ui: &mut dyn Observer,
    ) {
        let notices = crate::process::stop_notices();
        while self.core.clock_exit().is_none() {
            let until = wait_for(self.core.poll_timeout(), PROGRESS_EVERY);
            channel::select! {
                recv(*reaper) -> msg => match msg {
                    Ok((pid, code, at)) => self.core.on_exit(pid, code, at, now()),
                    Err(_) => break,
                },
                recv(notices) -> _ => {}
                default(until) => {}
            }
            self.look(progress, wake, ui);
            if stop.load(Ordering::SeqCst) {
                if !self.core.interrupted() {
                    ui.interrupted();
                }
                self.core.on_stop_signal(now());
            }
            self.carry_out(&tell, ui);
        }
    }

    /// Time has passed: the core's deadlines, the clock's beat, its newest progress.
    fn look(&mut self, progress: &ProgressSubscriber, wake: &Wakeups, ui: &mut dyn Observer) {
        self.core.on_tick(now());
        self.core.on_clock_beat(wake.clock_beat(), now());
        let mut newest = None;
        while let Ok(Some(p)) = progress.receive() {
            newest = Some(p.0);
        }
        if let Some(p) = newest {
            self.core
                .on_progress(p.step, Nanos::from_ns(p.first_tick_ns));
            ui.progress(&p);
        }
    }

    /// The clock is gone: waits, as the core says, for every other process to exit.
    fn wind_down(&mut self, reaper: &Receiver<Exit>, tell: &impl Fn(Control)) {
        loop {
            let until = match self.core.wind_down(now()) {
                WindDown::Done => return,
                WindDown::Wait { until } => until,
            };
            self.carry_out(tell, &mut Quiet);
            let wait = Duration::from_nanos(until.since(now()));
            if let Ok((pid, code, at)) = reaper.recv_timeout(wait) {
                self.core.on_exit(pid, code, at, now());
            }
        }
    }
}

/// A run that never started: its iceoryx2 files and its run directory go (the
/// directory was new or empty: `create_run_dir`), so nothing half-made is left.
fn abandon(run: &str, out: &Path, timeouts: &Timeouts) {
    let _ = transport::leave(cleanup(Leaving::Supervisor), run, timeouts.cleanup);
    let _ = std::fs::remove_dir_all(out);
}

/// Runs `scenario` as separate processes into the new directory `opts.out`, showing it
/// to `ui`.
pub fn run(scenario: &Scenario, opts: &RunOptions, ui: &mut dyn Observer) -> Result<RunReport> {
    let run = opts
        .run
        .clone()
        .unwrap_or_else(|| default_run_name(&scenario.name));
    transport::check_run_name(&run)?;
    private_files();
    let config = transport::config(&run)?;
    let bridge_exe = checks::check(scenario, opts, &run, &config)?;
    let initial = init::initial_state(scenario)?;
    let (held, scenario_file) = make_run_dir(scenario, opts, &initial)?;
    // A crashed earlier run of the same name may have left resources.
    transport::cleanup_run(&run)?;
    let stop = crate::process::stop_flag();
    let node = transport::node(&config, "supervisor")?;
    transport::private_global_mgmt(&config);
    let opened = Services::open(&node, &run, Sizes::of(scenario)).and_then(|services| {
        let progress = services
            .progress
            .subscriber_builder()
            .create()
            .map_err(ipc("progress subscriber"))?;
        let to_clock = services.control_publisher()?;
        Ok((services, progress, to_clock))
    });
    let (services, progress, to_clock) = match opened {
        Ok(opened) => opened,
        Err(e) => {
            // Refused (a wake-up page another user made, say): the node's files and
            // the new run directory go with it, nothing half-made is left.
            drop(node);
            abandon(&run, &opts.out, &opts.timeouts);
            return Err(e);
        }
    };
    let mut sup = Supervision::new(scenario, opts, &run, &scenario_file);
    sup.bridge_exe = bridge_exe;
    let token = sup.token;
    let tell = |c: Control| {
        if let Ok(loan) = to_clock.loan_uninit() {
            let m = ControlMessage {
                token,
                sender: std::process::id(),
                ..ControlMessage::from(c)
            };
            let _ = loan.write_payload(WireControl(m)).send();
            services.wake.wake_gatherer();
        }
    };
    if let Err(e) = sup.start() {
        // The ones started were SIGKILLed: reap them, then remove what they left.
        for _ in 0..sup.core.processes().count() {
            // SAFETY: waitpid on our own children; no status wanted.
            unsafe { libc::waitpid(-1, std::ptr::null_mut(), libc::WNOHANG) };
        }
        drop((progress, to_clock, services, node));
        abandon(&run, &opts.out, &opts.timeouts);
        return Err(e);
    }
    let reaper = spawn_reaper();
    write_pids(&opts.out, &sup.pids)?;
    ui.started(&sup.pids);

    sup.watch(&reaper, &progress, &services.wake, &stop, &tell, ui);
    ui.finished();
    sup.wind_down(&reaper, &tell);
    let agents_gone = sup.core.agents_gone();
    // Respawned pids; a full disk must not hide what the clock reports.
    let _ = write_pids(&opts.out, &sup.pids);
    drop((progress, to_clock, services, node));
    let leftovers = transport::leave(cleanup(Leaving::Supervisor), &run, opts.timeouts.cleanup)?;
    failed_start_or_lost_dir(&sup, &opts.out, &held)?;
    conclude(sup, agents_gone, leftovers)
}

/// The run directory, new, with the resolved scenario (whose path is returned) and the
/// host key of a run over hosts; held open to tell, at the end, whether the path still
/// names it.
fn make_run_dir(
    scenario: &Scenario,
    opts: &RunOptions,
    initial: &[swarmrt_agents::Kinematics],
) -> Result<(RunDirHandle, PathBuf)> {
    create_run_dir(&opts.out)?;
    let held = RunDirHandle::open(&opts.out)?;
    let scenario_file = write_resolved_scenario(&opts.out, scenario, initial)?;
    if opts.hosts != Hosts::One {
        hosts::write_host_key(&opts.out)?;
    }
    Ok((held, scenario_file))
}

/// After the run: an agent that died before the first step fails it (and its directory
/// goes), and so does a run directory that another process moved away meanwhile.
fn failed_start_or_lost_dir(sup: &Supervision, out: &Path, held: &RunDirHandle) -> Result<()> {
    if let Some((id, pid, code)) = sup.core.start_failure() {
        let _ = std::fs::remove_dir_all(out);
        return Err(Error::Fault(format!(
            "agent {id} (pid {pid}) exited with {code} before the run's first step; every process of the run was stopped and its run directory removed"
        )));
    }
    transport::remove_fallback_root();
    if let Some(gone) = held.vanished() {
        return Err(Error::Fault(format!(
            "{gone}: its files are lost, and the run is failed (the processes were stopped as usual)"
        )));
    }
    Ok(())
}
