//! Sensor noise: the time-varying sigma schedule, the run's random streams, and the
//! per-agent generator of standard normals.
//!
//! Reproducibility across engines rests on the streams and the draw order, fixed by
//! docs/model.md ("Random streams"): at every step agent i draws one block of 9 normals
//! per other roster agent from its own [`NoiseStream`], and uses them in ascending id
//! order, 3 for p, then 3 for v, then 3 for u. One process or many, the numbers are the
//! same.

mod lanes;
mod seed;
mod stream;
mod xoshiro;
mod ziggurat;

pub use seed::SeedStream;
pub use stream::NoiseStream;

use serde::{Deserialize, Serialize};

/// `mean + amp · sin(freq · t + phase)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    pub mean: f64,
    #[serde(default)]
    pub amp: f64,
    #[serde(default)]
    pub freq: f64,
    #[serde(default)]
    pub phase: f64,
}

impl Sine {
    pub fn at(&self, t: f64) -> f64 {
        self.mean + self.amp * (self.freq * t + self.phase).sin()
    }
}

/// Standard deviations of the noise added to perceived p, v and u.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSchedule {
    pub sigma_p: Sine,
    pub sigma_v: Sine,
    pub sigma_u: Sine,
}

impl NoiseSchedule {
    /// The paper's schedule: sigma_p = 0.5 + 0.10 sin(5t), sigma_v = 0.2 + 0.05 sin(5t + π/4),
    /// sigma_u = 0.1 + 0.02 sin(5t + π/2).
    pub const PAPER: NoiseSchedule = NoiseSchedule {
        sigma_p: Sine {
            mean: 0.5,
            amp: 0.10,
            freq: 5.0,
            phase: 0.0,
        },
        sigma_v: Sine {
            mean: 0.2,
            amp: 0.05,
            freq: 5.0,
            phase: std::f64::consts::FRAC_PI_4,
        },
        sigma_u: Sine {
            mean: 0.1,
            amp: 0.02,
            freq: 5.0,
            phase: std::f64::consts::FRAC_PI_2,
        },
    };

    /// (sigma_p, sigma_v, sigma_u) at time t.
    pub fn sigmas(&self, t: f64) -> (f64, f64, f64) {
        (self.sigma_p.at(t), self.sigma_v.at(t), self.sigma_u.at(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_schedule_values() {
        let n = NoiseSchedule::PAPER;
        let (p, v, u) = n.sigmas(0.0);
        assert!((p - 0.5).abs() < 1e-15);
        assert!((v - (0.2 + 0.05 * std::f64::consts::FRAC_PI_4.sin())).abs() < 1e-15);
        assert!((u - 0.12).abs() < 1e-15);
        let t = std::f64::consts::PI / 10.0; // 5t = pi/2
        assert!((n.sigma_p.at(t) - 0.6).abs() < 1e-12);
    }
}
