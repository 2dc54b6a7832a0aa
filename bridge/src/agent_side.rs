//! The bridge on an agent host (host k > 0).
//!
//! Down: Zenoh callbacks hand it the down frames and the clock host's liveliness
//! through one channel. It republishes each tick on its host's tick service as the
//! clock would, with itself as the `clock_pid` and `TICK_BRIDGED` set, and wakes its
//! agents; it carries out signals for its agents. If the clock host's bridge is gone
//! for too long, or says the clock is, it stops its agents with a stop tick. The rules
//! are [`crate::downstream`]'s.
//!
//! Up: a thread waits on the host's state event, sends every state of its agents
//! up, and reports an agent whose process is gone.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam::channel;
use swarmrt_protocol::bridge::linger::{Linger, Lingering};
use swarmrt_protocol::cleanup::{cleanup, Leaving};
use swarmrt_protocol::{Signal, TickEntry, TickHeader, Timeouts, TICK_BRIDGED};
use swarmrt_runtime::process::{pid_gone, private_files, stop_flag};
use swarmrt_runtime::transport::{self, ipc, Services, Sizes};
use swarmrt_runtime::wire::{monotonic_ns, now, wait_for, WireEntry, WireTick};
use swarmrt_runtime::{Error, Result};
use swarmrt_scenario::Scenario;
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::auth::{HostKey, Opener, Sealer};
use crate::claims::{self, Claim};
use crate::downstream::{Downstream, End};
use crate::frame::{Down as DownFrame, StateStamps, Up};
use crate::link::{self, zerr};
use crate::BridgeOptions;

enum Inbound {
    Frame(Vec<u8>),
    ClockHost(bool),
}

/// Each tick's way out as the two clocks read it (b - a), for the states that answer
/// it; a ring of the last steps.
struct TickRaw {
    ring: Vec<(u64, i64)>,
    same_clock: bool,
}

const RING: usize = 64;

impl TickRaw {
    fn get(&self, step: u64) -> i64 {
        let (s, raw) = self.ring[step as usize % RING];
        if s == step {
            raw
        } else {
            0
        }
    }
}

/// What both threads share: the agents' pids (0: unknown or gone) and the tick stamps.
struct Shared {
    pids: Vec<AtomicU32>,
    ticks: Mutex<TickRaw>,
    done: AtomicBool,
}

pub fn run(scenario: &Scenario, opts: &BridgeOptions, key: HostKey) -> Result<()> {
    private_files();
    // A bridge that died holds its ports until someone reaps it (runs turn off
    // iceoryx2's own reaping: it costs O(N²) at start-up), and the services allow one
    // bridge: its successor reaps before it opens them.
    transport::reap_dead_nodes(&transport::config_in(&opts.run, opts.host)?);
    let session = link::session(
        &opts.endpoint,
        opts.zenoh_config.as_deref(),
        opts.timeouts.bridge_connect,
    )?;
    let stop = stop_flag();
    let run = opts.run.clone();
    let own = Claim {
        host: opts.host,
        ids: opts.ids.clone(),
    };
    claims::check_unclaimed(&session, &run, &own, opts.timeouts.bridge_connect, &key)?;
    let _token = claims::declare(&session, &run, &own, &key)?;
    let (tx, rx) = channel::unbounded();
    let frames = tx.clone();
    let _down = session
        .declare_subscriber(link::down_key(&run))
        .callback(move |s| {
            let _ = frames.send(Inbound::Frame(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("down subscriber"))?;
    let (r, k) = (run.clone(), key.clone());
    let _clock_host = session
        .liveliness()
        .declare_subscriber(format!("swarmrt/{run}/bridge/0/**"))
        .history(true)
        .callback(move |s| {
            // Only the run's own clock-host bridge: a token without the key is no news.
            if let Some(Ok(_)) = claims::parse(&r, s.key_expr().as_str(), &k) {
                let _ = tx.send(Inbound::ClockHost(s.kind() == SampleKind::Put));
            }
        })
        .wait()
        .map_err(zerr("liveliness subscriber"))?;

    let n = scenario.agents;
    let shared = Arc::new(Shared {
        pids: (0..n).map(|_| AtomicU32::new(0)).collect(),
        ticks: Mutex::new(TickRaw {
            ring: vec![(u64::MAX, 0); RING],
            same_clock: false,
        }),
        done: AtomicBool::new(false),
    });
    let up = {
        let (opts, shared) = (opts.clone(), shared.clone());
        let sizes = Sizes::of(scenario);
        let up_pub = link::publisher(&session, link::up_key(&run, opts.host))?;
        let sealer = Sealer::new(key.clone());
        std::thread::Builder::new()
            .name("bridge-up".into())
            .spawn(move || up_loop(sizes, &opts, &up_pub, &shared, sealer))
            .map_err(Error::Io)?
    };
    let result = down_loop(scenario, opts, &rx, &shared, &stop, Opener::new(key));
    shared.done.store(true, Ordering::SeqCst);
    let up_result = up
        .join()
        .unwrap_or_else(|_| Err(Error::Fault("bridge-up panicked".into())));
    drop((_down, _clock_host, _token, session));
    // The last process of this host out removes its files.
    let rule = cleanup(Leaving::HostProcess { host: opts.host });
    let _ = transport::leave(rule, &opts.run, opts.timeouts.cleanup);
    result.and(up_result)
}

/// While no frame comes, how often the down side connects this host's new tick
/// subscribers (agents starting or respawned), so that the first tick after them does
/// not do it on its way.
const CONNECT_EVERY: Duration = Duration::from_millis(100);

/// Zenoh → iceoryx2: ticks and signals, by the rules of [`Downstream`].
fn down_loop(
    scenario: &Scenario,
    opts: &BridgeOptions,
    rx: &channel::Receiver<Inbound>,
    shared: &Shared,
    stop: &AtomicBool,
    opener: Opener,
) -> Result<()> {
    let n = scenario.agents;
    let config = transport::config_in(&opts.run, opts.host)?;
    let node = transport::node(&config, "bridge-down")?;
    transport::private_global_mgmt(&config);
    let services = Services::open_in(&node, &opts.run, opts.host, Sizes::of(scenario))?;
    let mut shell = DownShell {
        core: Downstream::new(opts.ids.clone(), n, scenario.hash(), &opts.timeouts),
        ticks: services.tick_publisher(n)?,
        services: &services,
        opts,
        shared,
        agents: n,
        me: std::process::id(),
        boot: link::boot_id(),
        opener,
        refused: false,
    };
    let notices = swarmrt_runtime::process::stop_notices();
    let end = loop {
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        // Until a frame, a stop, the rules' next deadline, or the next look for new
        // subscribers.
        let wait = wait_for(shell.core.poll_timeout(), CONNECT_EVERY);
        let end = channel::select! {
            recv(rx) -> inbound => match inbound {
                Ok(Inbound::ClockHost(alive)) => {
                    shell.core.on_clock_host(alive, now());
                    None
                }
                Ok(Inbound::Frame(bytes)) => shell.on_frame(&bytes)?,
                Err(_) => return Ok(()),
            },
            recv(notices) -> _ => None,
            default(wait) => shell.on_idle(),
        };
        if let Some(end) = end {
            break end;
        }
    };
    shell.finish(&end)?;
    match crate::ends::message(&end, opts.host) {
        None => Ok(()),
        Some(m) => Err(Error::Fault(m)),
    }
}

/// The down side's shell: republishes ticks, sends signals, waits for the agents.
struct DownShell<'a> {
    core: Downstream,
    ticks: transport::TickPublisher,
    services: &'a Services,
    opts: &'a BridgeOptions,
    shared: &'a Shared,
    agents: usize,
    me: u32,
    boot: u64,
    opener: Opener,
    /// A refused frame was reported (once is enough).
    refused: bool,
}

impl DownShell<'_> {
    fn on_frame(&mut self, bytes: &[u8]) -> Result<Option<End>> {
        let bytes = match self.opener.open(0, bytes) {
            Ok(frame) => frame,
            Err(e) => {
                if !std::mem::replace(&mut self.refused, true) {
                    eprintln!(
                        "bridge: host {}: {e} on the run's down key; refused",
                        self.opts.host
                    );
                }
                return Ok(None);
            }
        };
        match DownFrame::decode(bytes).map_err(|e| Error::Fault(e.to_string()))? {
            DownFrame::Tick {
                header,
                stamps,
                entries,
            } => {
                self.publish(
                    header,
                    &entries,
                    stamps.bridge_in_ns,
                    stamps.boot == self.boot,
                )?;
                Ok(self.core.after_tick(header))
            }
            DownFrame::Signal(s) => {
                let j = s.agent as usize;
                let pid = self
                    .shared
                    .pids
                    .get(j)
                    .map_or(0, |p| p.load(Ordering::SeqCst));
                if let Some((pid, signal)) = self.core.signal(j, pid, s.signal()) {
                    let sig = match signal {
                        Signal::Kill => libc::SIGKILL,
                        Signal::Freeze => libc::SIGSTOP,
                        Signal::Thaw => libc::SIGCONT,
                    };
                    // SAFETY: plain syscall, to the process that sent agent j's states.
                    unsafe { libc::kill(pid as libc::pid_t, sig) };
                }
                Ok(None)
            }
            DownFrame::Stop => Ok(Some(self.core.on_clock_gone())),
        }
    }

    fn on_idle(&mut self) -> Option<End> {
        // This host's agents subscribe before they announce themselves: connect them
        // while idle, not on the first tick's critical path.
        transport::connect_ticks(&self.ticks);
        self.core.on_idle(now())
    }

    /// Republishes a tick as this host's clock would. `bridge_in_ns`: the clock host's
    /// bridge's in-stamp of it (0: none). The tick's way out is stored before the tick
    /// goes out: an agent may answer at once.
    fn publish(
        &self,
        mut header: TickHeader,
        entries: &[TickEntry],
        bridge_in_ns: u64,
        same_clock: bool,
    ) -> Result<()> {
        header.clock_pid = self.me;
        header.flags |= TICK_BRIDGED;
        let mut loan = self
            .ticks
            .loan_slice_uninit(self.agents)
            .map_err(ipc("loan tick"))?;
        *loan.user_header_mut() = WireTick(header);
        let sample = loan.write_from_fn(|j| WireEntry(entries.get(j).copied().unwrap_or_default()));
        // This host's agents in the roster answer it; the last of them wakes `up_loop`.
        let wake = &self.services.wake;
        wake.expect(header.step, self.core.answers(entries));
        let out = monotonic_ns();
        if bridge_in_ns != 0 {
            if let Ok(mut t) = self.shared.ticks.lock() {
                t.ring[header.step as usize % RING] =
                    (header.step, out as i64 - bridge_in_ns as i64);
                t.same_clock = same_clock;
            }
        }
        sample.send().map_err(ipc("send tick"))?;
        wake.wake_all();
        Ok(())
    }

    /// How the bridge ends: a stop tick for the agents if the rules say so, then
    /// (after any stop tick) a wait for them to exit.
    fn finish(&self, end: &End) -> Result<()> {
        if end.stops_agents() {
            self.publish(self.core.stop_tick(), &[], 0, false)?;
        }
        if end.stops_agents() || *end == End::Finished {
            wait_for_agents(&self.opts.ids, self.shared, &self.opts.timeouts);
        }
        Ok(())
    }
}

/// How often the bridge looks whether this host's agents still exist: they are not its
/// children, so their exits wake nothing. Also the up loop's longest wait for states.
const AGENTS_LOOK_EVERY: Duration = Duration::from_millis(50);

/// How often, after a stop tick, the bridge looks whether its agents have exited.
const EXIT_LOOK_EVERY: Duration = Duration::from_millis(10);

/// After a stop tick: until every agent seen on this host has exited, as long as
/// [`Linger`] says.
fn wait_for_agents(ids: &Range<usize>, shared: &Shared, timeouts: &Timeouts) {
    let linger = Linger::new(now(), timeouts);
    loop {
        let left = ids
            .clone()
            .filter(|&j| {
                let pid = shared.pids[j].load(Ordering::SeqCst);
                pid != 0 && !pid_gone(pid)
            })
            .count();
        match linger.on_look(now(), left) {
            Lingering::Wait { until } => std::thread::sleep(wait_for(Some(until), EXIT_LOOK_EVERY)),
            Lingering::Done | Lingering::GaveUp { .. } => return,
        }
    }
}

/// iceoryx2 → Zenoh: this host's agents' states, and their deaths.
fn up_loop(
    sizes: Sizes,
    opts: &BridgeOptions,
    up: &zenoh::pubsub::Publisher<'static>,
    shared: &Shared,
    mut sealer: Sealer,
) -> Result<()> {
    let config = transport::config_in(&opts.run, opts.host)?;
    let node = transport::node(&config, "bridge-up")?;
    transport::private_global_mgmt(&config);
    let services = Services::open_in(&node, &opts.run, opts.host, sizes)?;
    let states = services.state_subscribers(&node)?;
    let mut put = |u: Up| {
        up.put(sealer.seal(u.encode(), now()))
            .wait()
            .map_err(zerr("put"))
    };
    let mut last_check = Instant::now();
    while !shared.done.load(Ordering::SeqCst) {
        let seen = services.wake.gather_seen();
        while let Some(w) = states.receive()? {
            let bridge_in_ns = monotonic_ns();
            let j = w.state.id as usize;
            if !opts.ids.contains(&j) {
                continue;
            }
            shared.pids[j].store(w.pid, Ordering::SeqCst);
            let (tick_raw_ns, same_clock) = match shared.ticks.lock() {
                Ok(t) if w.t_woke_ns != 0 => (t.get(w.tick), t.same_clock),
                _ => (0, false),
            };
            put(Up::State {
                sample: w,
                stamps: StateStamps {
                    tick_raw_ns,
                    bridge_in_ns,
                    same_clock: u32::from(same_clock),
                    _pad: 0,
                },
            })?;
        }
        // Nobody reaps a hand-started agent: its bridge looks for it.
        if last_check.elapsed() > AGENTS_LOOK_EVERY {
            last_check = Instant::now();
            for j in opts.ids.clone() {
                let pid = shared.pids[j].load(Ordering::SeqCst);
                if pid != 0 && pid_gone(pid) {
                    shared.pids[j].store(0, Ordering::SeqCst);
                    put(Up::Gone {
                        agent: j as u32,
                        pid,
                    })?;
                }
            }
        }
        services.wake.wait_gather(seen, AGENTS_LOOK_EVERY);
    }
    Ok(())
}
