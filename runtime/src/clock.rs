//! The clock process: a thin shell that runs a [`ClockCore`] over iceoryx2.
//!
//! It waits where the core says, hands it every state sample and control message with
//! the time it arrived, publishes the ticks it asks for, and carries out its actions:
//! kills go to the OS, rows and events to the recorder thread (the step loop does no
//! file I/O), progress to the supervisor.

use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Duration;

use iceoryx2::port::{publisher::Publisher, subscriber::Subscriber};
use swarmrt_protocol::{
    event::Event, timeouts::ns, Action, ClockConfig, ClockCore, Control, Nanos, Poll, Signal,
    SignalMessage,
};
use swarmrt_record::timeline::TimelineStep;
use swarmrt_record::{Detection, Latency, ProcessReport, Recorder, RunEnd, RunWriter, Summary};
use swarmrt_scenario::{init, Mode, Scenario};

pub use crate::options::{ClockOptions, ClockSettings};

use crate::error::{Error, Result};
use crate::probe::{Probe, ProbeReport};
use crate::process::{pid_gone, private_files, stop_flag, token};
use crate::transport::wake::Wakeups;
use crate::transport::{self, ipc, Services, Sizes, StateSubscribers, Svc};
use crate::wire::{
    now, sleep_until_ns, wait_for, WireControl, WireEntry, WireProgress, WireSample, WireSignal,
    WireTick,
};
use iceoryx2::node::Node;

/// The clock's core, measuring into the run's HdrHistograms.
type Core = ClockCore<Latency>;

/// The clock's ports.
struct Ports {
    states: StateSubscribers,
    /// The other hosts' states, through the bridge.
    bridged: Subscriber<Svc, WireSample, ()>,
    control: Subscriber<Svc, WireControl, ()>,
    bridge_control: Subscriber<Svc, WireControl, ()>,
    ticks: Publisher<Svc, [WireEntry], WireTick>,
    progress: Publisher<Svc, WireProgress, ()>,
    /// To the bridge: signals for agents on other hosts.
    signals: Publisher<Svc, WireSignal, ()>,
}

impl Ports {
    fn open(node: &Node<Svc>, services: &Services, agents: usize) -> Result<Self> {
        Ok(Ports {
            states: services.state_subscribers(node)?,
            bridged: services.bridge_state_subscriber(agents)?,
            control: services.control_subscriber()?,
            bridge_control: services
                .bridge_control
                .subscriber_builder()
                .create()
                .map_err(ipc("bridge-control subscriber"))?,
            ticks: services.tick_publisher(agents)?,
            progress: services
                .progress
                .publisher_builder()
                .create()
                .map_err(ipc("progress publisher"))?,
            signals: services
                .signal
                .publisher_builder()
                .create()
                .map_err(ipc("signal publisher"))?,
        })
    }

    /// Feeds everything waiting in the subscribers to the core. The states are stamped
    /// with the time the clock looked, once: they were all in by then (the last one in
    /// woke it), and the drain's own length is not theirs.
    fn drain(&self, core: &mut Core) -> Result<()> {
        let looked = now();
        while let Some(c) = self.control.receive().map_err(ipc("receive control"))? {
            core.on_control_message(&c.0, now());
        }
        while let Some(c) = self
            .bridge_control
            .receive()
            .map_err(ipc("receive control"))?
        {
            core.on_control_message(&c.0, now());
        }
        while let Some(w) = self.states.receive()? {
            core.on_state(w, looked);
        }
        while let Some(sample) = self.bridged.receive().map_err(ipc("receive state"))? {
            let w = sample.0;
            drop(sample);
            core.on_state(w, looked);
        }
        Ok(())
    }

    /// Publishes the tick the core asked for and wakes the agents, all with one futex
    /// wake-up. The agents of this host in the roster answer it; the last one in wakes
    /// the clock.
    fn publish(&self, core: &mut Core, wake: &Wakeups) -> Result<()> {
        let n = core.config().agents;
        let mut loan = self.ticks.loan_slice_uninit(n).map_err(ipc("loan tick"))?;
        let published = now();
        let header = core.tick_header(published);
        wake.expect(header.step, core.local_answers());
        *loan.user_header_mut() = WireTick(header);
        let sample = loan.write_from_fn(|j| WireEntry(core.tick_entry(j)));
        sample.send().map_err(ipc("send tick"))?;
        wake.wake_all();
        core.published(published);
        Ok(())
    }
}

/// The longest the clock waits in one pass of its loop, so that its beat (the
/// supervisor's watchdog) moves while it waits for agents.
const BEAT_EVERY: Duration = Duration::from_millis(100);

/// The clock core of `scenario` as `opts` configure it.
fn core(scenario: &Scenario, opts: &ClockOptions) -> Core {
    let set = &opts.settings;
    let mut cfg = ClockConfig::new(scenario, scenario.hash(), opts.mode, &opts.timeouts);
    if let Some(t) = set.stall_timeout {
        cfg.stall_timeout_ns = ns(t);
    }
    cfg.stall_policy = set.stall_policy;
    cfg.respawn = opts.respawn;
    if let Some(b) = set.budget {
        cfg.budget_ns = ns(b);
    }
    cfg.token = token();
    cfg.pid = std::process::id();
    cfg.timeline = set.trace.is_some();
    cfg.break_on = set.break_on;
    Core::new(cfg)
}

/// Runs the clock of `scenario` to the end (or until stopped) and returns the summary
/// it wrote to `opts.out`. A run that ended early (every agent dead, the run files not
/// writable, agents that never started) still writes its summary, then returns the error.
pub fn run_clock(scenario: &Scenario, opts: &ClockOptions) -> Result<Summary> {
    opts.settings.rt.apply("--priority", "--affinity")?;
    private_files();
    let stop = stop_flag();
    transport::raise_fd_limit();
    let config = transport::config(&opts.run)?;
    let node = transport::node(&config, "clock")?;
    transport::private_global_mgmt(&config);
    let services = Services::open(&node, &opts.run, Sizes::of(scenario))?;
    let ports = Ports::open(&node, &services, scenario.agents)?;
    let (recorder, live) = recorder(scenario, opts)?;
    let mut core = core(scenario, opts);
    let realtime = opts.mode == Mode::Realtime;
    // After the clock's own settings: the probe's threads set their own.
    let probe = (realtime && opts.settings.probe).then(Probe::start);
    let mut kept = Kept::default();
    let mut failure = None;
    let wake = &services.wake;
    loop {
        // The supervisor's watchdog sees each pass; every wait below is bounded, so a
        // clock that is merely waiting still beats.
        wake.beat();
        // Read before draining: whoever wakes the clock after this read makes the wait
        // below return at once.
        let seen = wake.gather_seen();
        take_in(&mut core, &ports, probe.as_ref(), &recorder)?;
        if stop.load(Ordering::SeqCst) {
            core.on_control(Control::Stop, now());
        }
        if let Some(e) = recorder.error().filter(|_| failure.is_none()) {
            // A write error stops the run at once; the record keeps whole steps.
            failure = Some(Error::Fault(format!("cannot write the run files: {e}")));
            core.on_control(Control::Stop, now());
        }
        let poll = core.poll(now());
        let done = poll == Poll::Done;
        // Kills and freezes happen at the step boundary: before the tick goes out.
        for action in core.take_actions() {
            carry_out(action, &recorder, &mut kept, &core, &ports, &opts.out);
        }
        // Before the clock waits or sleeps.
        recorder.flush();
        match poll {
            Poll::Wait { until } => {
                wake.wait_gather(seen, wait_for(Some(until), BEAT_EVERY));
            }
            Poll::Publish { at } => {
                if let Some(at) = at {
                    sleep_until_ns(at.as_ns());
                }
                ports.publish(&mut core, wake)?;
            }
            Poll::FindDead { step } => find_dead(&mut core, step),
            Poll::StartupTimeout { missing } => failure = Some(not_started(&missing, opts)),
            Poll::Done => {}
        }
        for action in core.take_actions() {
            carry_out(action, &recorder, &mut kept, &core, &ports, &opts.out);
        }
        // What these held goes with the next pass's flush, before any wait, or with
        // the recorder's finish.
        if done {
            break;
        }
    }
    // Writing the files takes what it takes: no longer a sign of life to watch.
    wake.set_beat(swarmrt_protocol::supervise::BEAT_FINISHING);
    let probe = probe.map(Probe::stop);
    let summary = finish(core, recorder, opts, failure, probe, kept.law_error);
    if let Some(live) = live {
        live.finish(&opts.out, crate::live::END_PATIENCE);
    }
    summary
}

/// What came since the last pass, into the core: the machine's stalls first (a state
/// late because of one finds it known), then the agents' states and control messages.
fn take_in(
    core: &mut Core,
    ports: &Ports,
    probe: Option<&Probe>,
    recorder: &Recorder,
) -> Result<()> {
    for (start, end) in probe.into_iter().flat_map(Probe::stalls) {
        core.on_machine_stall(Nanos::from_ns(start), Nanos::from_ns(end));
        recorder.stall(start, end);
    }
    ports.drain(core)?;
    if core.before_first_tick() {
        // An agent subscribes to the ticks before it announces itself: every subscriber
        // of tick 0 is connected before that tick goes out. (Later, the send connects a
        // respawned agent's subscriber: one, not N.)
        transport::connect_ticks(&ports.ticks);
    }
    Ok(())
}

/// Agents `missing` never sent their first state.
fn not_started(missing: &[usize], opts: &ClockOptions) -> Error {
    let shown: Vec<String> = missing.iter().take(10).map(|j| j.to_string()).collect();
    Error::Fault(format!(
        "agents {} did not start within {:?} (start them with `swarmrt agent --run {} --id I`)",
        shown.join(", "),
        opts.timeouts.startup,
        opts.run
    ))
}

/// The recorder thread of the run's files, with the files `opts` ask for opened, and
/// the live page's server when there is one (fed by the recorder).
fn recorder(
    scenario: &Scenario,
    opts: &ClockOptions,
) -> Result<(Recorder, Option<crate::live::Live>)> {
    let initial = init::initial_state(scenario)?;
    let writer = RunWriter::create(&opts.out, scenario, &initial)?;
    let (live, tap) = crate::live::start(scenario, opts)?.unzip();
    let tap = tap.map(|t| Box::new(t) as Box<dyn swarmrt_record::tap::Tap>);
    // Holding: the records of one pass of the loop (a drain can explain hundreds of
    // late states) go to the writer thread as one message.
    let recorder = Recorder::spawn_tapped(writer, 256, tap).holding();
    recorder.journal_file(swarmrt_record::journal::header(scenario));
    if opts.mode == Mode::Realtime {
        recorder.misses_file();
    }
    if let Some(window) = opts.settings.trace {
        recorder.timeline(window);
    }
    Ok((recorder, live))
}

/// Writes the latency files and the summary; returns the run's failure, if any.
fn finish(
    core: Core,
    recorder: Recorder,
    opts: &ClockOptions,
    failure: Option<Error>,
    probe: Option<ProbeReport>,
    law_error: Option<String>,
) -> Result<Summary> {
    let failure = failure.or_else(|| core.failure().map(|f| Error::Fault(f.to_string())));
    let latency = core.latency().write(&opts.out, &core.late_states());
    let mut process = report(&core, opts);
    process.probe = probe;
    process.faults.law_error = law_error;
    let summary = recorder.finish(RunEnd {
        engine: format!("run {}", opts.mode.name()),
        controller: opts.controller.clone(),
        completed: core.completed(),
        process: Some(process),
        fault: failure.as_ref().map(|e| e.to_string()),
    });
    // Every file that could not be written is named, in one line: a run that lost its
    // summary must say so, not only what filled the disk first.
    let mut more = Vec::new();
    match &summary {
        Err(e) if !opts.out.join("summary.json").exists() => {
            more.push(format!("no summary.json was written ({e})"))
        }
        Err(e) if failure.is_none() => more.push(format!("cannot write the run files: {e}")),
        _ => {}
    }
    if let Err(e) = latency {
        more.push(format!("cannot write the latency files: {e}"));
    }
    match (failure, summary) {
        (None, Ok(s)) if more.is_empty() => Ok(s),
        (Some(e), _) if more.is_empty() => Err(e),
        (failure, _) => {
            let first = failure.map(|e| e.to_string());
            let all: Vec<String> = first.into_iter().chain(more).collect();
            Err(Error::Fault(all.join("; ")))
        }
    }
}

/// The core's report, with the real-time settings the run was given.
fn report(core: &Core, opts: &ClockOptions) -> ProcessReport {
    let mut report = core.report(&opts.run);
    let rt = &mut report.realtime;
    let own = &opts.settings.rt;
    rt.priority = own.priority;
    rt.agent_priority = opts.agent_rt.priority;
    rt.affinity = own.affinity.as_ref().map(|c| c.to_string());
    rt.agent_affinity = opts.agent_rt.affinity.as_ref().map(|c| c.to_string());
    rt.mlockall = own.mlockall;
    report
}

/// What the shell keeps of the actions it carried out.
struct Kept {
    /// The newest row's gamma, for the progress line.
    gamma: f64,
    /// The run's first law error, in one line, for the summary.
    law_error: Option<String>,
}

impl Default for Kept {
    fn default() -> Self {
        Kept {
            gamma: f64::NAN,
            law_error: None,
        }
    }
}

/// Does what the core asked.
fn carry_out(
    action: Action,
    recorder: &Recorder,
    kept: &mut Kept,
    core: &Core,
    ports: &Ports,
    out: &Path,
) {
    // An agent on another host: its pid means nothing here; its host's bridge signals
    // it. The message goes out before the tick, on the bridge's way in order.
    let remote = |agent: usize, what: Signal| {
        let _ = ports
            .signals
            .send_copy(WireSignal(SignalMessage::new(agent as u32, what)));
    };
    match action {
        Action::Kill { agent, .. } if core.is_remote(agent) => remote(agent, Signal::Kill),
        Action::Freeze { agent, .. } if core.is_remote(agent) => remote(agent, Signal::Freeze),
        Action::Thaw { agent, .. } if core.is_remote(agent) => remote(agent, Signal::Thaw),
        Action::Kill { pid, .. } => signal(pid, libc::SIGKILL),
        Action::Freeze { pid, .. } => signal(pid, libc::SIGSTOP),
        Action::Thaw { pid, .. } => signal(pid, libc::SIGCONT),
        Action::Rows { step, frames } => {
            recorder.step(step, frames);
        }
        Action::Event(mut e) => {
            let step = e.event.step().unwrap_or(0);
            if let Event::LawError {
                agent, pid, error, ..
            } = &mut e.event
            {
                *error = crate::law_error::take(out, *agent, *pid);
                if kept.law_error.is_none() {
                    let what = error.as_deref().map_or_else(
                        || "its traceback is on its own host".to_string(),
                        crate::law_error::headline,
                    );
                    kept.law_error = Some(format!("agent {agent} at step {step}: {what}"));
                }
            }
            recorder.event(e);
        }
        Action::Miss(m) => {
            recorder.miss(m);
        }
        Action::Journal(r) => {
            recorder.journal(r);
        }
        Action::Timeline {
            step,
            published_ns,
            expected,
            answers,
            settled,
        } => {
            recorder.timeline_step(TimelineStep {
                step,
                published_ns,
                expected,
                answers,
                settled,
            });
        }
        Action::TimelineEnd { ended_ns } => {
            recorder.timeline_end(ended_ns);
        }
        Action::StepDone { step } => {
            if let Some(r) = recorder.recorded().last() {
                kept.gamma = r.metrics.gamma;
            }
            let _ = ports
                .progress
                .send_copy(WireProgress(core.progress(step, kept.gamma)));
        }
    }
}

fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: plain syscall; the pid is the one the clock accepted for the agent.
    unsafe { libc::kill(pid as libc::pid_t, sig) };
}

/// Agents that died without anyone to report it (started by hand): their pid is gone.
/// Not iceoryx2's dead-node list: see [`pid_gone`].
fn find_dead(core: &mut Core, step: u64) {
    for (j, pid) in core.suspects(step) {
        if pid_gone(pid) {
            core.on_death(j, step, Detection::PidGone, now());
        }
    }
}
