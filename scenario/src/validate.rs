//! Validation of a scenario, field by field: every message names the field and the
//! accepted range.

use swarmrt_agents::{AgentParams, Sine};

use crate::error::InputError;
use crate::scenario::{Scenario, MAX_AGENTS, MAX_STEPS};

impl Scenario {
    /// Checks every field; the error names the field and the accepted range.
    pub fn validate(&self) -> Result<(), InputError> {
        self.check_shape()?;
        check_params("params", &self.params)?;
        self.check_delay("params", &self.params)?;
        for (i, o) in self.overrides.iter().enumerate() {
            if o.id >= self.agents {
                return Err(InputError::range(
                    format!("agent[{i}].id"),
                    o.id,
                    format!("must be an agent id in 0..={}", self.agents - 1),
                ));
            }
        }
        for (id, p) in self.agent_params().iter().enumerate() {
            if self.overrides.iter().any(|o| o.id == id) {
                let prefix = format!("agent[id = {id}]");
                check_params(&prefix, p)?;
                self.check_delay(&prefix, p)?;
            }
        }
        if let Some(n) = &self.noise {
            check_sine("noise.sigma_p", &n.sigma_p)?;
            check_sine("noise.sigma_v", &n.sigma_v)?;
            check_sine("noise.sigma_u", &n.sigma_u)?;
        }
        if self.init.file.is_none() {
            within(
                "init.side",
                self.init.side,
                Range::above(0.0, MAX_LENGTH),
                "m",
            )?;
            within(
                "init.speed_sigma",
                self.init.speed_sigma,
                Range::from(0.0, MAX_SPEED),
                "m/s",
            )?;
        }
        self.check_faults()
    }

    /// The name, the swarm's size, dt and the duration.
    fn check_shape(&self) -> Result<(), InputError> {
        let name_ok = !self.name.is_empty()
            && self.name.len() <= 64
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !name_ok {
            return Err(InputError::range(
                "name",
                format!("{:?}", self.name),
                "must be 1 to 64 characters of A-Z a-z 0-9 . _ -",
            ));
        }
        if !(2..=MAX_AGENTS).contains(&self.agents) {
            return Err(InputError::range(
                "agents",
                self.agents,
                format!("must be an integer in 2..={MAX_AGENTS}"),
            ));
        }
        within("dt", self.dt, Range::above(0.0, MAX_DT), "s")?;
        positive("duration", self.duration)?;
        let k = self.duration / self.dt;
        if !(0.5..=MAX_STEPS as f64).contains(&k) {
            return Err(InputError::range(
                "duration",
                self.duration,
                format!(
                    "duration / dt must round to 1..={MAX_STEPS} steps (dt = {})",
                    self.dt
                ),
            ));
        }
        Ok(())
    }

    /// The scheduled kills and the timing faults: of the run's agents, within its time.
    fn check_faults(&self) -> Result<(), InputError> {
        for (i, kill) in self.kills.iter().enumerate() {
            if kill.agent >= self.agents {
                return Err(InputError::range(
                    format!("kill[{i}].agent"),
                    kill.agent,
                    format!("must be an agent id in 0..={}", self.agents - 1),
                ));
            }
            if !(kill.at.is_finite() && kill.at >= 0.0 && kill.at <= self.duration) {
                return Err(InputError::range(
                    format!("kill[{i}].at"),
                    kill.at,
                    format!("must be a time in [0, {}] s", self.duration),
                ));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            f.validate(i, self.agents, self.duration)?;
        }
        Ok(())
    }

    /// A delay the delay queues can hold: `tau` of at most [`MAX_DELAY_STEPS`] steps.
    fn check_delay(&self, prefix: &str, p: &AgentParams) -> Result<(), InputError> {
        if p.delay_steps(self.dt) > MAX_DELAY_STEPS {
            return Err(InputError::range(
                format!("{prefix}.tau"),
                p.tau,
                format!(
                    "must be at most {MAX_DELAY_STEPS} steps of dt = {} s, that is <= {} s",
                    self.dt,
                    MAX_DELAY_STEPS as f64 * self.dt
                ),
            ));
        }
        Ok(())
    }
}

/// The physical bounds of a scenario's quantities. They are wide (a swarm of robots or
/// of simulated vehicles fits well inside) and keep every product of the model finite:
/// no position, speed or noise draw can overflow to infinity.
pub const MAX_DT: f64 = 10.0;
/// Lengths: sensing radius, spacing, the initial cube, initial positions (m).
pub const MAX_LENGTH: f64 = 1e4;
/// Speeds: `v_max`, initial speeds (m/s).
pub const MAX_SPEED: f64 = 1e3;
/// Accelerations: `u_max` (m/s²).
pub const MAX_ACCEL: f64 = 1e4;
/// Times: the prediction horizon `t_ph`, the delay `tau` (s).
pub const MAX_TIME: f64 = 100.0;
/// The delay queues hold at most this many steps.
pub const MAX_DELAY_STEPS: u64 = 1000;
/// A noise sigma's mean (in the unit of what it perturbs).
pub const MAX_SIGMA: f64 = 1e3;
/// A noise schedule's frequency (Hz) and phase (rad), in absolute value.
pub const MAX_FREQ: f64 = 1e3;
pub const MAX_PHASE: f64 = 1e3;

/// An accepted interval: `lo` included or not, `hi` included.
#[derive(Clone, Copy)]
struct Range {
    lo: f64,
    hi: f64,
    lo_included: bool,
}

impl Range {
    /// `(lo, hi]`.
    fn above(lo: f64, hi: f64) -> Self {
        Range {
            lo,
            hi,
            lo_included: false,
        }
    }

    /// `[lo, hi]`.
    fn from(lo: f64, hi: f64) -> Self {
        Range {
            lo,
            hi,
            lo_included: true,
        }
    }

    fn contains(&self, v: f64) -> bool {
        v.is_finite() && v <= self.hi && (v > self.lo || (self.lo_included && v == self.lo))
    }
}

/// `field = v` must lie in `range` (of `unit`).
fn within(field: &str, v: f64, range: Range, unit: &str) -> Result<(), InputError> {
    if range.contains(v) {
        return Ok(());
    }
    let open = if range.lo_included { '[' } else { '(' };
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    Err(InputError::range(
        field,
        number(v),
        format!("must be in {open}{}, {}]{unit}", range.lo, range.hi),
    ))
}

/// `v` as a person reads it: 1e308, not 309 digits.
fn number(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

fn positive(field: &str, v: f64) -> Result<(), InputError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(InputError::range(field, v, "must be finite and > 0"))
    }
}

fn check_params(prefix: &str, p: &AgentParams) -> Result<(), InputError> {
    let f = |name: &str| format!("{prefix}.{name}");
    within(&f("r"), p.r, Range::above(0.0, MAX_LENGTH), "m")?;
    within(&f("delta"), p.delta, Range::from(0.0, MAX_LENGTH), "m")?;
    if !(p.theta.is_finite() && (0.0..=1.0).contains(&p.theta)) {
        return Err(InputError::range(
            format!("{prefix}.theta"),
            p.theta,
            "must be in [0, 1]",
        ));
    }
    within(&f("t_ph"), p.t_ph, Range::from(0.0, MAX_TIME), "s")?;
    within(&f("tau"), p.tau, Range::from(0.0, MAX_TIME), "s")?;
    within(&f("v_max"), p.v_max, Range::above(0.0, MAX_SPEED), "m/s")?;
    within(&f("u_max"), p.u_max, Range::above(0.0, MAX_ACCEL), "m/s²")?;
    Ok(())
}

fn check_sine(prefix: &str, s: &Sine) -> Result<(), InputError> {
    within(
        &format!("{prefix}.mean"),
        s.mean,
        Range::from(0.0, MAX_SIGMA),
        "",
    )?;
    if !(s.amp.is_finite() && s.amp.abs() <= s.mean) {
        return Err(InputError::range(
            format!("{prefix}.amp"),
            s.amp,
            format!(
                "must satisfy |amp| <= mean = {} (a sigma is never negative)",
                s.mean
            ),
        ));
    }
    within(
        &format!("{prefix}.freq"),
        s.freq,
        Range::from(-MAX_FREQ, MAX_FREQ),
        "Hz",
    )?;
    within(
        &format!("{prefix}.phase"),
        s.phase,
        Range::from(-MAX_PHASE, MAX_PHASE),
        "rad",
    )?;
    Ok(())
}
