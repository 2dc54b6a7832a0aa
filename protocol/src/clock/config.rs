//! What the clock of one run is told: the scenario's shape, the mode, the timeouts.

use swarmrt_scenario::{Mode, Scenario};

use super::MS;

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
    /// How long to wait for every agent's first sample.
    pub startup_timeout_ns: u64,
    /// Lockstep/fast: a gather this old makes the clock look for dead nodes. Realtime:
    /// the least time between two such looks.
    pub stall_timeout_ns: u64,
}

impl ClockConfig {
    /// The clock of `scenario` in `mode`, with the default timeouts.
    pub fn new(scenario: &Scenario, mode: Mode) -> Self {
        ClockConfig {
            agents: scenario.agents,
            last: scenario.steps(),
            dt: scenario.dt,
            mode,
            scenario_hash: scenario.hash(),
            kills: scenario.kill_schedule(),
            startup_timeout_ns: 60_000 * MS,
            stall_timeout_ns: 100 * MS,
        }
    }

    pub(super) fn dt_ns(&self) -> u64 {
        (self.dt * 1e9).round() as u64
    }
}
