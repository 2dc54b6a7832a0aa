//! What an agent's core answers its shell: what a tick meant, and what to do while no
//! tick arrives.

use crate::message::StateSample;

/// What a tick meant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TickReply {
    /// Answered: the samples are queued (more than one when ticks were overslept).
    Answered,
    /// A tick already answered (an older or repeated one): nothing to do.
    Ignored,
    /// The run is over.
    Stop,
    /// The clock runs another scenario: this agent must not take part.
    WrongScenario,
    /// Another process (`owner`) already is this agent: this one must not take part.
    Duplicate { owner: u32 },
    /// The law failed ([`super::AgentCore::law_error`] says how): the queued sample
    /// tells the clock, and the core answers no more ticks.
    LawError,
}

/// What to do while no tick arrives.
#[derive(Clone, Debug, PartialEq)]
pub enum Idle {
    /// Keep waiting.
    Wait,
    /// Send this sample (the step-0 announcement, repeated until the first tick).
    Announce(StateSample),
    /// No tick from any clock within the start-up timeout.
    StartupTimeout,
    /// No tick yet after `waited_ns`: check that a process ticks this run (a clock, or
    /// this host's bridge); if none does, the run does not exist: exit. Asked once.
    CheckRun { waited_ns: u64 },
    /// No tick for a while: check that the clock's process `clock_pid` still exists;
    /// if it does not, exit. `bridged`: the ticks came through the bridge of this
    /// agent's host, and `clock_pid` is that bridge; the core asks only once a new
    /// bridge has had its time to take the lost one's place
    /// ([`super::AgentConfig::bridge_patience_ns`]).
    CheckClock {
        silent_ns: u64,
        clock_pid: u32,
        bridged: bool,
    },
}
