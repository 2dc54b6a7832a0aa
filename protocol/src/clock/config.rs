//! What the clock of one run is told: the scenario's shape, the mode, the timeouts.

use swarmrt_scenario::{FreezeAt, Mode, Scenario, SlowWindow};

use super::MS;
use crate::timeouts::{ns, Timeouts};

/// What the clock of one run needs to know.
#[derive(Clone, Debug)]
pub struct ClockConfig {
    pub agents: usize,
    /// K: the last step.
    pub last: u64,
    pub dt: f64,
    pub mode: Mode,
    pub scenario_hash: u64,
    /// Scheduled kills as (step, agent), in order.
    pub kills: Vec<(u64, usize)>,
    /// Injected freezes, in order.
    pub freezes: Vec<FreezeAt>,
    /// Slow windows, by first step.
    pub slows: Vec<SlowWindow>,
    /// A realtime state not in this long after its tick was due is a deadline miss
    /// (default dt; [`super::ClockCore::new`] caps it at dt).
    pub budget_ns: u64,
    /// How long to wait for every agent's first sample.
    pub startup_timeout_ns: u64,
    /// Lockstep/fast: a gather this old makes the clock look for dead agents. Realtime:
    /// the least time between two such looks.
    pub reap_after_ns: u64,
    /// An agent silent this long in a gather is stalled (lockstep/fast: time since the
    /// tick; realtime: rounded up to whole steps of silence).
    pub stall_timeout_ns: u64,
    /// What a stall does to the agent.
    pub stall_policy: StallPolicy,
    /// The run's secret, carried by every sample and control message of the processes
    /// the supervisor started; `None` for a run started by hand.
    pub token: Option<u64>,
    /// Dead agents are restarted: a run whose agents are all dead waits for them.
    pub respawn: bool,
    /// The clock's own process id, told to the agents in every tick.
    pub pid: u32,
    /// Hand every answer's stamps to the shell, once a step ([`super::Action::Timeline`]):
    /// for a timeline trace.
    pub timeline: bool,
    /// Stop the run at the first step that breaks this rule.
    pub break_on: Option<super::BreakOn>,
}

/// What the clock does with a stalled agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StallPolicy {
    /// Keep waiting for it (lockstep stays deterministic).
    Wait,
    /// Take it out of the roster; the run goes on without it.
    Drop,
}

impl std::str::FromStr for StallPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "wait" => Ok(StallPolicy::Wait),
            "drop" => Ok(StallPolicy::Drop),
            _ => Err(format!("`{s}`: expected wait or drop")),
        }
    }
}

impl ClockConfig {
    /// The clock of `scenario` in `mode`, waiting as `t` says. `scenario_hash` is the
    /// scenario's digest (`Scenario::hash`), which every tick carries.
    pub fn new(scenario: &Scenario, scenario_hash: u64, mode: Mode, t: &Timeouts) -> Self {
        ClockConfig {
            agents: scenario.agents,
            last: scenario.steps(),
            dt: scenario.dt,
            mode,
            scenario_hash,
            kills: scenario.kill_schedule(),
            freezes: scenario.freeze_schedule(),
            slows: scenario.slow_schedule(),
            budget_ns: (scenario.dt * 1e9).round() as u64,
            startup_timeout_ns: ns(t.startup),
            reap_after_ns: 100 * MS,
            stall_timeout_ns: Self::default_stall_timeout_ns(mode, scenario.dt),
            stall_policy: StallPolicy::Wait,
            token: None,
            respawn: false,
            pid: 0,
            timeline: false,
            break_on: None,
        }
    }

    /// 1 s in lockstep and fast; 5 steps in realtime.
    pub fn default_stall_timeout_ns(mode: Mode, dt: f64) -> u64 {
        match mode {
            Mode::Realtime => 5 * (dt * 1e9).round() as u64,
            Mode::Lockstep | Mode::Fast => 1_000 * MS,
        }
    }

    pub(super) fn dt_ns(&self) -> u64 {
        (self.dt * 1e9).round() as u64
    }
}
