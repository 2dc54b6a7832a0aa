//! What the clock's core tells its shell: what to do next ([`Poll`]), what to carry out
//! ([`Action`]), and the stamps of an answer for a timeline ([`Answer`]).

use crate::event::EventRecord;
use crate::journal::Record;
use crate::miss::Miss;
use crate::rows::AgentRow;
use crate::time::Nanos;

/// What the shell should do next.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Poll {
    /// Take what arrives (states, control) until `until`, then poll again.
    Wait { until: Nanos },
    /// Publish a tick, after sleeping precisely until `at` if given: the header is
    /// [`ClockCore::tick_header`](super::ClockCore::tick_header), entry j is [`ClockCore::tick_entry`](super::ClockCore::tick_entry). Then call
    /// [`ClockCore::published`](super::ClockCore::published).
    Publish { at: Option<Nanos> },
    /// Look for agents that died unseen (their process is gone), report them with
    /// [`ClockCore::on_death`](super::ClockCore::on_death) as leaving from `step`, then poll again.
    FindDead { step: u64 },
    /// These agents never announced themselves within the start-up timeout. The run
    /// stops: poll on to publish the stop tick.
    StartupTimeout { missing: Vec<usize> },
    /// The run is over: the stop tick is out and every row is queued.
    Done,
}

/// What the core asks the shell to carry out.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// SIGKILL agent `agent`, process `pid` (a scheduled kill).
    Kill { agent: usize, pid: u32 },
    /// SIGSTOP agent `agent`, process `pid` (a freeze begins).
    Freeze { agent: usize, pid: u32 },
    /// SIGCONT agent `agent`, process `pid` (the freeze is over).
    Thaw { agent: usize, pid: u32 },
    /// Record the rows of `step`.
    Rows { step: u64, frames: Vec<AgentRow> },
    /// Append a line to events.jsonl.
    Event(EventRecord),
    /// Step `step` is done: report progress.
    StepDone { step: u64 },
    /// A late state or a step over budget, explained: a row of misses.csv.
    Miss(Miss),
    /// A line of the journal (journal.txt): an input the trajectory depends on that
    /// lockstep would not have had.
    Journal(Record),
    /// With [`ClockConfig::timeline`](super::ClockConfig::timeline): tick `step` went out at `published_ns`, and these
    /// answers came in its gather (some may answer earlier ticks).
    Timeline {
        step: u64,
        published_ns: u64,
        /// How many agents the tick went to (in the roster).
        expected: u32,
        answers: Vec<Answer>,
        /// Steps whose latency (tick published → the last live agent's state in) became
        /// known in this gather, with it in ns: what the clock measured, which the
        /// trace draws and ranks by.
        settled: Vec<(u64, u64)>,
    },
    /// With [`ClockConfig::timeline`](super::ClockConfig::timeline): the run stopped at
    /// `ended_ns`; a step still owed a state lasted at least until then.
    TimelineEnd { ended_ns: u64 },
}

/// One agent's answer to a tick, with every stamp of its way: a timeline's spans.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Answer {
    pub agent: u32,
    /// The agent's process.
    pub pid: u32,
    /// The tick it answers.
    pub tick: u64,
    pub woke_ns: u64,
    pub computed_ns: u64,
    pub sent_ns: u64,
    /// When the clock had it.
    pub collected_ns: u64,
    /// The CPU it was sent from, plus one (0: not known).
    pub cpu: u32,
    /// Another host's network legs (ns; 0 on the clock's host).
    pub net_tick_ns: u32,
    pub net_state_ns: u32,
}
