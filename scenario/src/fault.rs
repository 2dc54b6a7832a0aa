//! Timing faults: they change when an agent answers, never what it computes, so a
//! lockstep run with them is bit-identical to one without (and to `simulate`).
//!
//! Kills are the other fault; they live in [`crate::Kill`] because they change the
//! roster, and so the trajectory.

use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::steps::kill_step;

/// The longest freeze a scenario may ask for (s of wall time).
pub const MAX_FREEZE_S: f64 = 600.0;
/// The most extra compute a slow agent may burn per step (ms).
pub const MAX_EXTRA_MS: f64 = 10_000.0;

/// One `[[fault]]` entry of a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Fault {
    /// The clock freezes the agent's process (SIGSTOP) at the step boundary nearest to
    /// sim time `at` and lets it go on (SIGCONT) `duration` seconds of wall time later.
    /// Files written before the fault was called a freeze say `kind = "stall"`.
    #[serde(alias = "stall")]
    Freeze {
        agent: usize,
        at: f64,
        duration: f64,
    },
    /// From the step boundary nearest to `at`, for `duration` seconds of sim time, the
    /// agent burns `extra_ms` of extra CPU in every step, inside its compute stage.
    Slow {
        agent: usize,
        at: f64,
        duration: f64,
        extra_ms: f64,
    },
}

/// A freeze in steps and nanoseconds, as the clock carries it out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct FreezeAt {
    pub step: u64,
    pub agent: usize,
    pub duration_ns: u64,
}

/// A slow window: agent `agent` burns `extra_us` in each step of `from..to`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct SlowWindow {
    pub from: u64,
    pub to: u64,
    pub agent: usize,
    pub extra_us: u32,
}

impl Fault {
    pub fn agent(&self) -> usize {
        match *self {
            Fault::Freeze { agent, .. } | Fault::Slow { agent, .. } => agent,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Fault::Freeze { .. } => "freeze",
            Fault::Slow { .. } => "slow",
        }
    }

    /// Checks entry `i` of a scenario of `agents` agents and `duration` seconds.
    pub fn validate(&self, i: usize, agents: usize, duration: f64) -> Result<(), InputError> {
        let field = |name: &str| format!("fault[{i}].{name}");
        if self.agent() >= agents {
            return Err(InputError::range(
                field("agent"),
                self.agent(),
                format!("must be an agent id in 0..={}", agents - 1),
            ));
        }
        let (at, dur) = match *self {
            Fault::Freeze {
                at, duration: d, ..
            }
            | Fault::Slow {
                at, duration: d, ..
            } => (at, d),
        };
        if !(at.is_finite() && (0.0..=duration).contains(&at)) {
            return Err(InputError::range(
                field("at"),
                at,
                format!("must be a time in [0, {duration}] s"),
            ));
        }
        let (dur_ok, range) = match self {
            Fault::Freeze { .. } => (
                dur > 0.0 && dur <= MAX_FREEZE_S,
                format!("must be a wall time in (0, {MAX_FREEZE_S}] s"),
            ),
            Fault::Slow { .. } => (dur > 0.0, "must be a sim time > 0 s".to_string()),
        };
        if !(dur.is_finite() && dur_ok) {
            return Err(InputError::range(field("duration"), dur, range));
        }
        if let Fault::Slow { extra_ms, .. } = *self {
            if !(extra_ms.is_finite() && extra_ms > 0.0 && extra_ms <= MAX_EXTRA_MS) {
                return Err(InputError::range(
                    field("extra_ms"),
                    extra_ms,
                    format!("must be in (0, {MAX_EXTRA_MS}] ms"),
                ));
            }
        }
        Ok(())
    }
}

/// The freezes of `faults` in the order they happen.
pub fn freeze_schedule(faults: &[Fault], dt: f64) -> Vec<FreezeAt> {
    let mut out: Vec<FreezeAt> = faults
        .iter()
        .filter_map(|f| match *f {
            Fault::Freeze {
                agent,
                at,
                duration,
            } => Some(FreezeAt {
                step: kill_step(at, dt),
                agent,
                duration_ns: (duration * 1e9).round() as u64,
            }),
            Fault::Slow { .. } => None,
        })
        .collect();
    out.sort_unstable();
    out
}

/// The slow windows of `faults`, by first step.
pub fn slow_schedule(faults: &[Fault], dt: f64) -> Vec<SlowWindow> {
    let mut out: Vec<SlowWindow> = faults
        .iter()
        .filter_map(|f| match *f {
            Fault::Slow {
                agent,
                at,
                duration,
                extra_ms,
            } => {
                let from = kill_step(at, dt);
                let steps = ((duration / dt).round() as u64).max(1);
                Some(SlowWindow {
                    from,
                    to: from + steps,
                    agent,
                    extra_us: (extra_ms * 1e3).round().min(u32::MAX as f64) as u32,
                })
            }
            Fault::Freeze { .. } => None,
        })
        .collect();
    out.sort_unstable();
    out
}

/// A random fault schedule of one kind: a Poisson process of `rate` faults per second
/// of sim time over random agents, drawn from `stream` of the seed. `make(agent, at)`
/// builds each fault; times fall on step boundaries.
pub fn random_faults(
    agents: usize,
    duration: f64,
    dt: f64,
    rate: f64,
    stream: &mut swarmrt_agents::SeedStream,
    make: impl Fn(usize, f64) -> Fault,
) -> Vec<Fault> {
    use rand::Rng;
    let rng = stream.rng();
    let mut faults = Vec::new();
    let mut t = 0.0;
    if rate <= 0.0 {
        return faults;
    }
    loop {
        let u: f64 = rng.random::<f64>();
        t += -(1.0 - u).ln() / rate;
        let at = (t / dt).round() * dt;
        if at > duration {
            break;
        }
        faults.push(make(rng.random_range(0..agents), at));
    }
    faults
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_round_to_step_boundaries() {
        let faults = [
            Fault::Slow {
                agent: 1,
                at: 0.5,
                duration: 0.1,
                extra_ms: 2.5,
            },
            Fault::Freeze {
                agent: 0,
                at: 0.41,
                duration: 1.5,
            },
        ];
        assert_eq!(
            freeze_schedule(&faults, 0.02),
            vec![FreezeAt {
                step: 21,
                agent: 0,
                duration_ns: 1_500_000_000
            }]
        );
        assert_eq!(
            slow_schedule(&faults, 0.02),
            vec![SlowWindow {
                from: 25,
                to: 30,
                agent: 1,
                extra_us: 2500
            }]
        );
    }

    #[test]
    fn validation_names_the_field_and_range() {
        let f = Fault::Slow {
            agent: 0,
            at: 1.0,
            duration: 1.0,
            extra_ms: 0.0,
        };
        let e = f.validate(2, 4, 10.0).unwrap_err().to_string();
        assert_eq!(e, "fault[2].extra_ms = 0: must be in (0, 10000] ms");
        let f = Fault::Freeze {
            agent: 4,
            at: 1.0,
            duration: 1.0,
        };
        let e = f.validate(0, 4, 10.0).unwrap_err().to_string();
        assert_eq!(e, "fault[0].agent = 4: must be an agent id in 0..=3");
        let f = Fault::Freeze {
            agent: 0,
            at: 1.0,
            duration: 900.0,
        };
        let e = f.validate(0, 4, 10.0).unwrap_err().to_string();
        assert!(e.starts_with("fault[0].duration = 900: must be a wall time in (0, 600] s"));
    }

    #[test]
    fn a_freeze_is_written_freeze_and_read_under_its_old_name_too() {
        #[derive(Deserialize, Serialize)]
        struct File {
            fault: Vec<Fault>,
        }
        let f = Fault::Freeze {
            agent: 3,
            at: 1.0,
            duration: 0.5,
        };
        let text = toml::to_string(&File { fault: vec![f] }).unwrap();
        assert!(text.contains("kind = \"freeze\""), "{text}");
        for kind in ["freeze", "stall"] {
            let old =
                format!("[[fault]]\nkind = \"{kind}\"\nagent = 3\nat = 1.0\nduration = 0.5\n");
            let read: File = toml::from_str(&old).unwrap();
            assert_eq!(read.fault, [f]);
        }
    }
}
