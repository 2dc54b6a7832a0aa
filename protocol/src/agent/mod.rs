//! One agent's rules of a run, as a pure state machine.
//!
//! The shell (the agent process) blocks on the tick event. It hands every tick to
//! [`AgentCore::on_tick`] with the time it woke, sends the samples the core queues, and
//! between ticks asks [`AgentCore::on_idle`] whether to announce itself again, give up
//! waiting for a clock, or check that the clock is still there.
//!
//! Each tick carries the swarm snapshot. The core keeps the tick itself, as it came, in
//! the agent's delay queue ([`SnapshotQueue`]), runs the very same [`Agent::step`] as
//! the in-process engine, and queues its next sample. What a tick is stays the shell's
//! choice (`T`): the agent process hands over the iceoryx2 sample, so the delay queue
//! is the shared memory every agent reads, and the tests hand over a `Vec`.

use swarmrt_agents::{
    Agent, Controller, DVec3, DelayQueues, Kinematics, Sample, SnapshotQueue, SnapshotRow,
    StepContext,
};
use swarmrt_scenario::Scenario;

use crate::message::{flags, StateSample, TickEntry, TickHeader, TICK_BRIDGED, TICK_STOP};
use crate::time::Nanos;
use crate::timeouts::{ns, Timeouts};

mod idle;
mod rehearsal;
mod replies;
mod takes;

pub use idle::RECHECK_CLOCK_NS;

pub use replies::{Idle, TickReply};
use takes::Takes;

const MS: u64 = 1_000_000;

/// What an agent of one run needs to know.
#[derive(Clone, Debug)]
pub struct AgentConfig {
    pub id: u32,
    /// This process's id, carried in every sample.
    pub pid: u32,
    /// A respawned agent: resume from the last sample the clock has of it, and rejoin
    /// the roster, instead of starting from the initial state.
    pub rejoin: bool,
    /// Give up if no tick arrives within this time of the start.
    pub startup_timeout_ns: u64,
    /// Before the first tick, once this long has passed, ask the shell whether any
    /// process ticks the run at all (a clock, or this host's bridge).
    pub run_absent_ns: u64,
    /// No tick for this long: ask the shell whether the clock is still there.
    pub clock_timeout_ns: u64,
    /// Ticks that came through this host's bridge: a lost bridge is a partition, and a
    /// new one may come and bring ticks, so the agent waits this long before it asks.
    pub bridge_patience_ns: u64,
    /// Before the first tick, repeat the step-0 sample this often (the clock may start
    /// after the agent).
    pub announce_every_ns: u64,
    /// The run's secret, carried in every sample (0 for a run started by hand).
    pub token: u64,
}

impl AgentConfig {
    /// Agent `id` (process `pid`), waiting as `t` says.
    pub fn new(id: u32, pid: u32, t: &Timeouts) -> Self {
        AgentConfig {
            id,
            pid,
            rejoin: false,
            startup_timeout_ns: ns(t.startup),
            run_absent_ns: ns(t.run_absent),
            clock_timeout_ns: ns(t.agent_clock_silence),
            bridge_patience_ns: ns(t.agent_bridge_patience),
            announce_every_ns: ns(t.agent_announce_every),
            token: 0,
        }
    }
}

/// A tick as the delay queue keeps it: its entries, one per agent id, as they came.
pub struct Tick<T>(T);

impl<T: AsRef<[TickEntry]>> SnapshotRow for Tick<T> {
    #[inline]
    fn entry(&self, j: usize) -> Option<Sample> {
        let e = self.0.as_ref().get(j)?;
        e.is(flags::VALID).then(|| e.sample())
    }
}

/// How many ticks an agent holds at most: its delay queue's (the ticks of the steps it
/// can look up, see [`SnapshotQueue::capacity`]), and two more while it drains to the
/// newest one. The tick service lets each subscriber borrow this many.
pub fn held_ticks(max_delay_steps: u64) -> usize {
    SnapshotQueue::<Tick<Vec<TickEntry>>>::capacity(max_delay_steps) + 2
}

/// One agent of one run, without I/O. `T` is a tick's entries (see the module docs).
pub struct AgentCore<T = Vec<TickEntry>> {
    cfg: AgentConfig,
    scenario: Scenario,
    scenario_hash: u64,
    controller: Box<dyn Controller>,
    /// The initial state, for a [`AgentCore::restart`].
    initial: Kinematics,
    agent: Agent,
    queues: SnapshotQueue<Tick<T>>,
    own: Kinematics,
    own_sample: Sample,
    roster: Vec<u32>,
    /// The epoch `roster` was built at.
    roster_epoch: Option<u64>,
    /// Set on the samples until the clock has seen the rejoin.
    rejoin_flag: u32,
    started: Option<Nanos>,
    /// [`Idle::CheckRun`] was asked.
    run_checked: bool,
    last_tick: Option<Nanos>,
    /// The clock's process, from its ticks (or the bridge's, when `bridged`).
    clock_pid: u32,
    bridged: bool,
    last_announce: Nanos,
    /// When [`Idle::CheckClock`] was last asked (zero: never).
    last_check: Nanos,
    outbox: Vec<StateSample>,
    /// Extra compute the last tick asked for (µs): the slow fault.
    extra_us: u32,
    /// The last tick had this agent in the roster: the clock counts on its answer.
    counted: bool,
    /// This process's takes: how many, the newest, and the one before it, which its
    /// answers tell the clock (see [`StateSample::prev_tick`]). A restart keeps them:
    /// they are the process's, not the core's.
    takes: Takes,
    /// Why the law failed, once it has: the core answers no more.
    law_error: Option<String>,
}

impl<T: AsRef<[TickEntry]>> AgentCore<T> {
    /// Agent `cfg.id` of a validated `scenario`, at its initial state `initial`.
    /// `scenario_hash` is the scenario's digest (`Scenario::hash`): a tick of another
    /// scenario is refused.
    pub fn new(
        scenario: &Scenario,
        scenario_hash: u64,
        initial: Kinematics,
        controller: Box<dyn Controller>,
        cfg: AgentConfig,
    ) -> Self {
        let id = cfg.id;
        let n = scenario.agents;
        let params = scenario.agent_params()[id as usize];
        let horizon = params.delay_steps(scenario.dt);
        let mut queues = SnapshotQueue::new(n, horizon, id);
        let own_sample = Sample {
            step: 0,
            p: initial.p,
            v: initial.v,
            u: DVec3::ZERO,
        };
        queues.push_own(own_sample);
        AgentCore {
            agent: Agent::new(id, params, scenario.seed),
            scenario_hash,
            scenario: scenario.clone(),
            controller,
            initial,
            queues,
            own: initial,
            own_sample,
            roster: Vec::with_capacity(n),
            roster_epoch: None,
            rejoin_flag: 0,
            started: None,
            run_checked: false,
            last_tick: None,
            clock_pid: 0,
            bridged: false,
            last_announce: Nanos::ZERO,
            last_check: Nanos::ZERO,
            outbox: Vec::new(),
            extra_us: 0,
            counted: false,
            takes: Takes::default(),
            law_error: None,
            cfg,
        }
    }

    /// Whether the tick about to be handed over (its entries) says this agent's host
    /// was cut off from the clock and it has not asked to rejoin: it must start over as
    /// a respawned agent does, [`AgentCore::restart`], before taking the tick. Its
    /// delay queue, generator and controller are history, like a dead process's: what
    /// it computed while cut off never reached the clock, and a replay (which knows
    /// only what reached it) must be able to recompute everything after.
    pub fn must_restart(&self, entries: &[TickEntry]) -> bool {
        self.last_tick.is_some() && self.partitioned(entries)
    }

    /// Starts over as a respawned agent with a new `controller`: initial generator,
    /// empty delay queue; the next tick resumes it from the clock's last sample of it.
    pub fn restart(&mut self, controller: Box<dyn Controller>) {
        let cfg = AgentConfig {
            rejoin: true,
            ..self.cfg.clone()
        };
        let takes = self.takes;
        *self = AgentCore::new(
            &self.scenario,
            self.scenario_hash,
            self.initial,
            controller,
            cfg,
        );
        self.takes = takes;
    }

    /// Why the law failed (a Python traceback), once it has: see [`TickReply::LawError`].
    pub fn law_error(&self) -> Option<&str> {
        self.law_error.as_deref()
    }

    /// The newest own sample (step, state).
    pub fn own(&self) -> Sample {
        self.own_sample
    }

    /// The agents it perceives (the roster of the last tick it took).
    pub fn roster(&self) -> &[u32] {
        &self.roster
    }

    /// The sample of agent `j` this agent's delay queue returns for `step` (before
    /// noise): the newest one stamped at or before `step`.
    pub fn perceived(&self, j: u32, step: u64) -> Option<Sample> {
        self.queues.at(j, step)
    }

    /// The samples queued by the last call, to send in order (stamp `t_sent_ns`) and
    /// drain. A buffer kept across ticks: the step loop allocates nothing for it.
    pub fn outbox(&mut self) -> &mut Vec<StateSample> {
        &mut self.outbox
    }

    /// Extra compute (µs) the last tick asked this agent to burn before it sends (the
    /// `slow` fault); the shell burns it and stamps `t_computed_ns` again.
    pub fn extra_compute_us(&self) -> u32 {
        self.extra_us
    }

    /// Whether the clock counts on this agent's answer to the last tick (it was in that
    /// tick's roster): such an answer counts itself in, and the last one in wakes the
    /// clock; any other answer (a rejoin) wakes it at once.
    pub fn counted(&self) -> bool {
        self.counted
    }

    /// The first sample to send: step 0, announcing the agent (none when rejoining: the
    /// run is under way and the clock has its last sample).
    pub fn announce(&mut self, now: Nanos) -> Option<StateSample> {
        self.started.get_or_insert(now);
        self.last_announce = now;
        (!self.cfg.rejoin).then(|| self.wire(&self.own_sample))
    }

    fn wire(&self, s: &Sample) -> StateSample {
        let mut w = StateSample::new(self.cfg.id, self.cfg.pid, s);
        w.state.flags |= self.rejoin_flag;
        w.token = self.cfg.token;
        w
    }

    /// The newest tick arrived; the agent woke at `woke`. `now` reads the clock
    /// (each answer is stamped when its compute finished). The core keeps `tick` as long
    /// as its delay queue needs it.
    pub fn on_tick(
        &mut self,
        header: &TickHeader,
        tick: T,
        woke: Nanos,
        now: &mut dyn FnMut() -> Nanos,
    ) -> TickReply {
        let entries = tick.as_ref();
        if header.scenario_hash != self.scenario_hash {
            return TickReply::WrongScenario;
        }
        let first = self.last_tick.is_none();
        self.last_tick = Some(woke);
        self.clock_pid = header.clock_pid;
        self.bridged = header.flags & TICK_BRIDGED != 0;
        if header.flags & TICK_STOP != 0 {
            return TickReply::Stop;
        }
        let k = header.step;
        let id = self.cfg.id;
        if let Some(owner) = self.owner(entries) {
            return TickReply::Duplicate { owner };
        }
        if self.law_error.is_some() {
            return TickReply::Ignored;
        }
        let mine = entries.get(id as usize);
        self.extra_us = mine.map_or(0, |e| e.extra_us);
        self.counted = mine.is_some_and(|e| e.is(flags::ALIVE));
        // A core whose host was cut off was started over by its shell
        // ([`AgentCore::must_restart`]): it resumes on its first tick like a respawned one.
        if first && self.cfg.rejoin {
            self.resume(k, entries);
        }
        // The roster only changes with the epoch: rebuild it then, not every tick.
        if self.roster_epoch != Some(header.epoch) {
            self.roster_epoch = Some(header.epoch);
            self.roster.clear();
            let alive = entries.iter().filter(|e| e.is(flags::ALIVE));
            self.roster.extend(alive.map(|e| e.state.id));
        }
        self.queues.push_snapshot(k, Tick(tick));
        self.takes.take(k);
        if self.own_sample.step > k {
            return TickReply::Ignored;
        }
        // Normally one step; more if ticks were overslept (realtime), to stay on the
        // true path.
        while self.own_sample.step <= k {
            let mut w = self.step(k, woke);
            w.t_computed_ns = now().as_ns();
            self.outbox.push(w);
            self.rejoin_flag = 0;
            if self.law_error.is_some() {
                return TickReply::LawError;
            }
        }
        TickReply::Answered
    }

    /// The other process the clock accepts as this agent, if there is one. A rejoining
    /// agent takes over a dead slot, so only a fresh one checks.
    fn owner(&self, entries: &[TickEntry]) -> Option<u32> {
        let mine = entries.get(self.cfg.id as usize)?;
        let taken = !self.cfg.rejoin && mine.is(flags::VALID) && mine.is(flags::ALIVE);
        (taken && mine.pid != self.cfg.pid).then_some(mine.pid)
    }

    /// Whether the clock dropped this agent because its host was cut off, and it has
    /// not asked to rejoin yet: ticks reach it again, so it rejoins like a respawned
    /// agent, from the clock's last sample of it.
    fn partitioned(&self, entries: &[TickEntry]) -> bool {
        let lost = entries
            .get(self.cfg.id as usize)
            .is_some_and(|e| e.is(flags::PARTITIONED) && !e.is(flags::ALIVE));
        lost && self.rejoin_flag == 0
    }

    /// A rejoining agent resumes, at tick `k`, from the last sample the clock has of it.
    fn resume(&mut self, k: u64, entries: &[TickEntry]) {
        let mine = entries
            .get(self.cfg.id as usize)
            .filter(|e| e.is(flags::VALID));
        if let Some(e) = mine {
            let last = e.sample();
            self.own = Kinematics {
                p: last.p,
                v: last.v,
            };
            self.own_sample = Sample { step: k, ..last };
        } else {
            self.own_sample.step = k;
        }
        self.queues.push_own(self.own_sample);
        self.rejoin_flag = flags::REJOIN;
    }

    /// One step from `own_sample.step`, answering tick `tick`: the sample to send.
    fn step(&mut self, tick: u64, woke: Nanos) -> StateSample {
        let s = &self.scenario;
        let ctx = StepContext {
            step: self.own_sample.step,
            dt: s.dt,
            reading: s.reading,
            noise: s.noise.as_ref(),
            roster: &self.roster,
        };
        let (u, next) = self
            .agent
            .step(self.controller.as_mut(), &ctx, self.own, &self.queues);
        if let Some(e) = self.controller.law_error() {
            // Nothing of the failed step is kept: the sample says so with the state
            // before it, which the clock already has.
            self.law_error = Some(e);
            let mut w = self.wire(&self.own_sample);
            w.state.flags |= flags::LAW_ERROR;
            w.tick = tick;
            w.prev_tick = self.takes.prev;
            w.takes = self.takes.count;
            w.t_woke_ns = woke.as_ns();
            return w;
        }
        self.own = next;
        self.own_sample = Sample {
            step: self.own_sample.step + 1,
            p: next.p,
            v: next.v,
            u,
        };
        self.queues.push_own(self.own_sample);
        let mut w = self.wire(&self.own_sample);
        w.tick = tick;
        w.prev_tick = self.takes.prev;
        w.takes = self.takes.count;
        w.t_woke_ns = woke.as_ns();
        w
    }
}
