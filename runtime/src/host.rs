//! The agent process: one agent, woken by the clock's ticks.
//!
//! Each tick carries the swarm snapshot. The agent stores every sample under its own step
//! stamp in its delay queues, runs the very same [`Agent::step`] as the in-process engine,
//! and publishes its next sample. Nothing here polls: it blocks on the tick event.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use swarmrt_agents::{Agent, Controller, DVec3, Kinematics, Sample, SnapshotHistory, StepContext};

use crate::error::{Error, Result};
use crate::init;
use crate::scenario::Scenario;
use crate::transport::{self, ipc, Services, Svc};
use crate::wire::{flags, monotonic_ns, WireSample, TICK_STOP};

/// How an agent process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentExit {
    /// The clock said stop (end of run or Ctrl-C on `run`).
    Stopped,
    /// SIGINT / SIGTERM to this process.
    Interrupted,
}

/// How an agent process behaves.
#[derive(Clone, Debug)]
pub struct AgentOptions {
    pub run: String,
    pub id: u32,
    /// No tick for this long while the clock's node is gone (or dead): exit.
    pub clock_timeout: Duration,
    /// Give up if no clock ever appears within this time.
    pub startup_timeout: Duration,
    /// A respawned agent: resume from the last sample the clock has of it, and rejoin
    /// the roster, instead of starting from the initial state.
    pub rejoin: bool,
}

impl AgentOptions {
    pub fn new(run: &str, id: u32) -> Self {
        AgentOptions {
            run: run.to_string(),
            id,
            clock_timeout: Duration::from_millis(500),
            startup_timeout: Duration::from_secs(60),
            rejoin: false,
        }
    }
}

/// A stable hash of the resolved scenario: every process of a run must agree on it.
pub fn scenario_hash(s: &Scenario) -> u64 {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(s.to_toml().as_bytes());
    u64::from_le_bytes(digest[..8].try_into().unwrap_or([0; 8]))
}

/// Installs SIGINT/SIGTERM handling once per process; returns the flag it sets.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // If a handler is already installed (a library user's), we just never see the flag.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// Gives back what start-up left resident: freed heap (`malloc_trim`), and the pages
/// of code mapped from files (argument parsing, TOML, service set-up) that the step
/// loop never runs. Read-only private file mappings lose nothing: a page the loop does
/// use is faulted back in from the page cache on first touch. Returns the KiB of RSS
/// released (0 where /proc is not readable).
pub fn trim_startup_memory() -> u64 {
    let rss = || {
        std::fs::read_to_string("/proc/self/statm")
            .ok()
            .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
            .unwrap_or(0)
            * 4
    };
    let before = rss();
    // SAFETY: malloc_trim only returns free heap to the kernel.
    unsafe { libc::malloc_trim(0) };
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap_or_default();
    for line in maps.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        // address perms offset dev inode path: code (r-xp) mapped from a file.
        if f.len() < 6 || f[1] != "r-xp" || !f[5].starts_with('/') {
            continue;
        }
        let Some((a, b)) = f[0].split_once('-') else {
            continue;
        };
        let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16)) else {
            continue;
        };
        // SAFETY: the range is one of our own read-only, private file mappings; dropping
        // its pages only makes the next access re-read them from the page cache.
        unsafe { libc::madvise(a as *mut libc::c_void, b - a, libc::MADV_DONTNEED) };
    }
    before.saturating_sub(rss())
}

/// Whether a node named `name` of the run is alive.
fn node_alive(config: &Config, name: &str) -> bool {
    let mut alive = false;
    let _ = Node::<Svc>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            use iceoryx2::node::NodeView;
            if view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
            {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// Runs agent `opts.id` of `scenario` until the clock stops it.
pub fn run_agent(
    scenario: &Scenario,
    opts: &AgentOptions,
    controller: Arc<dyn Controller>,
) -> Result<AgentExit> {
    let n = scenario.agents;
    let id = opts.id;
    if id as usize >= n {
        return Err(crate::InputError::range(
            "--id",
            id,
            format!("must be an agent id in 0..={}", n - 1),
        )
        .into());
    }
    let stop = stop_flag();
    let config = transport::config(&opts.run)?;
    let node = transport::node(&config, &format!("agent-{id}"))?;
    let services = Services::open(&node, &opts.run, n)?;
    // Attach to the ticks before announcing ourselves: an event sent before a listener
    // exists is lost.
    let ticks = services.tick_subscriber()?;
    let tick_ready = Services::listener(&services.tick_ready)?;
    let publisher = services.state_publisher()?;
    let state_ready = Services::notifier(&services.state_ready)?;

    let params = scenario.agent_params()[id as usize];
    let hash = scenario_hash(scenario);
    let initial = init::initial_state(scenario)?[id as usize];
    let mut agent = Agent::new(id, params, scenario.seed);
    let horizon = params.delay_steps(scenario.dt);
    let mut history = SnapshotHistory::new(n, horizon, id);
    let mut own = initial;
    let mut own_sample = Sample {
        step: 0,
        p: own.p,
        v: own.v,
        u: DVec3::ZERO,
    };
    history.push_own(own_sample);
    let mut roster: Vec<u32> = Vec::with_capacity(n);
    trim_startup_memory();

    let send = |sample: &Sample, tick: u64, woke: u64, computed: u64, extra: u32| -> Result<()> {
        let mut wire = WireSample::from_sample(id, sample);
        wire.flags |= extra;
        wire.tick = tick;
        wire.t_woke_ns = woke;
        wire.t_computed_ns = computed;
        let loan = publisher.loan_uninit().map_err(ipc("loan state sample"))?;
        wire.t_sent_ns = monotonic_ns();
        loan.write_payload(wire)
            .send()
            .map_err(ipc("send state sample"))?;
        state_ready.notify().map_err(ipc("notify clock"))?;
        Ok(())
    };

    // Announce step 0, and repeat until the first tick: the clock may start after us.
    // A rejoining agent waits for a tick instead: the run is under way.
    if !opts.rejoin {
        send(&own_sample, 0, 0, 0, 0)?;
    }
    let mut rejoin_flag = 0;
    let started = Instant::now();
    let mut last_tick = Instant::now();
    let mut last_announce = Instant::now();
    let mut got_tick = false;

    loop {
        transport::wait(&tick_ready, Duration::from_millis(100))?;
        if stop.load(Ordering::SeqCst) {
            return Ok(AgentExit::Interrupted);
        }
        // Newest tick only: with a buffer of two, an older one is a tick we overslept.
        let mut newest = None;
        while let Some(tick) = ticks.receive().map_err(ipc("receive tick"))? {
            newest = Some(tick);
        }
        let Some(tick) = newest else {
            if !got_tick {
                if !opts.rejoin && last_announce.elapsed() > Duration::from_millis(100) {
                    send(&own_sample, 0, 0, 0, 0)?;
                    last_announce = Instant::now();
                }
                if started.elapsed() > opts.startup_timeout {
                    return Err(Error::Fault(format!(
                        "agent {id}: no tick from a clock within {:?} (is `swarmrt clock --run {}` running?)",
                        opts.startup_timeout, opts.run
                    )));
                }
            } else if last_tick.elapsed() > opts.clock_timeout && !node_alive(&config, "clock") {
                return Err(Error::Fault(format!(
                    "agent {id}: the clock is gone (no tick for {} ms and its node is not alive)",
                    last_tick.elapsed().as_millis()
                )));
            }
            continue;
        };
        let woke = monotonic_ns();
        last_tick = Instant::now();
        let first_tick = !got_tick;
        got_tick = true;
        let header = *tick.user_header();
        if header.scenario_hash != hash {
            return Err(Error::Fault(format!(
                "agent {id}: this agent's scenario differs from the clock's (give both the same scenario and flags)"
            )));
        }
        if header.flags & TICK_STOP != 0 {
            return Ok(AgentExit::Stopped);
        }
        let k = header.step;
        roster.clear();
        let entries = tick.payload();
        if first_tick && opts.rejoin {
            // Resume from the last sample we published before we died, at this step.
            if let Some(e) = entries.get(id as usize).filter(|e| e.is(flags::VALID)) {
                let last = e.sample();
                own = Kinematics {
                    p: last.p,
                    v: last.v,
                };
                own_sample = Sample {
                    step: k,
                    p: last.p,
                    v: last.v,
                    u: last.u,
                };
            } else {
                own_sample.step = k;
            }
            history.push_own(own_sample);
            rejoin_flag = flags::REJOIN;
        }
        history.push_snapshot(k, |row| {
            for (slot, entry) in row.iter_mut().zip(entries) {
                if entry.is(flags::VALID) && entry.id != id {
                    *slot = entry.sample();
                }
            }
        });
        roster.extend(entries.iter().filter(|e| e.is(flags::ALIVE)).map(|e| e.id));
        drop(tick);
        if own_sample.step > k {
            continue; // a tick we already answered
        }
        // Normally one step; more if we missed ticks (realtime), to stay on the true path.
        while own_sample.step <= k {
            let ctx = StepContext {
                step: own_sample.step,
                dt: scenario.dt,
                reading: scenario.reading,
                noise: scenario.noise.as_ref(),
                roster: &roster,
            };
            let (u, next): (DVec3, Kinematics) =
                agent.step(controller.as_ref(), &ctx, own, &history);
            own = next;
            own_sample = Sample {
                step: own_sample.step + 1,
                p: next.p,
                v: next.v,
                u,
            };
            history.push_own(own_sample);
            send(&own_sample, k, woke, monotonic_ns(), rejoin_flag)?;
            rejoin_flag = 0;
        }
    }
}
