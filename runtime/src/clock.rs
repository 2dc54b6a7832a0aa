//! The clock process: it orchestrates the steps and records the run.
//!
//! Per step k it publishes tick k (the snapshot: every agent's newest sample and the
//! roster), then gathers the agents' step-(k+1) states. How long it waits is the mode:
//! - `lockstep`: until every live agent's state is in (deterministic: equals `simulate`),
//!   ticks paced at dt when the swarm keeps up;
//! - `realtime`: until the next absolute deadline t0 + (k+1)·dt, never longer; a state
//!   not in by then is a deadline miss, and the neighbours perceive the stale sample;
//! - `fast`: lockstep, unpaced.
//!
//! Frames go to the recorder thread; the step loop does no file I/O.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::json;

use crate::engine::kill_step;
use crate::error::{Error, Result};
use crate::host::{scenario_hash, stop_flag};
use crate::init;
use crate::latency::{Latency, Stage};
use crate::metrics::AgentFrame;
use crate::record::{RunWriter, Summary};
use crate::recorder::Recorder;
use crate::scenario::Scenario;
use crate::transport::{self, ipc, Services};
use crate::wire::{
    flags, monotonic_ns, sleep_until_ns, Progress, TickHeader, WireSample, TICK_STOP,
};

/// How the clock paces and waits.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Wait for every live agent; paced at dt when the swarm keeps up. Deterministic.
    Lockstep,
    /// Paced at dt against absolute deadlines; late states are deadline misses.
    Realtime,
    /// Wait for every live agent, unpaced: as fast as the machine allows.
    Fast,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
            Mode::Fast => "fast",
        }
    }
    fn paced(self) -> bool {
        self != Mode::Fast
    }
}

/// How the clock process behaves.
#[derive(Clone, Debug)]
pub struct ClockOptions {
    pub run: String,
    pub mode: Mode,
    /// The run directory (it exists; see [`crate::record::create_run_dir`]).
    pub out: PathBuf,
    /// How long to wait for every agent's first sample.
    pub startup_timeout: Duration,
    /// In lockstep/fast: a step this late makes the clock look for dead nodes.
    pub stall_timeout: Duration,
}

impl ClockOptions {
    pub fn new(run: &str, mode: Mode, out: &Path) -> Self {
        ClockOptions {
            run: run.to_string(),
            mode,
            out: out.to_path_buf(),
            startup_timeout: Duration::from_secs(60),
            stall_timeout: Duration::from_millis(100),
        }
    }
}

/// Realtime: an agent this many steps behind makes the clock look for dead nodes.
const SILENT_STEPS: u64 = 5;

/// How long before a tick's deadline the clock stops listening and sleeps precisely.
const LISTEN_MARGIN_NS: u64 = 300_000;

/// Steps a realtime row may wait for a late sample before it is written without it.
const GRACE: u64 = 50;

/// A published tick awaiting its answers: its step latency is recorded when the last
/// of the agents live at publication has answered. An agent that overslept the tick
/// answers it with its next state (an upper bound: it was late); one that died no
/// longer owes an answer.
struct TickTrack {
    step: u64,
    published: u64,
    /// Agents that still owe an answer.
    owed: Vec<bool>,
    left: usize,
}

impl TickTrack {
    /// Agent j's answer is in; returns whether the tick is now complete.
    fn settle(&mut self, j: usize) -> bool {
        if self.owed.get(j).copied().unwrap_or(false) {
            self.owed[j] = false;
            self.left -= 1;
            return self.left == 0;
        }
        false
    }
}

/// Per-agent bookkeeping of the clock.
struct Roster {
    alive: Vec<bool>,
    /// Steps [from, to) agent j was out of the roster (to = u64::MAX: still out).
    absent: Vec<Vec<(u64, u64)>>,
    pids: Vec<u32>,
    epoch: u64,
    /// When the clock killed agent j (scheduled faults), CLOCK_MONOTONIC ns.
    killed_ns: Vec<Option<u64>>,
}

impl Roster {
    fn live(&self) -> usize {
        self.alive.iter().filter(|a| **a).count()
    }

    /// Whether agent j has a row at step r.
    fn in_row(&self, j: usize, r: u64) -> bool {
        !self.absent[j].iter().any(|&(a, b)| a <= r && r < b)
    }
}

/// What the clock counts of faults, for summary.json.
#[derive(Default)]
struct Faults {
    kills: u64,
    deaths: u64,
    /// Death (kill, or exit seen by the supervisor) → roster update, in ms.
    detection_ms: Vec<f64>,
    respawns: u64,
    rejoins: u64,
}

/// The clock of one run.
struct Clock<'a> {
    scenario: &'a Scenario,
    opts: &'a ClockOptions,
    n: usize,
    last: u64,
    dt_ns: u64,
    latest: Vec<WireSample>,
    /// Samples awaiting their row, keyed by step, per agent.
    pending: Vec<VecDeque<WireSample>>,
    roster: Roster,
    latency: Latency,
    recorder: Recorder,
    next_row: u64,
    rows_lost: u64,
    stop_requested: bool,
    faults: Faults,
    /// Tick k's publish time, for the latency of its answers.
    tick_published_ns: u64,
    /// The step the states being gathered belong to.
    gathering: u64,
    /// The recent ticks and how many of their answers are in.
    ticks: VecDeque<TickTrack>,
    /// When the clock last looked for dead nodes (CLOCK_MONOTONIC ns).
    last_reap_ns: u64,
    gamma: f64,
}

/// Runs the clock of `scenario` to the end (or until stopped) and returns the summary it
/// wrote to `opts.out`.
pub fn run_clock(scenario: &Scenario, opts: &ClockOptions) -> Result<Summary> {
    let stop = stop_flag();
    let n = scenario.agents;
    transport::raise_fd_limit();
    let config = transport::config(&opts.run)?;
    let node = transport::node(&config, "clock")?;
    let services = Services::open(&node, &opts.run, n)?;
    let states = services.state_subscriber()?;
    let state_ready = Services::listener(&services.state_ready)?;
    let tick_pub = services.tick_publisher(n)?;
    let tick_ready = Services::notifier(&services.tick_ready)?;
    let progress = services
        .progress
        .publisher_builder()
        .create()
        .map_err(ipc("progress publisher"))?;

    let initial = init::initial_state(scenario)?;
    let writer = RunWriter::create(&opts.out, scenario, &initial)?;
    let mut clock = Clock {
        scenario,
        opts,
        n,
        last: scenario.steps(),
        dt_ns: (scenario.dt * 1e9).round() as u64,
        latest: vec![WireSample::default(); n],
        pending: vec![VecDeque::new(); n],
        roster: Roster {
            alive: vec![true; n],
            absent: vec![Vec::new(); n],
            pids: vec![0; n],
            epoch: 0,
            killed_ns: vec![None; n],
        },
        faults: Faults::default(),
        latency: Latency::new(n, (scenario.dt * 1e9).round() as u64),
        recorder: Recorder::spawn(writer, 256),
        next_row: 0,
        rows_lost: 0,
        stop_requested: false,
        tick_published_ns: 0,
        gathering: 0,
        ticks: VecDeque::new(),
        last_reap_ns: 0,
        gamma: f64::NAN,
    };
    let hash = scenario_hash(scenario);
    let mut kills: Vec<(u64, usize)> = scenario
        .kills
        .iter()
        .map(|k| (kill_step(k.at, scenario.dt), k.agent))
        .collect();
    kills.sort_unstable();
    let mut kills: VecDeque<(u64, usize)> = kills.into();

    // Startup barrier: every agent has announced its step-0 sample.
    let started = std::time::Instant::now();
    loop {
        clock.drain(&states)?;
        let missing: Vec<usize> = (0..n)
            .filter(|&j| clock.roster.alive[j] && !clock.latest[j].is(flags::VALID))
            .collect();
        if missing.is_empty() {
            break;
        }
        if stop.load(std::sync::atomic::Ordering::SeqCst) || clock.stop_requested {
            return clock.finish(false, 0, 0);
        }
        if started.elapsed() > opts.startup_timeout {
            let shown: Vec<String> = missing.iter().take(10).map(|j| j.to_string()).collect();
            clock.event(json!({"event": "startup_timeout", "missing": missing}));
            let _ = clock.finish(false, 0, 0);
            return Err(Error::Fault(format!(
                "agents {} did not start within {:?} (start them with `swarmrt agent --run {} --id I`)",
                shown.join(", "),
                opts.startup_timeout,
                opts.run
            )));
        }
        transport::wait(&state_ready, Duration::from_millis(20))?;
    }

    let t0 = monotonic_ns();
    let mut completed = true;
    let mut k = 0u64;
    while k <= clock.last {
        // Scheduled kills happen at the step boundary, before tick k: deterministic.
        while kills.front().is_some_and(|&(s, _)| s <= k) {
            if let Some((_, j)) = kills.pop_front() {
                clock.kill(j, k);
            }
        }
        let deadline = t0 + k * clock.dt_ns;
        if opts.mode.paced() {
            // Listen while we wait (a death or a stop is handled at once), then sleep
            // the last stretch with clock_nanosleep for a precise tick.
            loop {
                let now = monotonic_ns();
                if now + LISTEN_MARGIN_NS >= deadline {
                    break;
                }
                transport::wait(
                    &state_ready,
                    Duration::from_nanos(deadline - now - LISTEN_MARGIN_NS),
                )?;
                clock.drain(&states)?;
            }
            sleep_until_ns(deadline);
        }
        clock.publish_tick(&tick_pub, &tick_ready, k, hash, 0)?;
        if opts.mode == Mode::Realtime {
            clock.latency.record(
                Stage::TickJitter,
                clock.tick_published_ns.saturating_sub(deadline),
            );
        }
        // Gather the step-(k+1) states.
        clock.gathering = k + 1;
        let next_deadline = deadline + clock.dt_ns;
        loop {
            clock.drain(&states)?;
            if stop.load(std::sync::atomic::Ordering::SeqCst) || clock.stop_requested {
                break;
            }
            if clock.all_in(k + 1) {
                break;
            }
            let now = monotonic_ns();
            let timeout = match opts.mode {
                Mode::Realtime => {
                    if now >= next_deadline {
                        clock.deadline_missed(k + 1);
                        // An agent silent for several steps may be dead without anyone
                        // to report it (started by hand): ask iceoryx2, but rarely.
                        if clock.silent_for(k + 1, SILENT_STEPS)
                            && now - clock.last_reap_ns > opts.stall_timeout.as_nanos() as u64
                        {
                            clock.last_reap_ns = now;
                            clock.find_dead(&config, k + 1);
                        }
                        break;
                    }
                    Duration::from_nanos((next_deadline - now).min(50_000_000))
                }
                Mode::Lockstep | Mode::Fast => {
                    if now - clock.tick_published_ns > opts.stall_timeout.as_nanos() as u64 {
                        clock.find_dead(&config, k + 1);
                    }
                    Duration::from_millis(20)
                }
            };
            transport::wait(&state_ready, timeout)?;
        }
        if stop.load(std::sync::atomic::Ordering::SeqCst) || clock.stop_requested {
            completed = false;
            break;
        }
        clock.emit_rows(k, false);
        for r in clock.recorder.recorded() {
            clock.gamma = r.metrics.gamma;
        }
        let _ = progress.send_copy(Progress {
            step: k,
            steps: clock.last,
            gamma: clock.gamma,
            misses: clock.latency.total_misses(),
            worst_step_ns: clock.latency.worst_step_ns(),
            live: clock.roster.live() as u32,
        });
        k += 1;
    }
    let wall_ns = monotonic_ns() - t0;
    // Tell the agents to stop, then write everything that is complete.
    clock.publish_tick(&tick_pub, &tick_ready, k, hash, TICK_STOP)?;
    if completed {
        clock.emit_rows(clock.last, true);
    } else {
        // Interrupted: only complete steps, never a torn one.
        clock.emit_rows(k, false);
    }
    let _ = progress.send_copy(Progress {
        step: k.min(clock.last),
        steps: clock.last,
        gamma: clock.gamma,
        misses: clock.latency.total_misses(),
        worst_step_ns: clock.latency.worst_step_ns(),
        live: clock.roster.live() as u32,
    });
    clock.finish(completed, k, wall_ns)
}

impl Clock<'_> {
    /// Takes every state sample waiting in the subscriber.
    fn drain(
        &mut self,
        states: &iceoryx2::port::subscriber::Subscriber<transport::Svc, WireSample, ()>,
    ) -> Result<()> {
        while let Some(sample) = states.receive().map_err(ipc("receive state"))? {
            let w = *sample;
            drop(sample);
            let now = monotonic_ns();
            let j = w.id as usize;
            if w.is(flags::STOP) {
                self.stop_requested = true;
                continue;
            }
            if j >= self.n {
                continue;
            }
            if w.is(flags::DEAD) {
                // The supervisor saw agent j exit (t_woke_ns: when waitpid returned).
                // It was in tick `gathering - 1`, so it leaves from `gathering`.
                let died = self.roster.killed_ns[j].unwrap_or(w.t_woke_ns);
                self.mark_dead(j, self.gathering, "supervisor", died);
                continue;
            }
            if w.is(flags::RESPAWNED) {
                self.faults.respawns += 1;
                self.event(
                    json!({"event": "respawn", "agent": j, "pid": w.pid, "step": self.gathering}),
                );
                continue;
            }
            if w.is(flags::REJOIN) && !self.roster.alive[j] && w.is(flags::VALID) {
                self.rejoin(j, &w);
            }
            if !self.roster.alive[j] || !w.is(flags::VALID) {
                continue;
            }
            self.roster.pids[j] = w.pid;
            if w.step <= self.latest[j].step && self.latest[j].is(flags::VALID) {
                continue;
            }
            self.latest[j] = w;
            let q = &mut self.pending[j];
            q.push_back(w);
            while q.len() > (GRACE + 2) as usize {
                q.pop_front();
            }
            // The answer to a tick (not a catch-up step): record it against that tick,
            // late or not, so a miss shows in the histograms instead of vanishing.
            if w.step == w.tick + 1 && w.t_woke_ns != 0 {
                if let Some(t) = self.ticks.iter().find(|t| t.step == w.tick) {
                    let published = t.published;
                    self.latency
                        .record(Stage::Wake, w.t_woke_ns.saturating_sub(published));
                    self.latency
                        .record(Stage::Compute, w.t_computed_ns.saturating_sub(w.t_woke_ns));
                    self.latency
                        .record(Stage::Publish, now.saturating_sub(w.t_sent_ns));
                    self.latency.record_agent(j, now.saturating_sub(published));
                }
                // This state settles the tick it answers and any earlier one j overslept.
                self.settle(j, w.tick, now);
            }
        }
        Ok(())
    }

    fn all_in(&self, step: u64) -> bool {
        (0..self.n).all(|j| {
            !self.roster.alive[j]
                || (self.latest[j].is(flags::VALID) && self.latest[j].step >= step)
        })
    }

    fn publish_tick(
        &mut self,
        publisher: &iceoryx2::port::publisher::Publisher<transport::Svc, [WireSample], TickHeader>,
        notifier: &iceoryx2::port::notifier::Notifier<transport::Svc>,
        step: u64,
        hash: u64,
        tick_flags: u32,
    ) -> Result<()> {
        let mut loan = publisher
            .loan_slice_uninit(self.n)
            .map_err(ipc("loan tick"))?;
        let published = monotonic_ns();
        *loan.user_header_mut() = TickHeader {
            step,
            epoch: self.roster.epoch,
            t_published_ns: published,
            scenario_hash: hash,
            flags: tick_flags,
            agents: self.n as u32,
        };
        let latest = &self.latest;
        let alive = &self.roster.alive;
        let sample = loan.write_from_fn(|j| {
            let mut w = latest[j];
            w.id = j as u32;
            w.flags = (w.flags & flags::VALID) | if alive[j] { flags::ALIVE } else { 0 };
            w
        });
        sample.send().map_err(ipc("send tick"))?;
        notifier.notify().map_err(ipc("notify agents"))?;
        self.tick_published_ns = published;
        if tick_flags & TICK_STOP == 0 {
            let owed = self.roster.alive.clone();
            let left = owed.iter().filter(|a| **a).count();
            self.ticks.push_back(TickTrack {
                step,
                published,
                owed,
                left,
            });
            while self.ticks.len() > GRACE as usize {
                self.ticks.pop_front();
            }
        }
        Ok(())
    }

    /// Agent j has answered every tracked tick up to `through`; records the step latency
    /// of the ticks that completes.
    fn settle(&mut self, j: usize, through: u64, now: u64) {
        for t in self.ticks.iter_mut().filter(|t| t.step <= through) {
            if t.settle(j) {
                self.latency
                    .record(Stage::Step, now.saturating_sub(t.published));
            }
        }
    }

    /// Logs one line of events.jsonl, with the wall time and sim time added.
    fn event(&self, mut e: serde_json::Value) {
        if let Some(step) = e.get("step").and_then(|s| s.as_u64()) {
            e["t"] = json!(step as f64 * self.scenario.dt);
        }
        e["wall_ns"] = json!(monotonic_ns());
        self.recorder.event(e);
    }

    /// A respawned agent's first sample: it is in the roster again from its step.
    fn rejoin(&mut self, j: usize, w: &WireSample) {
        self.roster.alive[j] = true;
        if let Some(last) = self.roster.absent[j].last_mut() {
            last.1 = w.step;
        }
        self.roster.epoch += 1;
        self.roster.killed_ns[j] = None;
        self.faults.rejoins += 1;
        // Its old samples are history: rows restart from the rejoin step.
        self.pending[j].clear();
        self.latest[j] = WireSample::default();
        self.event(json!({
            "event": "rejoin", "agent": j, "pid": w.pid, "step": w.step,
            "epoch": self.roster.epoch, "live": self.roster.live(),
        }));
    }

    /// Realtime: the states of `step` not in by the deadline.
    fn deadline_missed(&mut self, step: u64) {
        for j in 0..self.n {
            if self.roster.alive[j]
                && !(self.latest[j].is(flags::VALID) && self.latest[j].step >= step)
            {
                self.latency.miss(j);
                self.event(json!({"event": "deadline_miss", "agent": j, "step": step - 1}));
            }
        }
    }

    /// SIGKILLs agent j (scheduled fault) and takes it out of the roster from `step`.
    fn kill(&mut self, j: usize, step: u64) {
        if !self.roster.alive[j] {
            return;
        }
        let pid = self.roster.pids[j];
        if pid != 0 {
            // SAFETY: plain syscall; the pid is the agent's own, reported in its samples.
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
        }
        let now = monotonic_ns();
        self.roster.killed_ns[j] = Some(now);
        self.faults.kills += 1;
        self.event(json!({"event": "kill", "agent": j, "pid": pid, "step": step}));
        self.mark_dead(j, step, "scheduled", now);
    }

    /// Takes agent j out of the roster from `step`. `died_ns`: when it died (or was
    /// killed), for the detection latency.
    fn mark_dead(&mut self, j: usize, step: u64, how: &str, died_ns: u64) {
        let now = monotonic_ns();
        if !self.roster.alive[j] {
            // Already out (a scheduled kill): the supervisor confirms the exit.
            if how == "supervisor" {
                let confirm_ms = now.saturating_sub(died_ns) as f64 / 1e6;
                self.event(json!({"event": "death_detected", "agent": j, "detected_by": how, "step": step, "since_kill_ms": confirm_ms}));
            }
            return;
        }
        self.roster.alive[j] = false;
        self.roster.absent[j].push((step, u64::MAX));
        // A dead agent owes no answer: the ticks it held up complete now.
        self.settle(j, u64::MAX, now);
        self.roster.epoch += 1;
        self.faults.deaths += 1;
        let detect_ms = if died_ns > 0 {
            now.saturating_sub(died_ns) as f64 / 1e6
        } else {
            f64::NAN
        };
        if detect_ms.is_finite() {
            self.faults.detection_ms.push(detect_ms);
        }
        self.event(json!({"event": "death_detected", "agent": j, "pid": self.roster.pids[j], "detected_by": how, "step": step, "detection_ms": detect_ms}));
        self.event(json!({
            "event": "roster_change", "agent": j, "change": "left", "step": step,
            "epoch": self.roster.epoch, "live": self.roster.live(),
        }));
    }

    /// A lockstep step is late: look for agents whose node died (not our children, or
    /// the supervisor is gone).
    fn find_dead(&mut self, config: &iceoryx2::prelude::Config, step: u64) {
        for name in transport::reap_dead_nodes(config) {
            if let Some(j) = name
                .strip_prefix("agent-")
                .and_then(|s| s.parse::<usize>().ok())
            {
                if j < self.n {
                    self.mark_dead(j, step, "dead_node", 0);
                }
            }
        }
        // A process that exited without its node being found dead yet.
        for j in 0..self.n {
            let pid = self.roster.pids[j];
            if self.roster.alive[j] && pid != 0 && !self.latest_is(j, step) {
                // SAFETY: signal 0 only checks that the process exists.
                let gone = unsafe { libc::kill(pid as libc::pid_t, 0) } != 0
                    && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH);
                if gone {
                    self.mark_dead(j, step, "pid_gone", 0);
                }
            }
        }
    }

    /// Whether a live agent's newest state is more than `steps` behind `step`.
    fn silent_for(&self, step: u64, steps: u64) -> bool {
        (0..self.n).any(|j| self.roster.alive[j] && self.latest[j].step + steps < step)
    }

    fn latest_is(&self, j: usize, step: u64) -> bool {
        self.latest[j].is(flags::VALID) && self.latest[j].step >= step
    }

    /// Writes every complete row up to `through`; with `flush`, also incomplete ones.
    ///
    /// Row r of agent j is (p, v) of its sample r and u of its sample r + 1. A row waits
    /// for live agents' late samples for up to GRACE steps.
    fn emit_rows(&mut self, current: u64, flush: bool) {
        while self.next_row <= self.last && self.next_row <= current {
            let r = self.next_row;
            let in_row = |c: &Self, j: usize| c.roster.in_row(j, r);
            let find =
                |q: &VecDeque<WireSample>, step: u64| q.iter().find(|w| w.step == step).copied();
            let waiting = (0..self.n).any(|j| {
                in_row(self, j) && self.roster.alive[j] && find(&self.pending[j], r + 1).is_none()
            });
            if waiting && !flush && r + GRACE > current {
                break;
            }
            let mut frames = Vec::with_capacity(self.n);
            for j in 0..self.n {
                if !in_row(self, j) {
                    continue;
                }
                match (find(&self.pending[j], r), find(&self.pending[j], r + 1)) {
                    (Some(a), Some(b)) => frames.push(AgentFrame {
                        id: j as u32,
                        p: a.sample().p,
                        v: a.sample().v,
                        u: b.sample().u,
                    }),
                    _ => self.rows_lost += 1,
                }
            }
            for q in &mut self.pending {
                while q.front().is_some_and(|w| w.step < r) {
                    q.pop_front();
                }
            }
            self.recorder.step(r, frames);
            self.next_row += 1;
        }
    }

    /// Writes latency files and the summary.
    fn finish(self, completed: bool, ticks: u64, wall_ns: u64) -> Result<Summary> {
        let out = self.opts.out.clone();
        self.latency.write(&out)?;
        let mut extra = serde_json::Map::new();
        extra.insert("mode".into(), json!(self.opts.mode.name()));
        extra.insert("run".into(), json!(self.opts.run));
        let wall = wall_ns as f64 / 1e9;
        let steps_per_s = if wall > 0.0 { ticks as f64 / wall } else { 0.0 };
        extra.insert("wall_s".into(), json!(wall));
        extra.insert("steps_per_s".into(), json!(steps_per_s));
        extra.insert(
            "realtime_factor".into(),
            json!(steps_per_s * self.scenario.dt),
        );
        extra.insert("live_at_end".into(), json!(self.roster.live()));
        extra.insert("roster_epoch".into(), json!(self.roster.epoch));
        extra.insert(
            "latency".into(),
            serde_json::to_value(self.latency.report()).unwrap_or_default(),
        );
        let f = &self.faults;
        let mut det = f.detection_ms.clone();
        det.sort_by(f64::total_cmp);
        extra.insert(
            "faults".into(),
            json!({
                "kills": f.kills, "deaths": f.deaths, "respawns": f.respawns, "rejoins": f.rejoins,
                "detection_ms_max": det.last(), "detection_ms_p50": det.get(det.len() / 2),
                "rows_lost": self.rows_lost,
            }),
        );
        Ok(self
            .recorder
            .finish(&format!("run {}", self.opts.mode.name()), completed, extra)?)
    }
}
