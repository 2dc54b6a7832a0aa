//! A run recomputed from its journal ([`crate::journal`]): one [`AgentCore`] per agent,
//! fed in memory the ticks the journal says each agent took, with the entries the
//! journal says those ticks carried. The agents are the very cores of the agent
//! processes, so the rows are the run's, bit for bit, whatever its timing was.
//!
//! A what-if is the same replay with another scenario (a parameter set) or another
//! controller: the timing of the run is held fixed (which sample each tick carried,
//! who took which tick, who was in the roster), the numbers are the new law's.

use std::collections::VecDeque;
use std::sync::Arc;

use swarmrt_agents::{Controller, DVec3, Kinematics, Sample};
use swarmrt_scenario::Scenario;

use crate::agent::{AgentConfig, AgentCore};
use crate::journal::{Journal, Record};
use crate::message::{flags, AgentState, TickEntry, TickHeader};
use crate::rows::AgentRow;
use crate::time::Nanos;

mod index;
mod inspect;

use index::Index;
pub use inspect::{AgentView, Received};

/// Makes agent `id`'s controller (a fresh one for each process of it).
pub type MakeController<'a> = dyn Fn(u32) -> Box<dyn Controller> + Sync + 'a;

/// The journal does not fit what the replayed agents computed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ReplayError {
    #[error("the journal is of {journal} agents and {steps} steps; the scenario has {agents} agents and {scenario_steps} steps")]
    Shape {
        journal: u32,
        steps: u64,
        agents: usize,
        scenario_steps: u64,
    },
    #[error("replay diverged at tick {tick}: agent {agent} has no sample of step {step} (the journal says the tick carried one)")]
    NoSample { tick: u64, agent: u32, step: u64 },
    #[error("replay diverged at row {step}: agent {agent} has no sample of step {missing}")]
    NoRow { step: u64, agent: u32, missing: u64 },
    #[error("the run cannot be replayed: agent {agent}'s process took {count} ticks before tick {tick} that the clock never heard of (a full queue dropped every answer to them), so what they carried is not known")]
    Lost { tick: u64, agent: u32, count: u64 },
}

/// A replay of one run.
pub struct Replay<'a> {
    scenario: Scenario,
    hash: u64,
    initial: Vec<Kinematics>,
    make: &'a MakeController<'a>,
    ix: Index,
    ticks: u64,
    rows: u64,
    cores: Vec<AgentCore<Arc<[TickEntry]>>>,
    /// Per agent, what it computed, oldest first (pruned to what can still be asked for).
    samples: Vec<VecDeque<Sample>>,
    /// The last tick's entries.
    entries: Vec<TickEntry>,
    epoch: u64,
    row_in: Vec<bool>,
    next_tick: u64,
    next_row: u64,
    threads: usize,
}

impl<'a> Replay<'a> {
    /// The replay of `journal` with `scenario` (validated: the run's, or a what-if of
    /// it), its initial state, and the controllers `make` builds.
    pub fn new(
        scenario: &Scenario,
        initial: Vec<Kinematics>,
        journal: &Journal,
        make: &'a MakeController<'a>,
    ) -> Result<Self, ReplayError> {
        let n = scenario.agents;
        let h = &journal.header;
        if h.agents as usize != n || h.steps != scenario.steps() {
            return Err(ReplayError::Shape {
                journal: h.agents,
                steps: h.steps,
                agents: n,
                scenario_steps: scenario.steps(),
            });
        }
        if let Some(&Record::Lost { tick, agent, count }) = journal
            .records
            .iter()
            .find(|r| matches!(r, Record::Lost { .. }))
        {
            return Err(ReplayError::Lost { tick, agent, count });
        }
        // Any one digest will do, so long as ticks and agents agree on it.
        let hash = h.scenario_hash;
        let cores = (0..n as u32)
            .map(|j| Self::core(scenario, hash, initial[j as usize], make(j), j, false))
            .collect();
        let entries = initial
            .iter()
            .enumerate()
            .map(|(j, k)| entry(j, &first(k)))
            .collect();
        let samples = initial.iter().map(|k| VecDeque::from([first(k)])).collect();
        Ok(Replay {
            scenario: scenario.clone(),
            hash,
            initial,
            make,
            ix: Index::new(journal, n),
            ticks: journal.ticks,
            rows: journal.rows,
            cores,
            samples,
            entries,
            epoch: 0,
            row_in: vec![true; n],
            next_tick: 0,
            next_row: 0,
            threads: 1,
        })
    }

    /// Splits each tick's agents over `threads` threads (results do not depend on it).
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    fn core(
        s: &Scenario,
        hash: u64,
        initial: Kinematics,
        controller: Box<dyn Controller>,
        id: u32,
        rejoin: bool,
    ) -> AgentCore<Arc<[TickEntry]>> {
        // A replay waits for nothing: the waits of a live agent are never consulted.
        let mut cfg = AgentConfig::new(id, 0, &crate::Timeouts::default());
        cfg.rejoin = rejoin;
        AgentCore::new(s, hash, initial, controller, cfg)
    }

    /// Replays every tick and hands each row to `sink` in order.
    pub fn run<E: From<ReplayError>>(
        &mut self,
        mut sink: impl FnMut(u64, &[AgentRow]) -> Result<(), E>,
    ) -> Result<(), E> {
        while self.next_tick < self.ticks {
            self.tick()?;
            self.rows_ready(false, &mut sink)?;
        }
        self.rows_ready(true, &mut sink)
    }

    /// Replays ticks until tick `step` is built and taken, handing the rows ready by
    /// then to `sink`.
    pub fn run_until<E: From<ReplayError>>(
        &mut self,
        step: u64,
        mut sink: impl FnMut(u64, &[AgentRow]) -> Result<(), E>,
    ) -> Result<(), E> {
        while self.next_tick < self.ticks && self.next_tick <= step {
            self.tick()?;
            self.rows_ready(false, &mut sink)?;
        }
        Ok(())
    }

    /// Builds the next tick from the journal and hands it to every agent that took it.
    fn tick(&mut self) -> Result<(), ReplayError> {
        let k = self.next_tick;
        let n = self.cores.len();
        let said = self.journal_of(k);
        self.set_entries(k, said.entries)?;
        let tick: Arc<[TickEntry]> = self.entries.clone().into();
        let header = TickHeader {
            step: k,
            epoch: self.epoch,
            scenario_hash: self.hash,
            agents: n as u32,
            ..TickHeader::default()
        };
        let takers: Vec<usize> = (0..n)
            .filter(|&j| {
                said.listed[j] || (self.entries[j].is(flags::ALIVE) && !self.ix.skipped(j, k))
            })
            .collect();
        self.start_over(&takers, &said.spawned, &tick);
        let produced = self.take_all(&takers, &header, &tick);
        for (j, out) in produced {
            let q = &mut self.samples[j];
            for s in out {
                // A process that started over computes its steps anew: the newest wins.
                while q.back().is_some_and(|b| b.step >= s.step) {
                    q.pop_back();
                }
                q.push_back(s);
            }
        }
        self.next_tick += 1;
        Ok(())
    }

    /// What the journal says of tick `k`: the roster flags (applied to the entries, the
    /// epoch moved when the roster did), and per agent the entry it gives, whether the
    /// agent took the tick out of the roster, and whether as a new process.
    fn journal_of(&mut self, k: u64) -> Said {
        let n = self.cores.len();
        let records = self.ix.ticks.get(&k).map_or(&[][..], |v| &v[..]);
        let mut said = Said {
            entries: vec![None; n],
            listed: vec![false; n],
            spawned: vec![false; n],
        };
        let mut changed = false;
        for r in records {
            match *r {
                Record::Flags {
                    agent,
                    alive,
                    partitioned,
                    ..
                } => {
                    let e = &mut self.entries[agent as usize];
                    let was = e.is(flags::ALIVE);
                    e.state.flags = (e.state.flags & flags::VALID)
                        | if alive { flags::ALIVE } else { 0 }
                        | if partitioned { flags::PARTITIONED } else { 0 };
                    changed |= was != alive;
                }
                Record::Entry { agent, step, .. } => said.entries[agent as usize] = Some(step),
                Record::Take { agent, .. } => said.listed[agent as usize] = true,
                Record::Spawn { agent, .. } => {
                    said.listed[agent as usize] = true;
                    said.spawned[agent as usize] = true;
                }
                _ => {}
            }
        }
        if changed {
            self.epoch += 1;
        }
        said
    }

    /// Tick `k`'s entries: the one the journal gives, else a roster member's own sample
    /// of step `k`.
    fn set_entries(&mut self, k: u64, given: Vec<Option<Option<u64>>>) -> Result<(), ReplayError> {
        for (j, given) in given.into_iter().enumerate() {
            let e = &self.entries[j];
            let step = match given {
                Some(step) => step,
                None if e.is(flags::ALIVE) => Some(k),
                None => continue,
            };
            let keep = e.state.flags & (flags::ALIVE | flags::PARTITIONED);
            self.entries[j] = match step {
                None => TickEntry {
                    state: AgentState {
                        id: j as u32,
                        flags: keep,
                        ..AgentState::default()
                    },
                    ..TickEntry::default()
                },
                Some(s) if s == e.state.step && e.is(flags::VALID) => continue,
                Some(s) => {
                    let sample = self.sample(j, s).ok_or(ReplayError::NoSample {
                        tick: k,
                        agent: j as u32,
                        step: s,
                    })?;
                    TickEntry {
                        state: AgentState::new(j as u32, flags::VALID | keep, &sample),
                        ..TickEntry::default()
                    }
                }
            };
        }
        Ok(())
    }

    /// A taker that is a new process starts from its initial state; one whose tick
    /// says it must start over (a rejoin) restarts its law.
    fn start_over(&mut self, takers: &[usize], spawned: &[bool], tick: &Arc<[TickEntry]>) {
        for &j in takers {
            if spawned[j] {
                let initial = self.initial[j];
                self.cores[j] = Self::core(
                    &self.scenario,
                    self.hash,
                    initial,
                    (self.make)(j as u32),
                    j as u32,
                    true,
                );
            } else if self.cores[j].must_restart(tick) {
                self.cores[j].restart((self.make)(j as u32));
            }
        }
    }

    /// The takers step on `tick` (split over the threads): what each computed.
    fn take_all(
        &mut self,
        takers: &[usize],
        header: &TickHeader,
        tick: &Arc<[TickEntry]>,
    ) -> Vec<(usize, Vec<Sample>)> {
        let take = |core: &mut AgentCore<Arc<[TickEntry]>>| -> Vec<Sample> {
            core.on_tick(header, tick.clone(), Nanos::ZERO, &mut || Nanos::ZERO);
            // A failed law's sample carries the state before it, already kept.
            let made = core.outbox().drain(..).filter(|w| !w.is(flags::LAW_ERROR));
            made.map(|w| w.sample()).collect()
        };
        let mut chosen: Vec<(usize, &mut AgentCore<Arc<[TickEntry]>>)> = self
            .cores
            .iter_mut()
            .enumerate()
            .filter(|(j, _)| takers.binary_search(j).is_ok())
            .collect();
        if self.threads <= 1 || chosen.len() < 64 {
            return chosen.into_iter().map(|(j, c)| (j, take(c))).collect();
        }
        let per = chosen.len().div_ceil(self.threads);
        std::thread::scope(|s| {
            let handles: Vec<_> = chosen
                .chunks_mut(per)
                .map(|part| {
                    s.spawn(move || {
                        part.iter_mut()
                            .map(|(j, c)| (*j, take(c)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_default())
                .collect()
        })
    }

    /// Agent j's sample of `step`, as it computed it.
    fn sample(&self, j: usize, step: u64) -> Option<Sample> {
        let q = &self.samples[j];
        let i = q.partition_point(|s| s.step < step);
        q.get(i).filter(|s| s.step == step).copied()
    }

    /// Hands `sink` every row whose samples are all computed (with `last`: every row
    /// left, or the error of the first that cannot be made).
    fn rows_ready<E: From<ReplayError>>(
        &mut self,
        last: bool,
        sink: &mut impl FnMut(u64, &[AgentRow]) -> Result<(), E>,
    ) -> Result<(), E> {
        while self.next_row < self.rows {
            let r = self.next_row;
            let mut row_in = self.row_in.clone();
            for &(agent, written) in self.ix.rows.get(&r).map_or(&[][..], |v| &v[..]) {
                row_in[agent as usize] = written;
            }
            let mut frames = Vec::with_capacity(row_in.len());
            for (j, _) in row_in.iter().enumerate().filter(|(_, w)| **w) {
                match (self.sample(j, r), self.sample(j, r + 1)) {
                    (Some(a), Some(b)) => frames.push(AgentRow::row(j as u32, &a, &b)),
                    // A late agent's samples come with a later tick.
                    _ if !last => return Ok(()),
                    (a, _) => {
                        return Err(ReplayError::NoRow {
                            step: r,
                            agent: j as u32,
                            missing: if a.is_none() { r } else { r + 1 },
                        }
                        .into())
                    }
                }
            }
            sink(r, &frames)?;
            self.row_in = row_in;
            self.next_row += 1;
            self.prune();
        }
        Ok(())
    }

    /// Forgets the samples no row and no tick entry can ask for any more.
    fn prune(&mut self) {
        for (j, q) in self.samples.iter_mut().enumerate() {
            let e = &self.entries[j];
            let keep_from = if e.is(flags::VALID) {
                self.next_row.min(e.state.step)
            } else {
                self.next_row
            };
            while q.len() > 1 && q.front().is_some_and(|s| s.step < keep_from) {
                q.pop_front();
            }
        }
    }
}

/// An agent's sample of step 0.
fn first(k: &Kinematics) -> Sample {
    Sample {
        step: 0,
        p: k.p,
        v: k.v,
        u: DVec3::ZERO,
    }
}

/// Agent j's tick entry of `s`, in the roster.
fn entry(j: usize, s: &Sample) -> TickEntry {
    TickEntry {
        state: AgentState::new(j as u32, flags::VALID | flags::ALIVE, s),
        ..TickEntry::default()
    }
}
/// What the journal says of one tick, per agent (see `Replay::journal_of`).
struct Said {
    /// The entry it gives: `Some(None)` none (an empty entry), `Some(Some(step))` the
    /// sample of that step.
    entries: Vec<Option<Option<u64>>>,
    /// The agent took the tick out of the roster.
    listed: Vec<bool>,
    /// ... as a new process.
    spawned: Vec<bool>,
}
