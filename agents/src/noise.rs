//! Sensor noise: the time-varying sigma schedule and the per-agent generator.
//!
//! Reproducibility across engines rests on the draw order, fixed by docs/model.md: agent i
//! draws from its own generator, every step, for every other roster agent j in
//! ascending id order, 3 normals for p, then 3 for v, then 3 for u. One process or
//! many, the numbers are the same.

use glam::DVec3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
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
/// and every agent's noise are independent yet all derive from the one run seed.
///
/// Stream s is `Xoshiro256PlusPlus::seed_from_u64(seed)` advanced by s `jump()`s
/// (2^128 draws each, so streams never overlap). Stream 0 draws the initial state;
/// agent i's noise is stream i + 1. Xoshiro rather than ChaCha because noise is the
/// hot loop of a perturbed step (9 normals per ordered pair): it draws a normal in
/// 2.5 ns here against ChaCha8's 4.2 ns.
#[derive(Clone, Debug)]
pub struct SeedStream(Xoshiro256PlusPlus);

impl SeedStream {
    /// The generator of the initial state.
    pub fn for_init(seed: u64) -> Self {
        SeedStream(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// The noise generator of agent `id`.
    pub fn for_agent(seed: u64, id: u32) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..=id {
            rng.jump();
        }
        SeedStream(rng)
    }

    /// The generator of random fault injection (`--kill-random`): one `long_jump()` from
    /// the seed, 2^192 draws away from every `jump()` stream.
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

    /// The noise generators of agents 0..n, in O(n) jumps (for_agent each would be O(n²)).
    pub fn for_agents(seed: u64, n: usize) -> Vec<Self> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                rng.jump();
                SeedStream(rng.clone())
            })
            .collect()
    }

    /// Three independent N(0, sigma²) components, x then y then z.
    // Always: it is the hot loop of a perturbed step (9 normals per ordered pair), and
    // LLVM stops inlining it across crates once the agent step is generic.
    #[inline(always)]
    pub fn gaussian3(&mut self, sigma: f64) -> DVec3 {
        let x: f64 = StandardNormal.sample(&mut self.0);
        let y: f64 = StandardNormal.sample(&mut self.0);
        let z: f64 = StandardNormal.sample(&mut self.0);
        sigma * DVec3::new(x, y, z)
    }

    /// The underlying generator, for other draws (the initial state).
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
    fn draw_order_is_p_then_v_then_u_per_component_xyz() {
        // gaussian3(sigma) must equal sigma times three consecutive standard normals.
        let mut a = SeedStream::for_agent(7, 3);
        let mut b = SeedStream::for_agent(7, 3);
        let g = a.gaussian3(0.5);
        let raw: Vec<f64> = (0..3)
            .map(|_| StandardNormal.sample(b.rng()))
            .collect::<Vec<f64>>();
        assert_eq!(g, 0.5 * DVec3::new(raw[0], raw[1], raw[2]));
    }

    #[test]
    fn bulk_streams_equal_single_ones() {
        let all = SeedStream::for_agents(5, 4);
        for (i, mut g) in all.into_iter().enumerate() {
            assert_eq!(
                g.gaussian3(1.0),
                SeedStream::for_agent(5, i as u32).gaussian3(1.0)
            );
        }
    }

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let first = |rng: &mut SeedStream| rng.gaussian3(1.0);
        assert_eq!(
            first(&mut SeedStream::for_agent(1, 0)),
            first(&mut SeedStream::for_agent(1, 0))
        );
        assert_ne!(
            first(&mut SeedStream::for_agent(1, 0)),
            first(&mut SeedStream::for_agent(1, 1))
        );
        assert_ne!(
            first(&mut SeedStream::for_agent(1, 0)),
            first(&mut SeedStream::for_agent(2, 0))
        );
        assert_ne!(
            first(&mut SeedStream::for_init(1)),
            first(&mut SeedStream::for_agent(1, 0))
        );
    }
}
