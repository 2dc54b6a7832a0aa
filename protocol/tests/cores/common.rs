//! The harness of the core tests: a [`ClockCore`] and one [`AgentCore`] per agent wired
//! together in memory, on a fake clock that a test moves by hand.
#![allow(dead_code)]

use std::collections::BTreeMap;

use swarmrt_agents::{Agent, DVec3, Flocking, Sample, StepContext, SwarmQueues};
use swarmrt_protocol::event::Event;
use swarmrt_record::Latency;
use swarmrt_scenario::{init, Kill, Mode, Scenario};

use swarmrt_protocol::*;

pub const MS: u64 = 1_000_000;
/// 20 ms, the scenarios' dt.
pub const DT: u64 = 20 * MS;

/// A small scenario: `agents` agents, 5 steps after step 0.
pub fn scenario(agents: usize, kills: &[(usize, f64)]) -> Scenario {
    let mut s = Scenario::builtin("perturbed-fda").unwrap();
    s.agents = agents;
    s.duration = 0.1;
    s.kills = kills
        .iter()
        .map(|&(agent, at)| Kill { agent, at })
        .collect();
    s.validate().unwrap();
    s
}

/// The clock, the agents (None: dead), the fake time, and what came out.
pub struct Swarm {
    pub scenario: Scenario,
    pub clock: ClockCore<Latency>,
    pub agents: Vec<Option<AgentCore>>,
    pub now: Nanos,
    pub tick: Option<(TickHeader, Vec<TickEntry>)>,
    pub rows: BTreeMap<u64, Vec<AgentRow>>,
    pub events: Vec<Event>,
    pub kills: Vec<(usize, u32)>,
    /// SIGSTOP / SIGCONT the clock asked for: (signal, agent, pid).
    pub signals: Vec<(&'static str, usize, u32)>,
    pub misses: Vec<swarmrt_protocol::miss::Miss>,
    /// The journal's records, as the clock queued them.
    pub journal: Vec<swarmrt_protocol::journal::Record>,
}

impl Swarm {
    pub fn new(scenario: Scenario, mode: Mode) -> Self {
        let clock = ClockCore::new(ClockConfig::new(
            &scenario,
            scenario.hash(),
            mode,
            &swarmrt_protocol::Timeouts::DEFAULT,
        ));
        let initial = init::initial_state(&scenario).unwrap();
        let agents = (0..scenario.agents)
            .map(|j| Some(Self::agent(&scenario, initial[j], j, false)))
            .collect();
        Swarm {
            scenario,
            clock,
            agents,
            now: Nanos::from_ns(1_000 * MS),
            tick: None,
            rows: BTreeMap::new(),
            events: Vec::new(),
            kills: Vec::new(),
            signals: Vec::new(),
            misses: Vec::new(),
            journal: Vec::new(),
        }
    }

    pub fn agent(
        s: &Scenario,
        at: swarmrt_agents::Kinematics,
        j: usize,
        rejoin: bool,
    ) -> AgentCore {
        // A respawned agent is another process.
        let pid = if rejoin { 200 } else { 100 } + j as u32;
        let mut cfg = AgentConfig::new(j as u32, pid, &swarmrt_protocol::Timeouts::DEFAULT);
        cfg.rejoin = rejoin;
        AgentCore::new(s, s.hash(), at, Box::new(Flocking), cfg)
    }

    /// Carries out the clock's actions.
    pub fn collect(&mut self) {
        for a in self.clock.take_actions() {
            match a {
                Action::Rows { step, frames } => {
                    assert!(self.rows.insert(step, frames).is_none(), "row {step} twice");
                }
                Action::Event(e) => self.events.push(e.event),
                Action::Kill { agent, pid } => {
                    self.kills.push((agent, pid));
                    self.agents[agent] = None;
                }
                Action::Freeze { agent, pid } => self.signals.push(("stop", agent, pid)),
                Action::Thaw { agent, pid } => self.signals.push(("cont", agent, pid)),
                Action::StepDone { .. } | Action::Timeline { .. } | Action::TimelineEnd { .. } => {}
                Action::Miss(m) => self.misses.push(m),
                Action::Journal(r) => self.journal.push(r),
            }
        }
    }

    pub fn poll(&mut self) -> Poll {
        let p = self.clock.poll(self.now);
        self.collect();
        p
    }

    /// Every live agent announces its step-0 sample.
    pub fn announce(&mut self, which: impl Iterator<Item = usize>) {
        for j in which {
            if let Some(a) = self.agents[j].as_mut() {
                if let Some(w) = a.announce(self.now) {
                    self.clock.on_state(w, self.now);
                }
            }
        }
    }

    /// Polls until the clock asks to publish, moving the time to where it waits, then
    /// publishes.
    pub fn publish(&mut self) -> TickHeader {
        loop {
            match self.poll() {
                Poll::Publish { at } => {
                    self.now = self.now.max(at.unwrap_or(Nanos::ZERO));
                    break;
                }
                Poll::Wait { until } => self.now = self.now.max(until),
                other => panic!("expected a tick, got {other:?}"),
            }
        }
        let header = self.clock.tick_header(self.now);
        let entries = (0..self.scenario.agents)
            .map(|j| self.clock.tick_entry(j))
            .collect();
        self.clock.published(self.now);
        self.collect();
        self.tick = Some((header, entries));
        header
    }

    /// Agent j gets the last tick (woken `delay` after it) and its answers reach the
    /// clock at once.
    pub fn deliver(&mut self, j: usize, delay: u64) -> Option<TickReply> {
        let (header, entries) = self.tick.clone()?;
        let woke = self.now + delay;
        let agent = self.agents[j].as_mut()?;
        restart_if_cut_off(agent, &entries);
        let reply = agent.on_tick(&header, entries.clone(), woke, &mut || woke + 1000);
        let out: Vec<StateSample> = agent.outbox().drain(..).collect();
        for mut w in out {
            w.t_sent_ns = (woke + 2000).as_ns();
            self.clock.on_state(w, woke + 3000);
        }
        Some(reply)
    }

    /// Agent j gets the last tick `wake` after it and computes for `compute`; its state
    /// leaves 1 µs after and reaches the clock 2 µs after, from CPU 1.
    pub fn deliver_timed(&mut self, j: usize, wake: u64, compute: u64) {
        let (header, entries) = self.tick.clone().unwrap();
        let woke = self.now + wake;
        let agent = self.agents[j].as_mut().unwrap();
        restart_if_cut_off(agent, &entries);
        agent.on_tick(&header, entries.clone(), woke, &mut || woke + compute);
        let out: Vec<StateSample> = agent.outbox().drain(..).collect();
        for mut w in out {
            w.t_sent_ns = (woke + compute + 1_000).as_ns();
            w.cpu = 2;
            self.clock.on_state(w, woke + compute + 3_000);
        }
        self.collect();
    }

    pub fn deliver_all(&mut self) {
        for j in 0..self.scenario.agents {
            self.deliver(j, 10_000);
        }
    }

    /// Runs to the end in lockstep, every live agent answering every tick.
    pub fn run_to_end(&mut self) {
        loop {
            match self.poll() {
                Poll::Done => return,
                Poll::Wait { until } => self.now = self.now.max(until),
                Poll::Publish { .. } => {
                    let header = self.publish();
                    if header.flags & TICK_STOP == 0 {
                        self.deliver_all();
                    }
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }
}

/// What the agent process does before it takes a tick: start over if its host was cut
/// off.
pub fn restart_if_cut_off(agent: &mut AgentCore, entries: &[TickEntry]) {
    if agent.must_restart(entries) {
        agent.restart(Box::new(Flocking));
    }
}

/// The model stepped directly, the way the in-process engine does: every agent's
/// frames per step, with the kills of the schedule.
pub fn reference(s: &Scenario) -> BTreeMap<u64, Vec<AgentRow>> {
    let n = s.agents;
    let mut state = init::initial_state(s).unwrap();
    let mut agents: Vec<Agent> = (0..n as u32)
        .map(|i| Agent::new(i, s.agent_params()[i as usize], s.seed))
        .collect();
    let mut queues = SwarmQueues::new(n, s.max_delay_steps());
    for (i, k) in state.iter().enumerate() {
        let first = Sample {
            step: 0,
            p: k.p,
            v: k.v,
            u: DVec3::ZERO,
        };
        queues.push(i as u32, first);
    }
    let kills = s.kill_schedule();
    let mut roster: Vec<u32> = (0..n as u32).collect();
    let mut out = BTreeMap::new();
    for k in 0..=s.steps() {
        roster.retain(|&j| !kills.iter().any(|&(at, a)| at <= k && a as u32 == j));
        let ctx = StepContext {
            step: k,
            dt: s.dt,
            reading: s.reading,
            noise: s.noise.as_ref(),
            roster: &roster,
        };
        let mut frames = Vec::new();
        let mut next = Vec::new();
        for &i in &roster {
            let a = &mut agents[i as usize];
            let (u, kin) = a.step(&mut Flocking, &ctx, state[i as usize], &queues);
            let now = state[i as usize];
            frames.push(AgentRow {
                id: i,
                p: now.p,
                v: now.v,
                u,
            });
            next.push((i, u, kin));
        }
        for (i, u, kin) in next {
            state[i as usize] = kin;
            let sample = Sample {
                step: k + 1,
                p: kin.p,
                v: kin.v,
                u,
            };
            queues.push(i, sample);
        }
        out.insert(k, frames);
    }
    out
}

impl Swarm {
    /// The run as its journal replays it: the rows, by step.
    pub fn replayed(&self) -> BTreeMap<u64, Vec<AgentRow>> {
        self.try_replay().unwrap()
    }

    /// The journal's replay, or why it cannot be made.
    pub fn try_replay(&self) -> Result<BTreeMap<u64, Vec<AgentRow>>, replay::ReplayError> {
        use swarmrt_protocol::journal::{Header, Journal, FORMAT};
        let s = &self.scenario;
        let header = Header {
            format: FORMAT,
            scenario_hash: s.hash(),
            seed: s.seed,
            agents: s.agents as u32,
            steps: s.steps(),
        };
        // The file as the recorder writes it: the header, then every record in order.
        let mut text = header.line() + "\n";
        for r in &self.journal {
            text += &format!("{r}\n");
        }
        let journal = Journal::parse(&text).unwrap();
        let make = |_: u32| -> Box<dyn swarmrt_agents::Controller> { Box::new(Flocking) };
        let initial = init::initial_state(s).unwrap();
        let mut replay = replay::Replay::new(s, initial, &journal, &make)?;
        let mut out = BTreeMap::new();
        replay.run(|step, frames| -> Result<(), replay::ReplayError> {
            out.insert(step, frames.to_vec());
            Ok(())
        })?;
        Ok(out)
    }

    /// Asserts that the journal replays to the rows the clock wrote, bit for bit.
    pub fn assert_replays(&self) {
        let replayed = self.replayed();
        assert_eq!(replayed.len(), self.rows.len(), "rows: {:?}", self.journal);
        for (step, frames) in &self.rows {
            assert_eq!(
                &replayed[step], frames,
                "row {step}; journal {:?}",
                self.journal
            );
        }
    }
}
