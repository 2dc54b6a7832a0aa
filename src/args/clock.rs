//! How a clock behaves: the flags `run` and `clock` share, parsed into the one
//! [`ClockSettings`] value the clock process is handed, and the start-up wait.

use std::time::Duration;

use clap::Args;
use swarmrt_protocol::Timeouts;
use swarmrt_runtime::clock::ClockSettings;
use swarmrt_runtime::Result;
use swarmrt_scenario::{Mode, Scenario};

use super::{budget, budget_arg, timeout_arg, RtArgs, StallArgs, TimingArgs};

/// The clock's flags.
#[derive(Args, Clone, Debug)]
pub struct ClockFlags {
    #[command(flatten)]
    pub stall: StallArgs,
    #[command(flatten)]
    pub rt: RtArgs,
    /// A realtime state later than MS after its tick was due is a deadline miss
    /// (default: dt). Every mode reports the steps over it.
    #[arg(long, value_name = "MS", value_parser = budget_arg)]
    pub budget: Option<f64>,
    /// How long the clock waits for every agent's first state, and an agent for its
    /// first tick (s); agents that never appear are named.
    #[arg(long, value_name = "S", value_parser = timeout_arg,
          default_value_t = Timeouts::default().startup.as_secs_f64())]
    pub startup_timeout: f64,
    #[command(flatten)]
    pub timing: TimingArgs,
}

impl ClockFlags {
    /// The settings these flags give a clock of `scenario` in `mode`, each checked.
    pub fn settings(&self, mode: Mode, scenario: &Scenario) -> Result<ClockSettings> {
        Ok(ClockSettings {
            stall_timeout: self.stall.stall_timeout.map(Duration::from_secs_f64),
            stall_policy: self.stall.stall_policy.into(),
            budget: budget(self.budget, scenario)?,
            probe: self.timing.probe(mode)?,
            trace: self.timing.trace(),
            break_on: self.timing.break_on,
            rt: self.rt.settings(),
        })
    }

    /// The run's waits: the defaults, with the start-up's from `--startup-timeout`.
    pub fn timeouts(&self) -> Timeouts {
        Timeouts {
            startup: Duration::from_secs_f64(self.startup_timeout),
            ..Timeouts::default()
        }
    }
}
