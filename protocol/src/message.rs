//! The messages of the step protocol: fixed-size `#[repr(C)]` plain data, so the IPC
//! layer can send them zero-copy as they are (it wraps them for iceoryx2).
//!
//! Timestamps are CLOCK_MONOTONIC nanoseconds, which every process of a machine shares,
//! so one process can subtract another's stamp.

use swarmrt_agents::{DVec3, Sample};

use crate::time::Nanos;

/// Flags of a [`StateSample`] and of a [`TickEntry`].
pub mod flags {
    /// The entry holds a sample (in a tick: the agent has published at least once).
    pub const VALID: u32 = 1;
    /// In a tick: the agent is in the roster.
    pub const ALIVE: u32 = 1 << 1;
    /// From a respawned agent: its first sample, asking to rejoin the roster.
    pub const REJOIN: u32 = 1 << 2;
    /// Came from another host through its bridge (set by the clock host's bridge): the
    /// pid is not a process of this machine, so the clock signals it through the bridge.
    pub const REMOTE: u32 = 1 << 3;
    /// In a tick: the agent left the roster because its host was cut off (its bridge
    /// was lost). It may rejoin by itself once ticks reach it again.
    pub const PARTITIONED: u32 = 1 << 4;
    /// The agent's law failed at this sample's tick (an exception in a Python law): the
    /// state is the one before it, and the agent answers no more. The clock takes it
    /// out of the roster with cause `law_error`.
    pub const LAW_ERROR: u32 = 1 << 5;
}

/// What every record of an agent's state on the wire begins with: its id, its flags and
/// its state at one step. A [`StateSample`] and a [`TickEntry`] both embed it first, so
/// one state is one type, and copying it from a sample into a tick copies one field.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct AgentState {
    pub id: u32,
    pub flags: u32,
    /// The step the state was taken at: p[step], v[step], u[step - 1].
    pub step: u64,
    pub p: [f64; 3],
    pub v: [f64; 3],
    pub u: [f64; 3],
}

impl AgentState {
    /// Agent `id`'s state `s`, with `flags`.
    pub fn new(id: u32, flags: u32, s: &Sample) -> Self {
        AgentState {
            id,
            flags,
            step: s.step,
            p: s.p.to_array(),
            v: s.v.to_array(),
            u: s.u.to_array(),
        }
    }

    pub fn is(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The model's view of the state.
    pub fn sample(&self) -> Sample {
        Sample {
            step: self.step,
            p: DVec3::from_array(self.p),
            v: DVec3::from_array(self.v),
            u: DVec3::from_array(self.u),
        }
    }

    /// Whether every number of the state is finite.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(&self.v)
            .chain(&self.u)
            .all(|x| x.is_finite())
    }
}

/// One agent's state sample: what an agent publishes each step. A tick carries a
/// shorter [`TickEntry`] of every agent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct StateSample {
    pub state: AgentState,
    /// The sending agent's process id (the clock's kills go to it).
    pub pid: u32,
    /// The CPU the agent sent it from, plus one (0: not known).
    pub cpu: u32,
    /// The run's secret (0 in a run started by hand).
    pub token: u64,
    /// The tick this sample answers.
    pub tick: u64,
    /// The tick this process took before `tick` (`tick` itself at its first). A full
    /// queue drops an agent's oldest samples, so every answer of a take can be lost;
    /// the next answer still tells the clock of that take (its journal needs every one).
    pub prev_tick: u64,
    /// The ticks this process has taken, `tick` included: a gap of more than one take
    /// between two answers is takes the clock cannot know of (journal: `lost`).
    pub takes: u64,
    /// The agent woke and read the tick.
    pub t_woke_ns: u64,
    /// The agent finished perceive → control → integrate.
    pub t_computed_ns: u64,
    /// The agent handed the sample to the transport.
    pub t_sent_ns: u64,
    /// From another host (set by the clock host's bridge): the tick's way out, from the
    /// clock host's bridge taking it in to the agent host's bridge handing it on (ns).
    pub net_tick_ns: u32,
    /// From another host: this state's way back, bridge in to bridge out (ns).
    pub net_state_ns: u32,
}

impl StateSample {
    pub fn is(&self, flag: u32) -> bool {
        self.state.is(flag)
    }

    pub fn sample(&self) -> Sample {
        self.state.sample()
    }

    /// When the agent handed it to the transport (`t_sent_ns`).
    pub fn sent_at(&self) -> Nanos {
        Nanos::from_ns(self.t_sent_ns)
    }

    /// A valid sample of agent `id`, sent by process `pid`.
    pub fn new(id: u32, pid: u32, s: &Sample) -> Self {
        StateSample {
            state: AgentState::new(id, flags::VALID, s),
            pid,
            ..Default::default()
        }
    }
}

/// One agent's entry in a tick: its newest state and what the clock tells it.
///
/// It is a [`StateSample`] without what only the clock needs of a state (the token,
/// the ticks it tells of, the agent's and the bridges' stamps): [`TICK_ENTRY_BYTES`]
/// instead of [`STATE_SAMPLE_BYTES`].
/// Every agent reads the whole tick at every step, and maps the ticks its delay queue
/// holds, so this is the size of what the swarm reads and maps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct TickEntry {
    pub state: AgentState,
    /// The process the clock accepts for this agent.
    pub pid: u32,
    /// Extra compute (µs) the clock asks this agent to burn this step: the `slow`
    /// fault.
    pub extra_us: u32,
}

/// The wire sizes the docs quote (docs/architecture.md, docs/runtime.md), held to by the
/// compiler: a field added or retyped fails the build until the docs follow.
pub const STATE_SAMPLE_BYTES: usize = 160;
pub const TICK_ENTRY_BYTES: usize = 96;
pub const AGENT_STATE_BYTES: usize = 88;
const _: () = assert!(std::mem::size_of::<AgentState>() == AGENT_STATE_BYTES);
const _: () = assert!(std::mem::size_of::<StateSample>() == STATE_SAMPLE_BYTES);
const _: () = assert!(std::mem::size_of::<TickEntry>() == TICK_ENTRY_BYTES);
// The state comes first in both, so their bytes begin alike.
const _: () = assert!(std::mem::offset_of!(StateSample, pid) == AGENT_STATE_BYTES);
const _: () = assert!(std::mem::offset_of!(TickEntry, pid) == AGENT_STATE_BYTES);

impl TickEntry {
    pub fn is(&self, flag: u32) -> bool {
        self.state.is(flag)
    }

    pub fn sample(&self) -> Sample {
        self.state.sample()
    }
}

/// The state a sample carries, as a tick entry: its state and pid; no extra compute
/// asked.
impl From<&StateSample> for TickEntry {
    fn from(w: &StateSample) -> Self {
        TickEntry {
            state: w.state,
            pid: w.pid,
            extra_us: 0,
        }
    }
}

/// The header of a tick; its payload is one [`TickEntry`] per agent id.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct TickHeader {
    pub step: u64,
    /// Goes up at every roster change.
    pub epoch: u64,
    /// When the clock published the tick.
    pub t_published_ns: u64,
    /// [`swarmrt_scenario::Scenario::hash`]: an agent started with another scenario
    /// refuses to run.
    pub scenario_hash: u64,
    /// `TICK_*` flags.
    pub flags: u32,
    pub agents: u32,
    /// The clock's process: an agent that hears no tick checks that it still exists.
    pub clock_pid: u32,
    pub _pad: u32,
}

/// Tick flag: the run is over; every agent exits.
pub const TICK_STOP: u32 = 1;

/// Tick flag: republished by the bridge of the agent's host; `clock_pid` is that
/// bridge's process. An agent whose bridge is gone waits a while for another.
pub const TICK_BRIDGED: u32 = 1 << 1;

/// What the supervisor tells the clock. Its own service, one publisher: the supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Stop the run now (Ctrl-C, or a fault).
    Stop,
    /// Agent `agent`'s process `pid` exited at `exited_ns`.
    Dead {
        agent: u32,
        pid: u32,
        exited_ns: u64,
    },
    /// Agent `agent` was restarted as process `pid`.
    Respawned { agent: u32, pid: u32 },
    /// Agent `agent`'s host was cut off: its bridge is gone (from the clock host's
    /// bridge).
    Partitioned { agent: u32 },
}

/// [`Control`] as fixed-size plain data.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct ControlMessage {
    pub kind: u32,
    pub agent: u32,
    /// The agent's process (of [`Control::Dead`] and [`Control::Respawned`]).
    pub pid: u32,
    /// The process that sent it: a refused sender is recorded by this.
    pub sender: u32,
    pub at_ns: u64,
    /// The run's secret: the clock obeys only the supervisor that started it.
    pub token: u64,
}

impl From<Control> for ControlMessage {
    fn from(c: Control) -> Self {
        match c {
            Control::Stop => ControlMessage {
                kind: 1,
                ..Default::default()
            },
            Control::Dead {
                agent,
                pid,
                exited_ns,
            } => ControlMessage {
                kind: 2,
                agent,
                pid,
                at_ns: exited_ns,
                ..Default::default()
            },
            Control::Respawned { agent, pid } => ControlMessage {
                kind: 3,
                agent,
                pid,
                ..Default::default()
            },
            Control::Partitioned { agent } => ControlMessage {
                kind: 4,
                agent,
                ..Default::default()
            },
        }
    }
}

impl ControlMessage {
    /// The control it carries; `None` for an unknown kind.
    pub fn control(&self) -> Option<Control> {
        match self.kind {
            1 => Some(Control::Stop),
            2 => Some(Control::Dead {
                agent: self.agent,
                pid: self.pid,
                exited_ns: self.at_ns,
            }),
            3 => Some(Control::Respawned {
                agent: self.agent,
                pid: self.pid,
            }),
            4 => Some(Control::Partitioned { agent: self.agent }),
            _ => None,
        }
    }
}

/// What the clock asks the bridge of a remote agent's host to do to it: the kill,
/// freeze and thaw it does itself to a local agent (one service, clock → bridge).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct SignalMessage {
    pub agent: u32,
    /// [`Signal`] as a number.
    pub kind: u32,
}

/// What a [`SignalMessage`] asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    Kill,
    Freeze,
    Thaw,
}

impl SignalMessage {
    pub fn new(agent: u32, signal: Signal) -> Self {
        let kind = match signal {
            Signal::Kill => 1,
            Signal::Freeze => 2,
            Signal::Thaw => 3,
        };
        SignalMessage { agent, kind }
    }

    pub fn signal(&self) -> Option<Signal> {
        match self.kind {
            1 => Some(Signal::Kill),
            2 => Some(Signal::Freeze),
            3 => Some(Signal::Thaw),
            _ => None,
        }
    }
}

/// What the clock reports to the supervisor after each step, for the progress display.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct Progress {
    pub step: u64,
    pub gamma: f64,
    pub misses: u64,
    pub worst_step_ns: u64,
    /// When tick 0 went out (CLOCK_MONOTONIC ns): a death before it was one of the
    /// start-up.
    pub first_tick_ns: u64,
    pub live: u32,
    pub _pad: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_round_trips_through_its_plain_form() {
        for c in [
            Control::Stop,
            Control::Dead {
                agent: 3,
                pid: 99,
                exited_ns: 12,
            },
            Control::Respawned { agent: 1, pid: 7 },
            Control::Partitioned { agent: 4 },
        ] {
            assert_eq!(ControlMessage::from(c).control(), Some(c));
        }
        assert_eq!(
            ControlMessage {
                kind: 9,
                ..Default::default()
            }
            .control(),
            None
        );
    }
}
