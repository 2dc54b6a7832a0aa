//! Randomness: the sensor noise (its time-varying sigma schedule, and the draws, a pure
//! function of seed, perceiver, perceived agent and step), and the seeded streams of
//! everything else (initial state, random faults).
//!
//! The draws are defined exactly in docs/model.md ("Random streams"), so one process or
//! many, any build and any IEEE-754 machine give the same numbers.

mod draws;
mod normal;
mod philox;

pub use draws::{Draws, NoiseKey, Normals};
pub use philox::philox4x32_10;

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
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

/// A Xoshiro256++ generator on a stream chosen by purpose, so that the initial state
/// and the random faults are independent yet all derive from the one run seed.
///
/// Stream 0, `Xoshiro256PlusPlus::seed_from_u64(seed)`, draws the initial state; the
/// kinds of random fault are `long_jump()`s away (2^192 draws each). The sensor noise
/// is not a stream but a pure function ([`NoiseKey`]).
#[derive(Clone, Debug)]
pub struct SeedStream(Xoshiro256PlusPlus);

impl SeedStream {
    /// The generator of the initial state.
    pub fn for_init(seed: u64) -> Self {
        SeedStream(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// A generator `jumps` `jump()`s (2^128 draws each) from the seed's, apart from
    /// every stream of a run: for tools that draw their own test inputs.
    pub fn jumped(seed: u64, jumps: u32) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..jumps {
            rng.jump();
        }
        SeedStream(rng)
    }

    /// The generator of random fault injection (`--kill-random`): one `long_jump()` from
    /// the seed.
    pub fn for_faults(seed: u64) -> Self {
        Self::for_fault_kind(seed, 0)
    }

    /// The generator of random faults of kind `kind` (0: kills, 1: freezes, 2: slows):
    /// `kind + 1` `long_jump()`s from the seed, so adding one kind never moves another.
    pub fn for_fault_kind(seed: u64, kind: usize) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..=kind {
            rng.long_jump();
        }
        SeedStream(rng)
    }

    /// The underlying generator.
    pub fn rng(&mut self) -> &mut Xoshiro256PlusPlus {
        &mut self.0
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

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let first = |mut g: SeedStream| rand::Rng::random::<u64>(g.rng());
        assert_eq!(
            first(SeedStream::for_init(1)),
            first(SeedStream::for_init(1))
        );
        assert_ne!(
            first(SeedStream::for_init(1)),
            first(SeedStream::for_init(2))
        );
        assert_ne!(
            first(SeedStream::for_init(1)),
            first(SeedStream::jumped(1, 1))
        );
        assert_ne!(
            first(SeedStream::for_init(1)),
            first(SeedStream::for_faults(1))
        );
        assert_ne!(
            first(SeedStream::for_faults(1)),
            first(SeedStream::for_fault_kind(1, 1))
        );
    }
}
