//! Validation of a scenario, field by field: every message names the field and the
//! accepted range.

use swarmrt_agents::{AgentParams, Sine};

use crate::error::InputError;
use crate::scenario::{Scenario, MAX_AGENTS, MAX_STEPS};

impl Scenario {
    /// Checks every field; the error names the field and the accepted range.
    pub fn validate(&self) -> Result<(), InputError> {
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
        positive("dt", self.dt)?;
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
        check_params("params", &self.params)?;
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
                check_params(&format!("agent[id = {id}]"), p)?;
            }
        }
        if let Some(n) = &self.noise {
            check_sine("noise.sigma_p", &n.sigma_p)?;
            check_sine("noise.sigma_v", &n.sigma_v)?;
            check_sine("noise.sigma_u", &n.sigma_u)?;
        }
        if self.init.file.is_none() {
            positive("init.side", self.init.side)?;
            non_negative("init.speed_sigma", self.init.speed_sigma)?;
        }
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
}

fn positive(field: &str, v: f64) -> Result<(), InputError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(InputError::range(field, v, "must be finite and > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), InputError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(InputError::range(field, v, "must be finite and >= 0"))
    }
}

fn check_params(prefix: &str, p: &AgentParams) -> Result<(), InputError> {
    positive(&format!("{prefix}.r"), p.r)?;
    non_negative(&format!("{prefix}.delta"), p.delta)?;
    if !(p.theta.is_finite() && (0.0..=1.0).contains(&p.theta)) {
        return Err(InputError::range(
            format!("{prefix}.theta"),
            p.theta,
            "must be in [0, 1]",
        ));
    }
    non_negative(&format!("{prefix}.t_ph"), p.t_ph)?;
    non_negative(&format!("{prefix}.tau"), p.tau)?;
    positive(&format!("{prefix}.v_max"), p.v_max)?;
    positive(&format!("{prefix}.u_max"), p.u_max)?;
    Ok(())
}

fn check_sine(prefix: &str, s: &Sine) -> Result<(), InputError> {
    non_negative(&format!("{prefix}.mean"), s.mean)?;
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
    for (field, v) in [("freq", s.freq), ("phase", s.phase)] {
        if !v.is_finite() {
            return Err(InputError::range(
                format!("{prefix}.{field}"),
                v,
                "must be finite",
            ));
        }
    }
    Ok(())
}
