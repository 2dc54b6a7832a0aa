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

/// How the clock process behaves.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClockOptions {
    pub run: String,
    pub mode: Mode,
    /// The run directory (it exists; see [`swarmrt_record::create_run_dir`]).
    pub out: PathBuf,
    /// How long to wait for every agent's first sample.
    pub startup_timeout: Duration,
    /// The controller's name, for the summary.
    pub controller: String,
    /// An agent silent this long is stalled (default: 1 s in lockstep and fast, 5 steps
    /// in realtime).
    pub stall_timeout: Option<Duration>,
    pub stall_policy: StallPolicy,
    /// Dead agents will be restarted: a run whose agents are all dead waits for them.
    pub respawn: bool,
    /// The clock's own real-time settings, applied first thing.
    pub rt: RtSettings,
    /// The agents' settings, for the summary (the supervisor hands them to the agents).
    pub agent_rt: RtSettings,
    /// A realtime state later than this after its tick was due is a deadline miss
    /// (default and most: dt).
    pub budget: Option<Duration>,
    /// Realtime: run the machine-stall probe ([`crate::probe`]) beside the clock.
    #[serde(default)]
    pub probe: bool,
    /// Write trace.json of this window of the run.
    #[serde(default)]
    pub trace: Option<TraceWindow>,
    /// Stop the run at the first step that breaks this rule.
    #[serde(default)]
    pub break_on: Option<BreakOn>,
    /// Serve the live page (`run --live`) on this listening socket, which the
    /// supervisor bound and kept open across the exec ([`crate::live`]).
    #[serde(default)]
    pub live_fd: Option<i32>,
    /// How long it waits for the other processes at the end (its clean-up).
    #[serde(default)]
    pub timeouts: Timeouts,
}

impl ClockOptions {
    pub fn new(run: &str, mode: Mode, out: &Path) -> Self {
        ClockOptions {
            run: run.to_string(),
            mode,
            out: out.to_path_buf(),
            startup_timeout: Duration::from_secs(60),
            controller: "flocking".into(),
            stall_timeout: None,
            stall_policy: StallPolicy::Wait,
            respawn: false,
            rt: RtSettings::default(),
            agent_rt: RtSettings::default(),
            budget: None,
            probe: false,
            trace: None,
            break_on: None,
            live_fd: None,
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
    /// Give up if no clock ever appears within this time.
    pub startup_timeout: Duration,
    /// Real-time settings, applied first thing.
    pub rt: RtSettings,
    /// This agent's host, which picks its iceoryx2 files (0: the clock's; see
    /// [`crate::transport::file_prefix_in`]).
    pub host: u32,
    /// The run directory, where a failed law leaves its traceback for the clock
    /// ([`crate::law_error`]); none for an agent started by hand.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// How long it waits for the clock, the run and its host's bridge.
    #[serde(default)]
    pub timeouts: Timeouts,
}

impl AgentOptions {
    pub fn new(run: &str, id: u32) -> Self {
        AgentOptions {
            run: run.to_string(),
            id,
            rejoin: false,
            startup_timeout: Duration::from_secs(60),
            rt: RtSettings::default(),
            host: 0,
            out: None,
            timeouts: Timeouts::default(),
        }
    }
}
