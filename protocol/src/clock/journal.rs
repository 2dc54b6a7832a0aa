//! What the clock writes to the journal ([`crate::journal`]): each tick compared with
//! what lockstep would have published, each answer with the ticks its agent was
//! expected to take, each row with the row before.

use crate::journal::Record;
use crate::message::{flags, StateSample};
use crate::roster::Roster;

/// The journal's view of one agent.
#[derive(Clone, Debug)]
struct Agent {
    /// The step of its entry in the last tick (`None`: no sample).
    entry: Option<u64>,
    alive: bool,
    partitioned: bool,
    /// The ticks from which it was in the roster, and to which (exclusive; `u64::MAX`:
    /// still in), oldest first.
    alive_from: Vec<(u64, u64)>,
    /// The newest tick its process took, as its answers tell.
    taken: Option<u64>,
    /// How many ticks that process had taken then (its answers count them).
    takes: u64,
    /// That process (0: none answered yet).
    pid: u32,
    /// Whether it had a row in the last row written.
    row: bool,
}

/// The records of a run as its clock learns them.
#[derive(Clone, Debug)]
pub(super) struct JournalTracker {
    agents: Vec<Agent>,
    /// The last tick published.
    last_tick: Option<u64>,
    rows: u64,
    out: Vec<Record>,
    /// The end is written: whatever comes after the stop tick is no input of the run.
    ended: bool,
}

impl JournalTracker {
    pub(super) fn new(n: usize) -> Self {
        JournalTracker {
            agents: vec![
                Agent {
                    entry: Some(0),
                    alive: true,
                    partitioned: false,
                    alive_from: vec![(0, u64::MAX)],
                    taken: None,
                    takes: 0,
                    pid: 0,
                    row: true,
                };
                n
            ],
            last_tick: None,
            rows: 0,
            out: Vec::new(),
            ended: false,
        }
    }

    /// The records found since the last call.
    pub(super) fn take(&mut self) -> Vec<Record> {
        std::mem::take(&mut self.out)
    }

    /// Tick `tick` went out with `latest` as its entries.
    pub(super) fn tick(&mut self, tick: u64, latest: &[StateSample], roster: &Roster) {
        if self.ended {
            return;
        }
        self.last_tick = Some(tick);
        for (j, a) in self.agents.iter_mut().enumerate() {
            let agent = j as u32;
            let (alive, partitioned) = (roster.is_alive(j), roster.is_partitioned(j));
            if (alive, partitioned) != (a.alive, a.partitioned) {
                self.out.push(Record::Flags {
                    tick,
                    agent,
                    alive,
                    partitioned,
                });
                if alive && !a.alive {
                    a.alive_from.push((tick, u64::MAX));
                } else if !alive && a.alive {
                    if let Some(last) = a.alive_from.last_mut() {
                        last.1 = tick;
                    }
                }
                (a.alive, a.partitioned) = (alive, partitioned);
            }
            let w = &latest[j];
            let entry = w.is(flags::VALID).then_some(w.state.step);
            let expected = if alive { Some(tick) } else { a.entry };
            if entry != expected {
                self.out.push(Record::Entry {
                    tick,
                    agent,
                    step: entry,
                });
            }
            a.entry = entry;
        }
    }

    /// Agent j's process answered a tick: `w`, an accepted sample. Its answers reach
    /// the clock in order, but a full queue drops the oldest, so a take may have lost
    /// every answer: the next answer names the take before its own (`prev_tick`) and
    /// counts them (`takes`). One take unheard of is recovered; more are `lost`.
    pub(super) fn answered(&mut self, j: usize, w: &StateSample) {
        if self.ended {
            return;
        }
        let Some(a) = self.agents.get(j) else {
            return;
        };
        let same = a.pid == w.pid;
        if same && a.taken.is_some_and(|t| w.tick <= t) {
            return;
        }
        // A new process has told of none of its takes yet.
        let known = if same { a.takes } else { 0 };
        let unheard = w.takes.saturating_sub(known + 1);
        if unheard > 0 && w.prev_tick < w.tick {
            if unheard > 1 {
                self.out.push(Record::Lost {
                    tick: w.prev_tick,
                    agent: j as u32,
                    count: unheard - 1,
                });
            }
            self.took(j, w.pid, w.prev_tick, w.takes - 1);
        }
        self.took(j, w.pid, w.tick, w.takes);
    }

    /// Agent j's process `pid` took tick `tick`, its `takes`-th.
    fn took(&mut self, j: usize, pid: u32, tick: u64, takes: u64) {
        let Some(a) = self.agents.get_mut(j) else {
            return;
        };
        let spawn = a.pid != 0 && pid != a.pid;
        if !spawn && a.taken.is_some_and(|t| tick <= t) {
            return;
        }
        let from = a.taken.map_or(0, |t| t + 1);
        Self::skips(&mut self.out, j, a, from, tick);
        let alive = a.alive_from.iter().any(|&(s, e)| s <= tick && tick < e);
        if spawn {
            self.out.push(Record::Spawn {
                tick,
                agent: j as u32,
            });
        } else if !alive {
            self.out.push(Record::Take {
                tick,
                agent: j as u32,
            });
        }
        a.taken = Some(tick);
        a.takes = takes;
        a.pid = pid;
    }

    /// The ticks in `from..to` that agent j was in the roster of: its process took
    /// none of them.
    fn skips(out: &mut Vec<Record>, j: usize, a: &Agent, from: u64, to: u64) {
        for &(s, e) in &a.alive_from {
            let (lo, hi) = (s.max(from), e.min(to));
            if lo < hi {
                out.push(Record::Skip {
                    tick: lo,
                    agent: j as u32,
                    count: hi - lo,
                });
            }
        }
    }

    /// Row `step` was written with these agents (ascending ids).
    pub(super) fn row(&mut self, step: u64, ids: impl Iterator<Item = u32>) {
        if self.ended {
            return;
        }
        let mut ids = ids.peekable();
        for (j, a) in self.agents.iter_mut().enumerate() {
            let written = ids.next_if_eq(&(j as u32)).is_some();
            if written != a.row {
                self.out.push(Record::Row {
                    step,
                    agent: j as u32,
                    written,
                });
                a.row = written;
            }
        }
        self.rows = step + 1;
    }

    /// The run is over: every tick an agent was expected to take after its last answer
    /// was skipped, and the end.
    pub(super) fn end(&mut self) {
        if std::mem::replace(&mut self.ended, true) {
            return;
        }
        let ticks = self.last_tick.map_or(0, |t| t + 1);
        for (j, a) in self.agents.iter().enumerate() {
            let from = a.taken.map_or(0, |t| t + 1);
            Self::skips(&mut self.out, j, a, from, ticks);
        }
        self.out.push(Record::End {
            ticks,
            rows: self.rows,
        });
    }
}
