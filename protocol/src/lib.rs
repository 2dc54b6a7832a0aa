//! swarmrt's step protocol as pure code: every rule of a step, with no transport, no
//! clock reads and no files.
//!
//! - [`message`]: what crosses process boundaries (state samples, ticks, control);
//! - [`clock`]: [`ClockCore`], the clock's rules: start-up barrier, ticks, gather,
//!   deadlines and misses, kills, deaths, respawn, rejoin, stop, and the rows;
//! - [`agent`]: [`AgentCore`], an agent's rules: announce, perceive a tick, catch up on
//!   overslept ticks, rejoin, stop;
//! - [`supervise`]: [`supervise::SupervisorCore`], the supervisor's rules: restarts,
//!   partitions, stop escalation, wind-down;
//! - [`respawn`]: when a dead agent or bridge is started again, and when the run gives
//!   up; [`watchdog`]: whether the clock still beats;
//! - [`cleanup`]: who removes a run's iceoryx2 files as it leaves;
//! - [`miss`]: why a deadline was missed: the record of each miss, its cause, the tally;
//! - [`journal`]: what a run's trajectory depends on beyond lockstep, as the clock
//!   records it; [`replay`]: the run recomputed from it, or a what-if under its timing;
//! - [`kills`]: scheduled kills at step boundaries, shared with the in-process engine;
//! - [`timeouts`]: every timeout of a run's processes, in one [`Timeouts`];
//! - [`roster`], [`ledger`], [`rows`]: the clock's bookkeeping;
//! - [`event`], [`report`]: what a run records of itself, as plain data (the shells
//!   write it: `swarmrt-record`).
//!
//! The cores take inputs stamped with the time they arrived and return what to do, so
//! the processes are thin shells around them (`swarmrt-runtime`) and the unit tests
//! below drive whole runs with a fake clock.

pub mod agent;
pub mod bridge;
pub mod cleanup;
pub mod clock;
pub mod event;
pub mod journal;
pub mod kills;
pub mod ledger;
pub mod message;
pub mod miss;
pub mod replay;
pub mod report;
pub mod respawn;
pub mod roster;
pub mod rows;
pub mod supervise;
pub mod time;
pub mod timeouts;
pub mod watchdog;

pub use agent::{held_ticks, AgentConfig, AgentCore, Idle, Tick, TickReply, RECHECK_CLOCK_NS};
pub use clock::{Action, Answer, ClockConfig, ClockCore, Measure, Poll, StallPolicy};
pub use message::{
    flags, AgentState, Control, ControlMessage, Progress, Signal, SignalMessage, StateSample,
    TickEntry, TickHeader, TICK_BRIDGED, TICK_STOP,
};
pub use report::Stage;
pub use roster::Roster;
pub use rows::AgentRow;
pub use time::Nanos;
pub use timeouts::Timeouts;
