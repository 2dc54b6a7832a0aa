//! What a clock or an agent process is told: its options, plain data that a
//! [`crate::launch::Launch`] carries to it. Kept apart from the shells that act on
//! them, so that the launch value depends on no shell.

use std::path::{Path, PathBuf};
use std::time::Duration;

use swarmrt_protocol::clock::BreakOn;
use swarmrt_protocol::{StallPolicy, Timeouts};
use swarmrt_record::timeline::TraceWindow;
use swarmrt_scenario::Mode;

use crate::rt::RtSettings;

/// What a person chooses of how a clock behaves: `run`'s and `clock`'s flags, as one
/// value that travels unchanged from the command line into the clock process. Every
/// default is written here once (the waits are in [`Timeouts`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ClockSettings {
    /// An agent silent this long is stalled (none: 1 s in lockstep and fast, 5 steps in
    /// realtime; see `ClockConfig::default_stall_timeout_ns`).
    pub stall_timeout: Option<Duration>,
    pub stall_policy: StallPolicy,
    /// A realtime state later than this after its tick was due is a deadline miss
    /// (none, and at most: dt).
    pub budget: Option<Duration>,
    /// Realtime: run the machine-stall probe ([`crate::probe`]) beside the clock.
    pub probe: bool,
    /// Write trace.json of this window of the run.
    pub trace: Option<TraceWindow>,
    /// Stop the run at the first step that breaks this rule.
    pub break_on: Option<BreakOn>,
    /// The clock's own real-time settings, applied first thing.
    pub rt: RtSettings,
}

impl Default for ClockSettings {
    fn default() -> Self {
        ClockSettings {
            stall_timeout: None,
            stall_policy: StallPolicy::Wait,
            budget: None,
            probe: false,
            trace: None,
            break_on: None,
            rt: RtSettings::default(),
        }
    }
}

/// How the clock process behaves: which run it ticks, where it records, and the
/// settings and waits it was given.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClockOptions {
    pub run: String,
    pub mode: Mode,
    /// The run directory (it exists; see [`swarmrt_record::create_run_dir`]).
    pub out: PathBuf,
    /// The controller's name, for the summary.
    pub controller: String,
    /// Dead agents will be restarted: a run whose agents are all dead waits for them.
    pub respawn: bool,
    /// The agents' real-time settings, for the summary (the supervisor hands them to
    /// the agents).
    pub agent_rt: RtSettings,
    /// Serve the live page (`run --live`) on this listening socket, which the
    /// supervisor bound and kept open across the exec ([`crate::live`]).
    #[serde(default)]
    pub live_fd: Option<i32>,
    #[serde(default)]
    pub settings: ClockSettings,
    /// How long it waits for the agents at the start and for the other processes at
    /// the end (its clean-up).
    #[serde(default)]
    pub timeouts: Timeouts,
}

impl ClockOptions {
    pub fn new(run: &str, mode: Mode, out: &Path) -> Self {
        ClockOptions {
            run: run.to_string(),
            mode,
            out: out.to_path_buf(),
            controller: "flocking".into(),
            respawn: false,
            agent_rt: RtSettings::default(),
            live_fd: None,
            settings: ClockSettings::default(),
            timeouts: Timeouts::default(),
        }
    }
}

/// How an agent process behaves.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentOptions {
    pub run: String,
    pub id: u32,
    /// Resume from the last sample the clock has of this agent, and rejoin the roster.
    pub rejoin: bool,
    /// Real-time settings, applied first thing.
    pub rt: RtSettings,
    /// This agent's host, which picks its iceoryx2 files (0: the clock's; see
    /// [`crate::transport::file_prefix_in`]).
    pub host: u32,
    /// The run directory, where a failed law leaves its traceback for the clock
    /// ([`crate::law_error`]); none for an agent started by hand.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// How long it waits for the clock (its first tick, its silence), the run and its
    /// host's bridge.
    #[serde(default)]
    pub timeouts: Timeouts,
}

impl AgentOptions {
    pub fn new(run: &str, id: u32) -> Self {
        AgentOptions {
            run: run.to_string(),
            id,
            rejoin: false,
            rt: RtSettings::default(),
            host: 0,
            out: None,
            timeouts: Timeouts::default(),
        }
    }
}
