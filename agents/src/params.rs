//! Per-agent parameters and the readings of docs/model.md.

use serde::{Deserialize, Serialize};

/// The parameters of one agent. Every field may differ per agent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentParams {
    /// Interaction radius r (m).
    pub r: f64,
    /// Spatial offset delta: equilibrium spacing is delta·|N_i|.
    pub delta: f64,
    /// Blending theta in [0, 1]: 0 is reactive, 1 fully anticipatory.
    pub theta: f64,
    /// Prediction horizon t_ph (s).
    pub t_ph: f64,
    /// Perception / communication delay tau (s).
    pub tau: f64,
    /// Velocity bound v_max (m/s).
    pub v_max: f64,
    /// Control bound u_max (m/s²).
    pub u_max: f64,
}

impl AgentParams {
    /// The paper's FDA agent (theta = 0.8), without delay.
    pub const PAPER_FDA: AgentParams = AgentParams {
        r: 7.5,
        delta: 1.0,
        theta: 0.8,
        t_ph: 1.0,
        tau: 0.0,
        v_max: 4.0,
        u_max: 8.0,
    };

    /// The paper's reactive agent: the same law with theta = 0.
    pub const PAPER_REACTIVE: AgentParams = AgentParams {
        theta: 0.0,
        ..Self::PAPER_FDA
    };

    /// d = round(tau / dt): how many steps old the samples this agent perceives are.
    pub fn delay_steps(&self, dt: f64) -> u64 {
        (self.tau / dt).round() as u64
    }
}

/// Which positions decide the neighbourhood N_i.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Neighbors {
    /// From the perceived (delayed, noisy) positions: the default.
    #[default]
    Perceived,
    /// From the true current positions p_j[k].
    True,
}

/// Which own state agent i uses in its law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OwnState {
    /// Its own p_i[k], v_i[k]: the default.
    #[default]
    Current,
    /// Its own state from the same delayed step as its neighbours (pure input delay).
    Delayed,
}

/// The reading of docs/model.md that a run uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    #[serde(default)]
    pub neighbors: Neighbors,
    #[serde(default)]
    pub own_state: OwnState,
}
