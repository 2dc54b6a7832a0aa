//! The agent process: a thin shell that runs an [`AgentCore`] over iceoryx2.
//!
//! It blocks on the tick event (nothing polls), hands the newest tick to the core,
//! and sends what the core queues. Between ticks it does what [`Idle`] says.

use std::sync::atomic::Ordering;
use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::sample::Sample;
use swarmrt_agents::ControllerFactory;
use swarmrt_protocol::{AgentConfig, AgentCore, Idle, StateSample, TickEntry, TickReply};
use swarmrt_scenario::{init, InputError, Scenario};

pub use crate::options::AgentOptions;

use crate::error::{Error, Result};
use crate::process::{pid_gone, private_files, stop_flag, token, trim_startup_memory};
use crate::transport::wake::Wakeups;
use crate::transport::{self, ipc, Services, Sizes, Svc};
use crate::wire::{entries, monotonic_ns, now, WireEntry, WireSample, WireTick};

/// How an agent process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentEnd {
    /// The clock said stop (end of run or Ctrl-C on `run`).
    Stopped,
    /// SIGINT / SIGTERM to this process.
    Interrupted,
}

/// The `slow` fault: spins (not sleeps) for `d`, as a heavier controller would, so the
/// extra compute competes for the CPU like real work.
fn burn_cpu(d: Duration) {
    let until = monotonic_ns() + d.as_nanos() as u64;
    while monotonic_ns() < until {
        std::hint::spin_loop();
    }
}

/// A tick as the agent process keeps it in its delay queue.
enum ShellTick {
    /// As iceoryx2 delivered it, borrowed: every agent reads the one copy in shared
    /// memory, and the sample goes back to the clock's pool when the queue drops it.
    Borrowed(Sample<Svc, [WireEntry], WireTick>),
    /// The made-up tick of the rehearsal before the run ([`AgentCore::rehearse`]). One
    /// type for both, so the rehearsal runs the very code of the step loop.
    Rehearsal(Vec<TickEntry>),
}

impl AsRef<[TickEntry]> for ShellTick {
    #[inline]
    fn as_ref(&self) -> &[TickEntry] {
        match self {
            ShellTick::Borrowed(tick) => entries(tick.payload()),
            ShellTick::Rehearsal(entries) => entries,
        }
    }
}

/// Sends one sample to the clock, stamped as it leaves. Waking the clock is the
/// caller's: once per tick, not per sample (see [`crate::transport::wake`]).
fn send(publisher: &Publisher<Svc, WireSample, ()>, mut w: StateSample) -> Result<()> {
    let loan = publisher.loan_uninit().map_err(ipc("loan state sample"))?;
    // SAFETY: plain call (the vDSO's getcpu), no arguments.
    let cpu = unsafe { libc::sched_getcpu() };
    w.cpu = u32::try_from(cpu).map_or(0, |c| c + 1);
    w.t_sent_ns = monotonic_ns();
    loan.write_payload(WireSample(w))
        .send()
        .map_err(ipc("send state sample"))?;
    Ok(())
}

/// Runs agent `opts.id` of `scenario` until the clock stops it, with the controller
/// `controllers` makes for it (and a stand-in for the rehearsal before the run).
pub fn run_agent(
    scenario: &Scenario,
    opts: &AgentOptions,
    controllers: &ControllerFactory,
) -> Result<AgentEnd> {
    let id = opts.id;
    let n = scenario.agents;
    if id as usize >= n {
        let expected = format!("must be an agent id in 0..={}", n - 1);
        return Err(InputError::range("--id", id, expected).into());
    }
    opts.rt.apply("--priority", "--affinity")?;
    private_files();
    let stop = stop_flag();
    let mut config = if opts.rejoin {
        transport::config_cleaning_in(&opts.run, opts.host)?
    } else {
        transport::config_in(&opts.run, opts.host)?
    };
    let sizes = Sizes::of(scenario);
    transport::size_agent_connections(&mut config, sizes);
    let node = transport::node(&config, &format!("agent-{id}"))?;
    if opts.host != 0 {
        // On another host than the clock's, an agent may make the host's first node
        // (before its bridge, which waits for Zenoh): the counter it makes is private
        // from the start. (On the clock's host the supervisor's node is the first.)
        transport::private_global_mgmt(&config);
    }
    let services = Services::open_in(&node, &opts.run, opts.host, sizes)?;
    // Attach to the ticks before announcing ourselves: a tick sent before a subscriber
    // exists is lost.
    let ticks = services.tick_subscriber()?;
    let publisher = services.state_publisher(&node, id)?;
    let mut shell = Shell {
        opts,
        core: rehearsed_core(scenario, opts, controllers)?,
        controllers,
        scenario,
        publisher: &publisher,
        wake: &services.wake,
        services: &services,
    };
    if let Some(w) = shell.core.announce(now()) {
        shell.announce(w)?;
    }
    let mut seen = shell.wake.current();
    loop {
        // Until the core's next deadline or the next tick: the core says when.
        let now = now();
        let silence = shell.opts.timeouts.agent_clock_silence;
        let until = shell.core.poll_timeout().unwrap_or(now + silence);
        shell
            .wake
            .wait(seen, Duration::from_nanos(until.since(now)));
        // Read the sequence before looking for the tick: a tick published after this
        // read bumps it, so the next wait returns at once.
        seen = shell.wake.current();
        if stop.load(Ordering::SeqCst) {
            return Ok(AgentEnd::Interrupted);
        }
        // Newest tick only: with a buffer of two, an older one is a tick we overslept.
        let mut newest = None;
        while let Some(tick) = ticks.receive().map_err(ipc("receive tick"))? {
            newest = Some(tick);
        }
        let exit = match newest {
            Some(tick) => shell.on_tick(tick)?,
            None => shell.on_idle()?,
        };
        if let Some(exit) = exit {
            return Ok(exit);
        }
    }
}

/// The agent's core at its initial state (or rejoining), rehearsed once.
fn rehearsed_core(
    scenario: &Scenario,
    opts: &AgentOptions,
    controllers: &ControllerFactory,
) -> Result<AgentCore<ShellTick>> {
    let id = opts.id;
    let initial = init::initial_state(scenario)?[id as usize];
    let mut cfg = AgentConfig::new(id, std::process::id(), &opts.timeouts);
    cfg.rejoin = opts.rejoin;
    cfg.token = token().unwrap_or(0);
    let hash = scenario.hash();
    let params = scenario.controller_values(id as usize);
    let law = controllers.make_with(id, &params);
    let core = AgentCore::<ShellTick>::new(scenario, hash, initial, law, cfg);
    trim_startup_memory();
    // After the trim: it pages the step loop's code back in, and only that.
    let entries = ShellTick::Rehearsal(core.rehearsal_entries());
    core.rehearse(entries, controllers.make_with(id, &params).as_mut());
    Ok(core)
}

/// The agent's shell around its core: one method per thing that wakes it.
struct Shell<'a> {
    opts: &'a AgentOptions,
    core: AgentCore<ShellTick>,
    /// For a new controller when the core starts over.
    controllers: &'a ControllerFactory,
    scenario: &'a Scenario,
    publisher: &'a Publisher<Svc, WireSample, ()>,
    wake: &'a Wakeups,
    services: &'a Services,
}

impl Shell<'_> {
    /// An announcement is no answer to a tick: it wakes the clock at once.
    fn announce(&self, w: StateSample) -> Result<()> {
        send(self.publisher, w)?;
        self.wake.wake_gatherer();
        Ok(())
    }

    /// No new tick: announce again, give up waiting for a clock, or notice it is gone.
    fn on_idle(&mut self) -> Result<Option<AgentEnd>> {
        let (id, opts) = (self.opts.id, self.opts);
        match self.core.on_idle(now()) {
            Idle::Wait => {}
            Idle::Announce(w) => self.announce(w)?,
            Idle::StartupTimeout => {
                return Err(Error::Fault(format!(
                    "agent {id}: no tick from a clock within {:?} (is `swarmrt clock --run {}` running?)",
                    opts.timeouts.startup, opts.run
                )))
            }
            Idle::CheckRun { waited_ns } => {
                if !self.services.has_ticker() {
                    let by = if opts.host == 0 {
                        "no clock".to_string()
                    } else {
                        format!("neither a clock nor a bridge of host {}", opts.host)
                    };
                    return Err(Error::Fault(format!(
                        "agent {id}: {by} for run `{}` after {:.0} s (start it with `swarmrt run`, or `swarmrt clock --run {}`, or check --run)",
                        opts.run,
                        waited_ns as f64 / 1e9,
                        opts.run
                    )));
                }
            }
            Idle::CheckClock {
                silent_ns,
                clock_pid,
                bridged,
            } => {
                if clock_pid != 0 && pid_gone(clock_pid) {
                    let what = if bridged {
                        "this host's bridge is gone, and no new one came"
                    } else {
                        "the clock is gone"
                    };
                    return Err(Error::Fault(format!(
                        "agent {id}: {what} (no tick for {} ms and its process {clock_pid} has exited)",
                        silent_ns / 1_000_000
                    )));
                }
            }
        }
        Ok(None)
    }

    /// A tick: perceive, compute and answer it, or stop.
    fn on_tick(&mut self, tick: Sample<Svc, [WireEntry], WireTick>) -> Result<Option<AgentEnd>> {
        let (id, opts) = (self.opts.id, self.opts);
        let woke = now();
        let header = tick.user_header().0;
        if self.core.must_restart(entries(tick.payload())) {
            let params = self.scenario.controller_values(id as usize);
            self.core.restart(self.controllers.make_with(id, &params));
        }
        let reply = self
            .core
            .on_tick(&header, ShellTick::Borrowed(tick), woke, &mut now);
        match reply {
            TickReply::Stop => return Ok(Some(AgentEnd::Stopped)),
            TickReply::WrongScenario => {
                return Err(Error::Fault(format!(
                    "agent {id}: this agent's scenario differs from the clock's (give both the same scenario and flags)"
                )))
            }
            TickReply::Duplicate { owner } => {
                return Err(Error::Fault(format!(
                    "agent {id} of run {} is already running as pid {owner}; this process (pid {}) takes no part",
                    opts.run,
                    std::process::id()
                )))
            }
            TickReply::LawError => self.law_failed(header.step),
            TickReply::Answered | TickReply::Ignored => {}
        }
        self.answer(header.step)
    }

    /// The law failed at the tick of `step`: says so once on stderr and leaves the
    /// traceback for the clock, before the flagged sample goes out. The clock takes
    /// the agent out and kills it; until then it answers nothing.
    fn law_failed(&self, step: u64) {
        let (id, pid) = (self.opts.id, std::process::id());
        let text = self.core.law_error().unwrap_or_default();
        eprintln!(
            "swarmrt: agent {id} (pid {pid}): law error at step {step}, it leaves the run:\n{text}"
        );
        if let Some(out) = &self.opts.out {
            if let Err(e) = crate::law_error::leave(out, id, pid, text) {
                eprintln!(
                    "swarmrt: agent {id}: cannot leave its law error in {}: {e}",
                    out.display()
                );
            }
        }
    }

    /// Sends what the tick of `step` made, after the slow fault's extra compute.
    fn answer(&mut self, step: u64) -> Result<Option<AgentEnd>> {
        let extra_us = self.core.extra_compute_us();
        let out = self.core.outbox();
        if extra_us > 0 && !out.is_empty() {
            burn_cpu(Duration::from_micros(u64::from(extra_us)));
            let computed = monotonic_ns();
            out.iter_mut().for_each(|w| w.t_computed_ns = computed);
        }
        if out.is_empty() {
            return Ok(None);
        }
        for w in out.drain(..) {
            send(self.publisher, w)?;
        }
        // An answer the clock counts on: the last one in wakes it. Any other (a rejoin)
        // wakes it now.
        if self.core.counted() {
            self.wake.arrived(step);
        } else {
            self.wake.wake_gatherer();
        }
        Ok(None)
    }
}
