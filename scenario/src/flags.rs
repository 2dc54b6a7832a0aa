//! The command line's scenario flags (`--agents`, `--seed`, `--kill`, the random faults)
//! and how they change a scenario; [`ScenarioSource`], a scenario as a process is told it.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::fault::{random_faults, Fault};
use crate::scenario::{random_kills, Kill, Scenario};

/// What the scenario flags of the command line (`--agents`, `--seed`, `--kill`, ...) change.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioFlags {
    pub agents: Option<usize>,
    pub seed: Option<u64>,
    pub duration: Option<f64>,
    pub init: Option<PathBuf>,
    pub kills: Vec<Kill>,
    /// Random kills per second of sim time (`--kill-random`), drawn from the seed.
    pub kill_random: Option<f64>,
    /// Freezes and slow agents (`--freeze`, `--slow`).
    pub faults: Vec<Fault>,
    /// `--freeze-random RATE:DUR`: rate per second of sim time, freeze length (s).
    pub freeze_random: Option<(f64, f64)>,
    /// `--slow-random RATE:DUR:MS`: rate, window length (s), extra compute (ms).
    pub slow_random: Option<(f64, f64, f64)>,
    /// The law's `[controller]` values, resolved, set over the scenario's: for a process
    /// that does not run the law (a bridge started by hand) but must see the scenario,
    /// and its hash, as the processes that run it do.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub controller: std::collections::BTreeMap<String, f64>,
}

/// Where a process gets its scenario: a TOML file or a built-in name, and the flags
/// that change it. What `run` hands its processes is the resolved file, no flags.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSource {
    /// A scenario TOML file or a built-in name.
    pub spec: String,
    #[serde(default)]
    pub flags: ScenarioFlags,
}

impl ScenarioSource {
    /// The scenario of a file or a built-in name, with no flags.
    pub fn file(spec: impl Into<String>) -> Self {
        ScenarioSource {
            spec: spec.into(),
            flags: ScenarioFlags::default(),
        }
    }

    /// The validated scenario.
    pub fn resolve(&self) -> Result<Scenario, InputError> {
        let mut scenario = Scenario::load(&self.spec)?;
        scenario.apply(&self.flags)?;
        Ok(scenario)
    }
}

fn check_rate(flag: &str, rate: f64) -> Result<(), InputError> {
    if rate.is_finite() && rate > 0.0 && rate <= 1000.0 {
        Ok(())
    } else {
        Err(InputError::range(
            flag,
            rate,
            "RATE must be in (0, 1000] faults per second",
        ))
    }
}

impl Scenario {
    /// Applies the common CLI flags, then validates.
    pub fn apply(&mut self, o: &ScenarioFlags) -> Result<(), InputError> {
        if let Some(n) = o.agents {
            self.agents = n;
        }
        if let Some(seed) = o.seed {
            self.seed = seed;
        }
        if let Some(t) = o.duration {
            self.duration = t;
        }
        if let Some(file) = &o.init {
            self.init.file = Some(file.clone());
        }
        self.kills.extend(o.kills.iter().copied());
        self.controller
            .extend(o.controller.iter().map(|(k, v)| (k.clone(), *v)));
        if let Some(rate) = o.kill_random {
            if !(rate.is_finite() && rate > 0.0 && rate <= 1000.0) {
                return Err(InputError::range(
                    "--kill-random",
                    rate,
                    "must be a rate in (0, 1000] kills per second",
                ));
            }
            self.validate()?;
            let random = random_kills(self.agents, self.duration, self.dt, rate, self.seed);
            self.kills.extend(random);
        }
        self.faults.extend(o.faults.iter().copied());
        if let Some((rate, duration)) = o.freeze_random {
            check_rate("--freeze-random", rate)?;
            self.validate()?;
            let mut stream = swarmrt_agents::SeedStream::for_fault_kind(self.seed, 1);
            let (n, t, dt) = (self.agents, self.duration, self.dt);
            self.faults
                .extend(random_faults(n, t, dt, rate, &mut stream, |agent, at| {
                    Fault::Freeze {
                        agent,
                        at,
                        duration,
                    }
                }));
        }
        if let Some((rate, duration, extra_ms)) = o.slow_random {
            check_rate("--slow-random", rate)?;
            self.validate()?;
            let mut stream = swarmrt_agents::SeedStream::for_fault_kind(self.seed, 2);
            let (n, t, dt) = (self.agents, self.duration, self.dt);
            self.faults
                .extend(random_faults(n, t, dt, rate, &mut stream, |agent, at| {
                    Fault::Slow {
                        agent,
                        at,
                        duration,
                        extra_ms,
                    }
                }));
        }
        self.validate()
    }
}
