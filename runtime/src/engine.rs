//! The in-process engine: the whole swarm in one process, step by step.
//!
//! It is the reference the multi-process runtime is checked against: both call the same
//! [`Agent::step`](swarmrt_agents::Agent) on the same delay queues, both take out
//! killed agents by the same [`KillSchedule`], and both build rows with
//! [`AgentRow::row`], so lockstep runs are bit-identical.
//! For large swarms the agents of a step are split over threads; each agent owns its
//! generator and its controller, so the split never changes a number.

use std::path::Path;

use swarmrt_agents::agent::integrate;
use swarmrt_agents::{
    Agent, AgentParams, Controller, ControllerFactory, DVec3, DelayQueues, Flocking, Kinematics,
    NoiseStream, Sample, SharedPerception, SnapshotQueue, StepContext,
};

use swarmrt_protocol::event::{Event, EventRecord};
use swarmrt_protocol::kills::KillSchedule;
use swarmrt_record::{create_run_dir, AgentRow, Plotted, Recorder, RunEnd, RunWriter, Summary};
use swarmrt_scenario::{init, Scenario};

use crate::error::Result;

/// Below this many agents a step runs on one thread (spawning costs more than it saves).
const PARALLEL_FROM: usize = 128;

/// Agents per piece of a parallel step.
const CHUNK: usize = 32;

/// The swarm of one run, in one process.
pub struct Engine {
    scenario: Scenario,
    /// Agent i's own controller, at index i.
    controllers: Vec<Box<dyn Controller>>,
    agents: Vec<Agent>,
    state: Vec<Kinematics>,
    control: Vec<DVec3>,
    /// The swarm's samples, one snapshot row per step: every perceiver has received
    /// the same samples at the same steps, so one queue serves them all. Rows, not one
    /// queue per agent: a perceiver reads a row front to back, where per-agent queues
    /// cost a cache miss per pair (measured at n = 1000: perception 40 % of all CPU,
    /// most of it in those loads).
    queues: SnapshotQueue<Vec<Option<Sample>>>,
    roster: Vec<u32>,
    /// Without noise, what the perceivers of one delay see, built once per step for
    /// all of them (one entry per delay in use): the per-agent copy of every perceived
    /// sample was 42 % of the CPU at n = 1000.
    shared: Vec<SharedPerception>,
    /// How many entries of `shared` the current step built.
    shared_len: usize,
    /// The scheduled kills, taken at the step boundaries.
    kills: KillSchedule,
    threads: usize,
    frames: Vec<AgentRow>,
    /// Laws that failed, not yet taken ([`Engine::take_law_errors`]).
    law_errors: Vec<LawFailure>,
}

/// An agent whose law failed at `step` (an exception in a Python law): it leaves the
/// roster before that step's integration, as its process leaves a run.
#[derive(Clone, Debug, PartialEq)]
pub struct LawFailure {
    pub agent: u32,
    pub step: u64,
    /// The law's traceback.
    pub error: String,
}

impl Engine {
    /// A swarm at step 0 in `initial` (validated scenario, one state per agent).
    pub fn new(
        scenario: &Scenario,
        initial: Vec<Kinematics>,
        controller: &ControllerFactory,
    ) -> Self {
        let n = scenario.agents;
        let controllers = (0..n as u32)
            .map(|i| controller.make_with(i, &scenario.controller_values(i as usize)))
            .collect();
        let params: Vec<AgentParams> = scenario.agent_params();
        let agents = params
            .iter()
            .zip(NoiseStream::for_agents(scenario.seed, n))
            .enumerate()
            .map(|(i, (p, rng))| Agent::with_rng(i as u32, *p, rng))
            .collect();
        // No perceiver is "own": an agent's own delayed state is in the rows too.
        let mut queues = SnapshotQueue::new(n, scenario.max_delay_steps(), u32::MAX);
        let row = initial
            .iter()
            .map(|k| {
                Some(Sample {
                    step: 0,
                    p: k.p,
                    v: k.v,
                    u: DVec3::ZERO,
                })
            })
            .collect();
        queues.push_snapshot(0, row);
        let kills = KillSchedule::new(scenario.kill_schedule());
        Engine {
            scenario: scenario.clone(),
            controllers,
            agents,
            state: initial,
            control: vec![DVec3::ZERO; n],
            queues,
            roster: (0..n as u32).collect(),
            shared: Vec::new(),
            shared_len: 0,
            kills,
            threads: default_threads(controller),
            frames: Vec::with_capacity(n),
            law_errors: Vec::new(),
        }
    }

    /// Sets how many threads a step may use (1 = sequential). Results do not depend on it.
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// Runs steps 0..=K, handing each step's rows to `sink`, and stops at the sink's
    /// first error.
    pub fn run<E>(
        &mut self,
        mut sink: impl FnMut(u64, &[AgentRow]) -> Result<(), E>,
    ) -> Result<(), E> {
        for k in 0..=self.scenario.steps() {
            self.step(k);
            sink(k, self.advance(k))?;
        }
        Ok(())
    }

    /// Perceive and control every live agent at step k, after taking out the agents
    /// whose kills are due at k.
    pub fn step(&mut self, k: u64) {
        while let Some(id) = self.kills.pop_due(k) {
            self.roster.retain(|&j| j as usize != id);
        }
        let ctx = StepContext {
            step: k,
            dt: self.scenario.dt,
            reading: self.scenario.reading,
            noise: self.scenario.noise.as_ref(),
            roster: &self.roster,
        };
        self.shared_len = share_perceptions(&mut self.shared, &ctx, &self.agents, &self.queues);
        let queues = &self.queues;
        let state = &self.state;
        let shared = &self.shared[..self.shared_len];
        let alive = |a: &Agent| ctx.roster.binary_search(&a.id).is_ok();
        let work = |agents: &mut [Agent],
                    control: &mut [DVec3],
                    controllers: &mut [Box<dyn Controller>]| {
            for ((a, u), c) in agents.iter_mut().zip(control).zip(controllers) {
                if alive(a) {
                    let seen = a.seen_step(&ctx);
                    let mine = shared.iter().find(|s| s.answers(&ctx, seen));
                    *u = a.control_sharing(c.as_mut(), &ctx, state[a.id as usize], queues, mine);
                }
            }
        };
        if self.threads > 1 && self.roster.len() >= PARALLEL_FROM {
            // Many small chunks, taken in turn by whichever thread is free: the
            // recorder's thread takes a core now and then, and one fixed half per
            // thread left the step waiting for the delayed half (1.47 of 2 cores busy
            // at n = 1000).
            let chunks = self
                .agents
                .chunks_mut(CHUNK)
                .zip(self.control.chunks_mut(CHUNK))
                .zip(self.controllers.chunks_mut(CHUNK));
            let queue = std::sync::Mutex::new(chunks);
            let next = || queue.lock().ok()?.next();
            std::thread::scope(|s| {
                for _ in 0..self.threads {
                    s.spawn(|| {
                        while let Some(((agents, control), controllers)) = next() {
                            work(agents, control, controllers);
                        }
                    });
                }
            });
        } else {
            work(&mut self.agents, &mut self.control, &mut self.controllers);
        }
        self.drop_failed_laws(k);
    }

    /// Takes out of the roster every agent whose law failed in step k.
    fn drop_failed_laws(&mut self, k: u64) {
        let before = self.law_errors.len();
        for &i in &self.roster {
            if let Some(error) = self.controllers[i as usize].law_error() {
                self.law_errors.push(LawFailure {
                    agent: i,
                    step: k,
                    error,
                });
            }
        }
        for f in &self.law_errors[before..] {
            self.roster.retain(|&j| j != f.agent);
        }
    }

    /// Every agent's state now (after [`Engine::advance`] of step k: step k + 1's).
    pub fn state(&self) -> &[Kinematics] {
        &self.state
    }

    /// The laws that failed since the last call, in step and agent order.
    pub fn take_law_errors(&mut self) -> Vec<LawFailure> {
        std::mem::take(&mut self.law_errors)
    }

    /// Integrate every live agent from step k to k + 1 and publish its sample; returns
    /// the rows of step k (the live agents', in id order).
    pub fn advance(&mut self, k: u64) -> &[AgentRow] {
        let mut snapshot = vec![None; self.state.len()];
        self.frames.clear();
        for &i in &self.roster {
            let i = i as usize;
            let (now, u) = (self.state[i], self.control[i]);
            let next = integrate(now, u, self.scenario.dt, self.agents[i].params.v_max);
            self.state[i] = next;
            let at = Sample {
                step: k,
                p: now.p,
                v: now.v,
                u: DVec3::ZERO,
            };
            let sample = Sample {
                step: k + 1,
                p: next.p,
                v: next.v,
                u,
            };
            self.frames.push(AgentRow::row(i as u32, &at, &sample));
            snapshot[i] = Some(sample);
        }
        self.queues.push_snapshot(k + 1, snapshot);
        &self.frames
    }
}

/// Without noise, builds in `shared` what the live agents perceive at `ctx.step`,
/// once per delay in use (an agent's others are then those of its delay, minus
/// itself), and returns how many entries it built; with noise, none.
fn share_perceptions(
    shared: &mut Vec<SharedPerception>,
    ctx: &StepContext<'_>,
    agents: &[Agent],
    queues: &impl DelayQueues,
) -> usize {
    let mut built = 0;
    if ctx.noise.is_some() {
        return built;
    }
    for &i in ctx.roster {
        let seen = agents[i as usize].seen_step(ctx);
        if shared[..built].iter().any(|s| s.answers(ctx, seen)) {
            continue;
        }
        if built == shared.len() {
            shared.push(SharedPerception::default());
        }
        shared[built].build(ctx, seen, queues);
        built += 1;
    }
    built
}

/// `swarmrt simulate`: runs a validated scenario in one process into `dir`, on
/// `threads` threads (default: all cores).
pub fn simulate(
    scenario: &Scenario,
    dir: &Path,
    controller: &ControllerFactory,
    threads: Option<usize>,
) -> Result<Summary> {
    simulate_into(scenario, dir, controller, threads, false).map(|(summary, _)| summary)
}

/// [`simulate`], also keeping in memory what the run's figures draw, for a caller that
/// draws them next (they need not read the CSVs back).
pub fn simulate_plotted(
    scenario: &Scenario,
    dir: &Path,
    controller: &ControllerFactory,
    threads: Option<usize>,
) -> Result<(Summary, Plotted)> {
    let (summary, plotted) = simulate_into(scenario, dir, controller, threads, true)?;
    Ok((summary, plotted.unwrap_or_default()))
}

fn simulate_into(
    scenario: &Scenario,
    dir: &Path,
    controller: &ControllerFactory,
    threads: Option<usize>,
    keep_plotted: bool,
) -> Result<(Summary, Option<Plotted>)> {
    let initial = init::initial_state(scenario)?;
    crate::process::private_files();
    create_run_dir(dir)?;
    let name = controller.name().to_string();
    let mut writer = RunWriter::create(dir, scenario, &initial)?;
    if keep_plotted {
        writer = writer.keep_plotted();
    }
    let recorder = Recorder::spawn(writer, 64);
    let mut engine = Engine::new(scenario, initial, controller);
    if let Some(t) = threads {
        engine = engine.threads(t);
    }
    // A refused step means the writer failed; finish() reports its error.
    let _ = engine.run(|k, frames| {
        if recorder.step(k, frames.to_vec()) {
            Ok(())
        } else {
            Err(())
        }
    });
    for f in engine.take_law_errors() {
        eprintln!(
            "swarmrt: agent {}: law error at step {}, it leaves the run:\n{}",
            f.agent, f.step, f.error
        );
        let event = Event::LawError {
            agent: f.agent as usize,
            pid: std::process::id(),
            step: f.step,
            error: Some(f.error),
        };
        recorder.event(EventRecord::new(event, scenario.dt, 0));
    }
    Ok(recorder.finish_plotted(RunEnd {
        engine: "simulate".into(),
        controller: name,
        completed: true,
        process: None,
        fault: None,
    })?)
}

/// The threads a run of `controller` uses unless told: every core, or one for a law
/// whose calls take turns ([`ControllerFactory::serial`]).
pub fn default_threads(controller: &ControllerFactory) -> usize {
    if controller.is_serial() {
        return 1;
    }
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The paper's controller, for every agent.
pub fn default_controller() -> ControllerFactory {
    ControllerFactory::of(Flocking).reads(&swarmrt_agents::FLOCKING_READS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrt_agents::Perception;

    /// Remembers how often it was called and answers with a state-dependent command,
    /// so a controller shared between agents, or called out of step order, shows.
    struct Counter {
        id: u32,
        calls: u64,
    }

    impl Controller for Counter {
        fn name(&self) -> &str {
            "counter"
        }
        fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
            assert_eq!(
                self.calls, view.step,
                "agent {}: called once a step, in order",
                self.id
            );
            self.calls += 1;
            DVec3::new(self.id as f64, self.calls as f64, 0.0) * 1e-3
        }
    }

    fn run(agents: usize, threads: usize) -> Vec<AgentRow> {
        let mut s = Scenario::builtin("nominal-fda").unwrap();
        s.agents = agents;
        s.duration = 0.2;
        let factory = ControllerFactory::new(|id| Box::new(Counter { id, calls: 0 }));
        let initial = init::initial_state(&s).unwrap();
        let mut engine = Engine::new(&s, initial, &factory).threads(threads);
        let mut last = Vec::new();
        engine
            .run(|_, frames| {
                last = frames.to_vec();
                Ok::<(), ()>(())
            })
            .unwrap();
        last
    }

    #[test]
    fn every_agent_has_its_own_controller_on_any_thread_count() {
        let one = run(200, 1);
        assert_eq!(one, run(200, 4));
        // Agent i's last command carries its own id and its own count of calls.
        for f in &one {
            assert_eq!(f.u, DVec3::new(f.id as f64, 11.0, 0.0) * 1e-3);
        }
    }
}
