//! The perception noise of one agent: nine standard normals for every agent it
//! perceives at every step, each a pure function of (seed, perceiver, perceived, step).
//!
//! Being pure, a draw does not depend on the roster, on which samples arrived, on what
//! was drawn before or on the process that draws it; a respawned agent draws what the
//! agent it replaces would have drawn. It also means that one agent's draws of a step
//! can be made in one batch, vectorised across the agents it perceives ([`Draws`]).

use std::ops::Range;

use super::normal::{box_muller, box_muller_first};
use super::philox::philox4x32_10;

/// The normals of one perceived agent: p's x, y, z, then v's, then u's.
pub type Normals = [f32; 9];

/// Whose noise: the run seed and the perceiving agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NoiseKey {
    pub seed: u64,
    pub agent: u32,
}

impl NoiseKey {
    pub fn new(seed: u64, agent: u32) -> Self {
        NoiseKey { seed, agent }
    }

    fn key(&self) -> [u32; 2] {
        [self.seed as u32, (self.seed >> 32) as u32]
    }

    /// The normals this agent perceives agent `of` by at `step` (one at a time; see
    /// [`Draws::fill`] for a batch, which gives the same bits).
    pub fn normals(&self, of: u32, step: u64) -> Normals {
        let mut z = [0.0; 9];
        for (q, triple) in z.chunks_exact_mut(3).enumerate() {
            triple.copy_from_slice(&self.triple(of, step, q));
        }
        z
    }

    /// The x, y, z normals of quantity `q` (0: p, 1: v, 2: u) alone.
    pub fn triple(&self, of: u32, step: u64, q: usize) -> [f32; 3] {
        let (x, y, z) = triple3(self.key(), counter(of, self.agent, step, q as u32));
        [x, y, z]
    }
}

/// The counter of quantity `q` (0: p, 1: v, 2: u) of the pair (perceiver `i`,
/// perceived `j`) at step `k`: (j, i, k mod 2^32, 4·⌊k/2^32⌋ + q).
#[inline(always)]
fn counter(j: u32, i: u32, k: u64, q: u32) -> [u32; 4] {
    [
        j,
        i,
        k as u32,
        ((k >> 32) as u32).wrapping_mul(4).wrapping_add(q),
    ]
}

/// One quantity's three normals: Box-Muller of words 0 and 1, and the first of words 2
/// and 3.
#[inline(always)]
fn triple3(key: [u32; 2], c: [u32; 4]) -> (f32, f32, f32) {
    let w = philox4x32_10(c, key);
    let (x, y) = box_muller(w[0], w[1]);
    (x, y, box_muller_first(w[2], w[3]))
}

/// One step's normals of one agent for a batch of perceived agents, in columns so the
/// kernel writes each with plain vector stores.
#[derive(Clone, Debug, Default)]
pub struct Draws {
    z: [Vec<f32>; 9],
}

impl Draws {
    /// Draws `key`'s normals of the quantities `qs` (0: p, 1: v, 2: u) at `step` for
    /// every agent of `of`, in that order; the other quantities' columns are left as
    /// they were.
    pub fn fill(&mut self, key: NoiseKey, step: u64, of: &[u32], qs: Range<usize>) {
        for column in &mut self.z[3 * qs.start..3 * qs.end] {
            column.resize(of.len(), 0.0);
        }
        kernel::fill(Level::detect(), key, step, of, qs, &mut self.z);
    }

    /// The normals of quantity `q` of the `n`-th agent of the last [`Draws::fill`] of
    /// `q`.
    #[inline]
    pub fn get(&self, q: usize, n: usize) -> [f32; 3] {
        std::array::from_fn(|c| self.z[3 * q + c][n])
    }

    /// The x, y and z columns of quantity `q` (0: p, 1: v, 2: u).
    pub fn columns(&self, q: usize) -> [&[f32]; 3] {
        [&self.z[3 * q], &self.z[3 * q + 1], &self.z[3 * q + 2]]
    }
}

/// The vector units the kernel is compiled for. The same source is built once per
/// level, and all give the same bits (tested), so the choice is speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Level {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Level {
    fn detect() -> Level {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                return Level::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Level::Avx2;
            }
        }
        Level::Portable
    }
}

mod kernel {
    use super::*;

    type Columns = [Vec<f32>; 9];

    pub(super) fn fill(
        level: Level,
        key: NoiseKey,
        step: u64,
        of: &[u32],
        qs: Range<usize>,
        z: &mut Columns,
    ) {
        match level {
            Level::Portable => portable(key, step, of, qs, z),
            // SAFETY: `Level::detect` chose these only where the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => unsafe { avx2(key, step, of, qs, z) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => unsafe { avx512(key, step, of, qs, z) },
        }
    }

    fn portable(key: NoiseKey, step: u64, of: &[u32], qs: Range<usize>, z: &mut Columns) {
        body(key, step, of, qs, z)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2(key: NoiseKey, step: u64, of: &[u32], qs: Range<usize>, z: &mut Columns) {
        body(key, step, of, qs, z)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq")]
    fn avx512(key: NoiseKey, step: u64, of: &[u32], qs: Range<usize>, z: &mut Columns) {
        body(key, step, of, qs, z)
    }

    /// One loop per quantity over the perceived agents, its body the whole draw: the
    /// compiler runs the lanes of a vector over consecutive perceived agents.
    #[inline(always)]
    fn body(key: NoiseKey, step: u64, of: &[u32], qs: Range<usize>, z: &mut Columns) {
        let (k, i) = (key.key(), key.agent);
        let n = of.len();
        for q in qs {
            let [x, y, zz] = &mut z[3 * q..3 * q + 3] else {
                unreachable!("three columns a quantity")
            };
            let (x, y, zz) = (&mut x[..n], &mut y[..n], &mut zz[..n]);
            for l in 0..n {
                (x[l], y[l], zz[l]) = triple3(k, counter(of[l], i, step, q as u32));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn levels() -> Vec<Level> {
        let mut all = vec![Level::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                all.push(Level::Avx2);
            }
            if Level::detect() == Level::Avx512 {
                all.push(Level::Avx512);
            }
        }
        all
    }

    #[test]
    fn every_level_gives_the_bits_of_the_one_at_a_time_draw() {
        // Lengths around the vector widths, so both the vector body and its scalar tail
        // are compared; ids out of order and with gaps, as a roster has them.
        for (seed, agent, step) in [(0u64, 0u32, 0u64), (7, 3, 1249), (u64::MAX, 999, 1 << 33)] {
            for len in [0usize, 1, 7, 8, 15, 16, 17, 33, 100] {
                let of: Vec<u32> = (0..len as u32).map(|j| j * 3 + (j % 5)).collect();
                let key = NoiseKey::new(seed, agent);
                for level in levels() {
                    let mut z: [Vec<f32>; 9] = Default::default();
                    for c in &mut z {
                        c.resize(len, f32::NAN);
                    }
                    kernel::fill(level, key, step, &of, 0..3, &mut z);
                    for (n, &j) in of.iter().enumerate() {
                        let want = key.normals(j, step);
                        let got: Normals = std::array::from_fn(|c| z[c][n]);
                        assert_eq!(
                            got.map(f32::to_bits),
                            want.map(f32::to_bits),
                            "{level:?}, len {len}, agent {j}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fill_in_any_order_gives_each_agent_its_own_draws() {
        let key = NoiseKey::new(5, 2);
        let mut d = Draws::default();
        d.fill(key, 40, &[9, 1, 4], 0..3);
        for q in 0..3 {
            assert_eq!(d.get(q, 0), key.triple(9, 40, q));
            assert_eq!(d.get(q, 1), key.triple(1, 40, q));
        }
        // One quantity alone, for fewer agents: the others' columns are not touched.
        d.fill(key, 41, &[4], 1..2);
        assert_eq!(d.get(1, 0), key.triple(4, 41, 1));
        assert_eq!(d.get(0, 0), key.triple(9, 40, 0));
    }

    #[test]
    fn draws_differ_by_each_input() {
        let base = NoiseKey::new(1, 2).normals(3, 4);
        assert_ne!(NoiseKey::new(2, 2).normals(3, 4), base);
        assert_ne!(NoiseKey::new(1 << 32 | 1, 2).normals(3, 4), base);
        assert_ne!(NoiseKey::new(1, 3).normals(3, 4), base);
        assert_ne!(NoiseKey::new(1, 2).normals(4, 4), base);
        assert_ne!(NoiseKey::new(1, 2).normals(3, 5), base);
        assert_ne!(NoiseKey::new(1, 2).normals(3, 4 + (1 << 32)), base);
        // The pair is ordered: what 2 perceives of 3 is not what 3 perceives of 2.
        assert_ne!(NoiseKey::new(1, 3).normals(2, 4), base);
    }

    #[test]
    fn moments_and_correlations_are_standard_normal() {
        // 900,000 normals: 100,000 pairs of 9. With these fixed seeds the test is
        // deterministic; its bounds are about 5 standard errors.
        let n = 100_000u32;
        let mut sum = [0f64; 9];
        let mut sq = [0f64; 9];
        let mut fourth = 0f64;
        let mut cross = 0f64;
        let mut lag = 0f64;
        let mut prev = [0f32; 9];
        for m in 0..n {
            let z = NoiseKey::new(11, m % 97).normals(m / 97, u64::from(m % 13));
            for c in 0..9 {
                let v = f64::from(z[c]);
                sum[c] += v;
                sq[c] += v * v;
                fourth += v.powi(4);
            }
            cross += f64::from(z[0]) * f64::from(z[2]) + f64::from(z[3]) * f64::from(z[8]);
            lag += f64::from(z[4]) * f64::from(prev[4]);
            prev = z;
        }
        let n = f64::from(n);
        for c in 0..9 {
            let mean = sum[c] / n;
            let var = sq[c] / n - mean * mean;
            assert!(mean.abs() < 5.0 / n.sqrt(), "component {c}: mean {mean}");
            assert!(
                (var - 1.0).abs() < 5.0 * 2f64.sqrt() / n.sqrt(),
                "component {c}: var {var}"
            );
        }
        let kurtosis = fourth / (9.0 * n);
        assert!(
            (kurtosis - 3.0).abs() < 5.0 * 96f64.sqrt() / (9.0 * n).sqrt(),
            "kurtosis {kurtosis}"
        );
        assert!(
            (cross / (2.0 * n)).abs() < 5.0 / (2.0 * n).sqrt(),
            "cross {cross}"
        );
        assert!((lag / n).abs() < 5.0 / n.sqrt(), "lag {lag}");
    }
}
