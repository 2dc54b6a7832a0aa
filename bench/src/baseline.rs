//! The bare iceoryx2 pattern the runtime is measured against: the same services, the
//! same process count and the same wake-ups (the clock ticks a snapshot slice, each
//! agent answers with one sample), and nothing else: no model, no delay queues, no
//! recording, no latency bookkeeping but the clock's step histogram.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use swarmrt_protocol::{flags, AgentState, StateSample, TickEntry, TickHeader, TICK_STOP};
use swarmrt_runtime::process;
use swarmrt_runtime::transport::wake::Wakeups;
use swarmrt_runtime::transport::{self, Services, Sizes};
use swarmrt_runtime::wire::{monotonic_ns, sleep_until_ns, WireEntry, WireSample, WireTick};

/// What a baseline clock measured.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct BaselineResult {
    pub steps: u64,
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub step_p999_us: f64,
    pub step_max_us: f64,
    pub steps_per_s: f64,
    pub misses: u64,
}

impl BaselineResult {
    fn of(h: &Histogram<u64>, steps: u64, wall: f64, misses: u64) -> Self {
        let us = |v: u64| v as f64 / 1000.0;
        BaselineResult {
            steps,
            step_p50_us: us(h.value_at_quantile(0.5)),
            step_p99_us: us(h.value_at_quantile(0.99)),
            step_p999_us: us(h.value_at_quantile(0.999)),
            step_max_us: us(h.max()),
            steps_per_s: steps as f64 / wall,
            misses,
        }
    }
}

fn ipc<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

type States = transport::StateSubscribers;

/// Every agent's first sample (the start-up barrier).
fn wait_for_agents(states: &States, wake: &Wakeups, n: usize) -> Result<Vec<StateSample>> {
    let mut latest = vec![StateSample::default(); n];
    let mut have = vec![false; n];
    let started = std::time::Instant::now();
    while have.iter().any(|h| !h) {
        let seen = wake.gather_seen();
        while let Some(s) = states.receive()? {
            let id = s.state.id as usize;
            if id < n {
                have[id] = true;
                latest[id] = s;
            }
        }
        anyhow::ensure!(
            started.elapsed() < Duration::from_secs(60),
            "baseline agents did not start"
        );
        wake.wait_gather(seen, Duration::from_millis(20));
    }
    Ok(latest)
}

pub fn clock(run: &str, n: usize, steps: u64, realtime: bool, out: &std::path::Path) -> Result<()> {
    transport::raise_fd_limit();
    let config = transport::config(run)?;
    let node = transport::node(&config, "clock")?;
    let services = Services::open(&node, run, Sizes::agents(n))?;
    let states = services.state_subscribers(&node)?;
    let wake = &services.wake;
    let ticks = services.tick_publisher(n)?;
    let mut latest = wait_for_agents(&states, wake, n)?;
    let mut seen = vec![0u64; n];
    let mut h = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)?;
    let dt = 20_000_000u64;
    let t0 = monotonic_ns();
    let mut misses = 0;
    let publish = |step: u64, tick_flags: u32, latest: &[StateSample]| -> Result<u64> {
        let mut loan = ticks.loan_slice_uninit(n).map_err(ipc)?;
        let t = monotonic_ns();
        wake.expect(step, n as u32);
        *loan.user_header_mut() = WireTick(TickHeader {
            step,
            t_published_ns: t,
            flags: tick_flags,
            agents: n as u32,
            ..Default::default()
        });
        let s = loan.write_from_fn(|j| {
            let mut e = TickEntry::from(&latest[j]);
            e.state.flags |= flags::ALIVE;
            WireEntry(e)
        });
        s.send().map_err(ipc)?;
        wake.wake_all();
        Ok(t)
    };
    for k in 0..steps {
        if realtime {
            sleep_until_ns(t0 + k * dt);
        }
        let published = publish(k, 0, &latest)?;
        let deadline = t0 + (k + 1) * dt;
        let mut last = published;
        loop {
            let woken = wake.gather_seen();
            while let Some(s) = states.receive()? {
                let id = s.state.id as usize;
                if id < n && s.state.step > seen[id] {
                    seen[id] = s.state.step;
                    latest[id] = s;
                    last = monotonic_ns();
                }
            }
            if seen.iter().all(|&s| s > k) {
                h.saturating_record(last - published);
                break;
            }
            let now = monotonic_ns();
            if realtime && now >= deadline {
                misses += seen.iter().filter(|&&s| s <= k).count() as u64;
                break;
            }
            let wait = if realtime {
                Duration::from_nanos(deadline - now)
            } else {
                Duration::from_millis(20)
            };
            wake.wait_gather(woken, wait);
        }
    }
    let wall = (monotonic_ns() - t0) as f64 / 1e9;
    publish(steps, TICK_STOP, &latest)?;
    let result = BaselineResult::of(&h, steps, wall, misses);
    std::fs::write(out, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

pub fn agent(run: &str, n: usize, id: u32) -> Result<()> {
    let config = transport::config(run)?;
    let node = transport::node(&config, &format!("agent-{id}"))?;
    let services = Services::open(&node, run, Sizes::agents(n))?;
    let ticks = services.tick_subscriber()?;
    let wake = &services.wake;
    let mut seen_tick = wake.current();
    let states = services.state_publisher(&node, id)?;
    let send = |step: u64| -> Result<()> {
        let w = WireSample(StateSample {
            state: AgentState {
                id,
                flags: flags::VALID,
                step,
                ..Default::default()
            },
            ..Default::default()
        });
        states
            .loan_uninit()
            .map_err(ipc)?
            .write_payload(w)
            .send()
            .map_err(ipc)?;
        Ok(())
    };
    send(0)?;
    wake.wake_gatherer();
    let mut got = false;
    let started = std::time::Instant::now();
    let mut last_tick = std::time::Instant::now();
    loop {
        anyhow::ensure!(
            last_tick.elapsed() < Duration::from_secs(5),
            "baseline clock gone"
        );
        wake.wait(seen_tick, Duration::from_millis(100));
        seen_tick = wake.current();
        let mut newest = None;
        while let Some(t) = ticks.receive().map_err(ipc)? {
            newest = Some(t.user_header().0);
        }
        match newest {
            Some(h) if h.flags & TICK_STOP != 0 => return Ok(()),
            Some(h) => {
                got = true;
                last_tick = std::time::Instant::now();
                send(h.step + 1)?;
                wake.arrived(h.step);
            }
            None if !got => {
                last_tick = std::time::Instant::now();
                send(0)?;
                wake.wake_gatherer();
                anyhow::ensure!(
                    started.elapsed() < Duration::from_secs(60),
                    "no baseline clock"
                );
            }
            None => {}
        }
    }
}

/// Runs the bare pattern with `n` agent processes for `steps` steps, realtime or fast,
/// and reads back what its clock measured.
pub fn baseline(n: usize, realtime: bool, steps: u64, work: &Path) -> Result<BaselineResult> {
    let exe = std::env::current_exe()?;
    let run = format!(
        "base-{n}-{}-{}",
        if realtime { "rt" } else { "fast" },
        std::process::id()
    );
    swarmrt_runtime::transport::raise_fd_limit();
    swarmrt_runtime::transport::cleanup_run(&run)?;
    let out = work.join(format!("{run}.json"));
    let mut pids = vec![process::spawn_args(
        &exe,
        &[
            "baseline-clock".into(),
            "--run".into(),
            run.clone(),
            "--agents".into(),
            n.to_string(),
            "--steps".into(),
            steps.to_string(),
            "--out".into(),
            out.display().to_string(),
        ]
        .into_iter()
        .chain(realtime.then(|| "--realtime".to_string()))
        .collect::<Vec<_>>(),
    )?];
    for id in 0..n {
        pids.push(process::spawn_args(
            &exe,
            &[
                "baseline-agent".into(),
                "--run".into(),
                run.clone(),
                "--agents".into(),
                n.to_string(),
                "--id".into(),
                id.to_string(),
            ],
        )?);
    }
    let reaper_rx = process::spawn_reaper();
    let mut left = pids.len();
    while left > 0 {
        let (pid, code, _) = reaper_rx
            .recv_timeout(Duration::from_secs(120))
            .context("baseline hung")?;
        anyhow::ensure!(code == 0, "baseline process {pid} exited with {code}");
        left -= 1;
    }
    swarmrt_runtime::transport::finish_run(&run, Duration::from_secs(1))?;
    let text = std::fs::read_to_string(&out)?;
    let _ = std::fs::remove_file(&out);
    Ok(serde_json::from_str(&text)?)
}
