//! The bridge on the clock's host (host 0).
//!
//! Down: it waits on the tick wake-up like an agent, and sends each newest tick (after
//! the clock's signals for other hosts, so a kill lands before the tick it precedes)
//! on the down key. If the clock's process is gone, it tells the other hosts to stop.
//!
//! Up: Zenoh callbacks hand it the other hosts' frames and the bridges' liveliness
//! tokens through one channel; one thread republishes the states on the clock's state
//! service and turns a lost token into `Control::Partitioned` for that host's agents.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam::channel::{self, Receiver, RecvTimeoutError};
use swarmrt_protocol::bridge::clock_watch::{ClockWatch, Watch};
use swarmrt_protocol::bridge::linger::{Linger, Lingering};
use swarmrt_protocol::cleanup::{cleanup, Leaving};
use swarmrt_protocol::{Control, ControlMessage, StateSample, TickEntry, Timeouts, TICK_STOP};
use swarmrt_runtime::process::{pid_gone, private_files, stop_flag, token};
use swarmrt_runtime::transport::wake::Wakeups;
use swarmrt_runtime::transport::{self, ipc, ControlPublisher, Services, Sizes, StatePublisher};
use swarmrt_runtime::wire::{self, now, wait_for, WireControl, WireSample};
use swarmrt_runtime::{Error, Result};
use swarmrt_scenario::Scenario;
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::auth::{HostKey, Opener, Sealer};
use crate::claims::{self, Claim, Claims};
use crate::frame::{Down, StateStamps, TickStamps, Up};
use crate::link::{self, zerr};
use crate::upstream::{gone, partitioned, rejoined, Admission, Upstream};
use crate::BridgeOptions;

/// What the Zenoh callbacks hand the up thread.
enum Inbound {
    Frame {
        host: u32,
        bytes: Vec<u8>,
    },
    Claimed(Claim),
    Unclaimed(Claim),
    /// A claim whose tag is not the run's host key's: refused.
    Forged(Claim),
}

/// How long the bridge waits for its up thread at the end, before it ends without it
/// ...
const UP_JOIN: Duration = Duration::from_secs(1);

/// ... looking this often whether it has finished (a thread's end wakes nobody), and
/// how often the linger after the stop looks whether the other hosts' claims are gone.
const LOOK_EVERY: Duration = Duration::from_millis(5);

/// How soon each loop notices its flag (a signal sets the down loop's, the down loop's
/// end the up loop's; neither wakes them).
const STOP_LATENCY: Duration = Duration::from_millis(50);

pub fn run(scenario: &Scenario, opts: &BridgeOptions, key: HostKey) -> Result<()> {
    private_files();
    // A bridge that died holds its ports until someone reaps it (runs turn off
    // iceoryx2's own reaping: it costs O(N²) at start-up), and the services allow one
    // bridge: its successor reaps before it opens them.
    transport::reap_dead_nodes(&transport::config_in(&opts.run, 0)?);
    let session = link::session(
        &opts.endpoint,
        opts.zenoh_config.as_deref(),
        opts.timeouts.bridge_connect,
    )?;
    if let Some(path) = &opts.endpoint_file {
        write_endpoint(path, &link::listening_endpoint(&opts.endpoint)?)?;
    }
    let stop = stop_flag();
    let run = opts.run.clone();
    let claims = Arc::new(Mutex::new(Claims::default()));
    let (tx, rx) = channel::unbounded();
    let own = Claim {
        host: 0,
        ids: opts.ids.clone(),
    };
    let _token = claims::declare(&session, &run, &own, &key)?;
    let (_up, _bridges) = subscribe(&session, &run, &key, tx)?;

    let done = Arc::new(AtomicBool::new(false));
    let up = {
        let (scenario, opts, claims, done) =
            (scenario.clone(), opts.clone(), claims.clone(), done.clone());
        let opener = Opener::new(key.clone());
        std::thread::Builder::new()
            .name("bridge-up".into())
            .spawn(move || up_loop(&scenario, &opts, &rx, &claims, &done, opener))
            .map_err(Error::Io)?
    };
    let result = down_loop(scenario, opts, &session, &claims, &stop, Sealer::new(key));
    done.store(true, Ordering::SeqCst);
    let result = result.and(join_up(up));
    drop((_up, _bridges, _token, session));
    // Removes this host's files if it is the last process out (a bridge with no
    // run); with a supervisor alive, its node keeps them, and it removes them itself.
    let rule = cleanup(Leaving::HostProcess { host: 0 });
    let _ = transport::leave(rule, &opts.run, Duration::ZERO);
    result
}

/// Writes where the bridge listens to `path`: a new file, never one (or a symlink)
/// already there.
fn write_endpoint(path: &std::path::Path, endpoint: &str) -> Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)?
        .write_all(format!("{endpoint}\n").as_bytes())?;
    Ok(())
}

/// The other hosts' frames and their bridges' claims, each into `tx`; they come as
/// long as the two subscribers live.
fn subscribe(
    session: &zenoh::Session,
    run: &str,
    key: &HostKey,
    tx: channel::Sender<Inbound>,
) -> Result<(zenoh::pubsub::Subscriber<()>, zenoh::pubsub::Subscriber<()>)> {
    let frames = tx.clone();
    let up = session
        .declare_subscriber(link::up_all(run))
        .callback(move |s| {
            if let Some(host) = link::host_of_up_key(s.key_expr().as_str()) {
                let bytes = s.payload().to_bytes().into_owned();
                let _ = frames.send(Inbound::Frame { host, bytes });
            }
        })
        .wait()
        .map_err(zerr("up subscriber"))?;
    let (r, k) = (run.to_string(), key.clone());
    let bridges = session
        .liveliness()
        .declare_subscriber(claims::tokens(run))
        .history(true)
        .callback(move |s| {
            let inbound = match (claims::parse(&r, s.key_expr().as_str(), &k), s.kind()) {
                (Some(Ok(c)), _) if c.host == 0 => None,
                (Some(Ok(c)), SampleKind::Put) => Some(Inbound::Claimed(c)),
                (Some(Ok(c)), SampleKind::Delete) => Some(Inbound::Unclaimed(c)),
                (Some(Err(c)), SampleKind::Put) => Some(Inbound::Forged(c)),
                _ => None,
            };
            if let Some(i) = inbound {
                let _ = tx.send(i);
            }
        })
        .wait()
        .map_err(zerr("liveliness subscriber"))?;
    Ok((up, bridges))
}

/// The up thread sees `done` within `STOP_LATENCY`, unless the clock is gone and it waits on the
/// clock's full queue for good: then the process ends without it (and its node with the
/// process).
fn join_up(up: std::thread::JoinHandle<Result<()>>) -> Result<()> {
    let until = Instant::now() + UP_JOIN;
    while !up.is_finished() && Instant::now() < until {
        std::thread::sleep(LOOK_EVERY);
    }
    if !up.is_finished() {
        return Ok(());
    }
    up.join()
        .unwrap_or_else(|_| Err(Error::Fault("bridge-up panicked".into())))
}

/// Ticks and signals, iceoryx2 → Zenoh.
fn down_loop(
    scenario: &Scenario,
    opts: &BridgeOptions,
    session: &zenoh::Session,
    claims: &Mutex<Claims>,
    stop: &AtomicBool,
    mut sealer: Sealer,
) -> Result<()> {
    let config = transport::config_in(&opts.run, 0)?;
    let node = transport::node(&config, "bridge-down")?;
    let services = Services::open_in(&node, &opts.run, 0, Sizes::of(scenario))?;
    let ticks = services.tick_subscriber()?;
    let signals = services
        .signal
        .subscriber_builder()
        .create()
        .map_err(ipc("signal subscriber"))?;
    let down = link::publisher(session, link::down_key(&opts.run))?;
    let mut put = |d: Down| {
        down.put(sealer.seal(d.encode(), now()))
            .wait()
            .map_err(zerr("put"))
    };
    let boot = link::boot_id();
    let wake = &services.wake;
    let mut seen = wake.current();
    let mut watch = ClockWatch::new(now(), &opts.timeouts);
    loop {
        // Until the watch's next deadline, and at most the stop flag's latency.
        wake.wait(seen, wait_for(watch.poll_timeout(), STOP_LATENCY));
        seen = wake.current();
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        while let Some(s) = signals.receive().map_err(ipc("receive signal"))? {
            put(Down::Signal(s.0))?;
        }
        let mut newest = None;
        while let Some(t) = ticks.receive().map_err(ipc("receive tick"))? {
            newest = Some(t);
        }
        let Some(tick) = newest else {
            if let Some(clock_pid) = unticked(&mut watch, &services, &opts.run)? {
                put(Down::Stop)?;
                linger(claims, &opts.timeouts);
                return Err(Error::Fault(format!(
                    "the clock (process {clock_pid}) is gone; the other hosts were told to stop"
                )));
            }
            continue;
        };
        let bridge_in = now();
        let header = tick.user_header().0;
        let entries: Vec<TickEntry> = wire::entries(tick.payload()).to_vec();
        drop(tick);
        watch.on_tick(header.clock_pid, bridge_in);
        put(Down::Tick {
            header,
            stamps: TickStamps {
                bridge_in_ns: bridge_in.as_ns(),
                boot,
            },
            entries,
        })?;
        if header.flags & TICK_STOP != 0 {
            linger(claims, &opts.timeouts);
            return Ok(());
        }
    }
}

/// No tick came by now: the watch's verdict, checked against the machine. An error if
/// the run has no clock; the clock's process if it is gone.
fn unticked(watch: &mut ClockWatch, services: &Services, run: &str) -> Result<Option<u32>> {
    match watch.on_idle(now()) {
        Watch::CheckRun { waited_ns } if !services.has_ticker() => Err(Error::Fault(format!(
            "no clock for run `{run}` after {:.0} s (start it with `swarmrt run --remote`, or check --run)",
            waited_ns as f64 / 1e9
        ))),
        Watch::CheckClock { clock_pid, .. } if pid_gone(clock_pid) => Ok(Some(clock_pid)),
        Watch::Wait | Watch::CheckRun { .. } | Watch::CheckClock { .. } => Ok(None),
    }
}

/// After the stop: waits for the other hosts' bridges to end (they do once their
/// agents have), so the stop has reached them before this session closes. The rule is
/// [`Linger`]'s; the claims' ends come on the up thread, which wakes nobody.
fn linger(claims: &Mutex<Claims>, timeouts: &Timeouts) {
    let linger = Linger::new(now(), timeouts);
    loop {
        let left = claims.lock().map_or(0, |c| c.len());
        match linger.on_look(now(), left) {
            Lingering::Wait { until } => std::thread::sleep(wait_for(Some(until), LOOK_EVERY)),
            Lingering::Done | Lingering::GaveUp { .. } => return,
        }
    }
}

/// States and claims, Zenoh → iceoryx2.
fn up_loop(
    scenario: &Scenario,
    opts: &BridgeOptions,
    rx: &Receiver<Inbound>,
    claims: &Mutex<Claims>,
    done: &AtomicBool,
    mut opener: Opener,
) -> Result<()> {
    let config = transport::config_in(&opts.run, 0)?;
    let node = transport::node(&config, "bridge-up")?;
    let services = Services::open_in(&node, &opts.run, 0, Sizes::of(scenario))?;
    let control = services
        .bridge_control
        .publisher_builder()
        .create()
        .map_err(ipc("bridge-control publisher"))?;
    let mut up = UpShell {
        agents: scenario.agents,
        states: services.bridge_state_publisher()?,
        control,
        wake: &services.wake,
        claims,
        token: token().unwrap_or(0),
        rules: Upstream::default(),
    };
    if opts.rejoin {
        up.tell(rejoined(&opts.ids, up.agents));
    }
    while !done.load(Ordering::SeqCst) {
        let inbound = match rx.recv_timeout(STOP_LATENCY) {
            Ok(i) => i,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        match inbound {
            Inbound::Frame { host, bytes } => {
                let frame = opener.open(host, &bytes).map_err(|e| e.to_string());
                match frame.and_then(|f| Up::decode(f).map_err(|e| e.to_string())) {
                    Ok(Up::State { sample, stamps }) => up.on_state(host, sample, stamps)?,
                    Ok(Up::Gone { agent, pid }) => up.on_gone(host, agent, pid),
                    Err(e) => {
                        if up.rules.on_bad_frame(host) {
                            eprintln!("bridge: host {host}: {e}; refused");
                        }
                    }
                }
            }
            Inbound::Claimed(c) => up.on_claimed(c),
            Inbound::Unclaimed(c) => up.on_unclaimed(&c),
            Inbound::Forged(c) => {
                if up.rules.on_bad_frame(c.host) {
                    eprintln!(
                        "bridge: refused a bridge that claims host {}, agents {}..{}, without the run's host key",
                        c.host, c.ids.start, c.ids.end
                    );
                }
            }
        }
    }
    Ok(())
}

/// The up thread's shell around the [`Upstream`] rules: one method per message kind.
struct UpShell<'a> {
    agents: usize,
    states: StatePublisher,
    control: ControlPublisher,
    wake: &'a Wakeups,
    claims: &'a Mutex<Claims>,
    token: u64,
    rules: Upstream,
}

impl UpShell<'_> {
    /// Tells the clock: every message of one event goes out before the clock is woken
    /// once (woken at each, it could take a host's first losses in one step and the
    /// rest in the next).
    fn tell(&self, news: Vec<Control>) {
        for c in news {
            let m = ControlMessage {
                token: self.token,
                sender: std::process::id(),
                ..ControlMessage::from(c)
            };
            let _ = self.control.send_copy(WireControl(m));
        }
        self.wake.wake_gatherer();
    }

    fn on_state(&mut self, host: u32, sample: StateSample, stamps: StateStamps) -> Result<()> {
        let id = sample.state.id;
        let verdict = match self.claims.lock() {
            Ok(claims) => self
                .rules
                .on_state(&claims, host, sample, stamps, self.token, now()),
            Err(_) => Admission::Refuse { report: false },
        };
        match verdict {
            Admission::Pass(sample) => {
                let loan = self.states.loan_uninit().map_err(ipc("loan state"))?;
                loan.write_payload(WireSample(sample))
                    .send()
                    .map_err(ipc("send state"))?;
                self.wake.wake_gatherer();
            }
            Admission::Refuse { report: true } => eprintln!(
                "bridge: host {host} sent a state of agent {id}, which it does not claim; refused"
            ),
            Admission::Refuse { report: false } => {}
        }
        Ok(())
    }

    fn on_gone(&self, host: u32, agent: u32, pid: u32) {
        let dead = self
            .claims
            .lock()
            .ok()
            .and_then(|c| gone(&c, host, agent, pid, now()));
        if let Some(dead) = dead {
            self.tell(vec![dead]);
        }
    }

    fn on_claimed(&self, c: Claim) {
        let n = self.agents;
        let taken = self.claims.lock().map(|mut all| all.add(c.clone()));
        if let Ok(Err(other)) = taken {
            eprintln!(
                "bridge: host {} claims agents {}..{}, which host {} has; its states are refused",
                c.host, c.ids.start, c.ids.end, other.host
            );
        }
        if let Some(j) = c.ids.clone().find(|&j| j >= n) {
            eprintln!(
                "bridge: host {} claims agent {j}, but the run has {n}",
                c.host
            );
        }
    }

    fn on_unclaimed(&self, c: &Claim) {
        let lost = self.claims.lock().ok().and_then(|mut all| all.remove(c));
        self.tell(partitioned(lost, self.agents));
    }
}
