//! How the clock of a multi-process run paces and waits: part of a run's configuration.

use serde::{Deserialize, Serialize};

/// How the clock paces the steps and how long it waits for the agents.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Wait for every live agent; paced at dt when the swarm keeps up. Deterministic:
    /// equals `simulate` bit for bit.
    Lockstep,
    /// Paced at dt against absolute deadlines; a state not in by its deadline is a
    /// deadline miss, and the neighbours perceive the stale sample.
    Realtime,
    /// Wait for every live agent, unpaced: as fast as the machine allows.
    Fast,
}

impl Mode {
    pub const ALL: [Mode; 3] = [Mode::Lockstep, Mode::Realtime, Mode::Fast];

    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
            Mode::Fast => "fast",
        }
    }

    /// Whether ticks wait for their instant t0 + k·dt.
    pub fn paced(self) -> bool {
        self != Mode::Fast
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("`{s}`: expected lockstep, realtime or fast"))
    }
}
