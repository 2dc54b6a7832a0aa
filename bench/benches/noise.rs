//! The sensor noise of one perceiver per perceived agent (pair), over 500 and over 9
//! perceived agents (N = 501 and the paper's n = 10):
//! - the model's stream, [`NoiseStream`]: a block of 9 normals per pair from four
//!   Xoshiro256++ lanes side by side (bench/results/noise-lanes.md);
//! - the stream before it: one Xoshiro256++ per agent and `rand_distr`'s ziggurat, one
//!   normal after the other;
//! - a counter-based stream keyed by (seed, perceiver, perceived, step), which could
//!   leave out the velocity and acceleration noise of the pairs the law never reads
//!   (the non-neighbours); not the model's noise: this measures what it would buy
//!   (bench/results/noise-keyed.md).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::DVec3;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use swarmrt_agents::noise::{NoiseStream, SeedStream};

const PAIRS: usize = 500;
const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's output function (Stafford's Mix13).
#[inline(always)]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// SplitMix64 started at a key: draw c of key x is mix64(x + (c + 1)·γ). The ziggurat's
/// rare slow path takes more draws of the same key.
struct Keyed(u64);

impl rand::RngCore for Keyed {
    #[inline(always)]
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix64(self.0)
    }
    #[inline(always)]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    fn fill_bytes(&mut self, dst: &mut [u8]) {
        rand::rand_core::impls::fill_bytes_via_next(self, dst)
    }
}

#[inline(always)]
fn normal3<R: rand::RngCore>(rng: &mut R, sigma: f64) -> DVec3 {
    let x: f64 = StandardNormal.sample(rng);
    let y: f64 = StandardNormal.sample(rng);
    let z: f64 = StandardNormal.sample(rng);
    sigma * DVec3::new(x, y, z)
}

fn noise(c: &mut Criterion) {
    let mut group = c.benchmark_group("noise_per_pair");
    for pairs in [PAIRS, 9] {
        group.throughput(Throughput::Elements(pairs as u64));
        let mut stream = NoiseStream::for_agent(7, 3);
        let mut block = vec![0.0; 9 * pairs];
        group.bench_with_input(
            BenchmarkId::new("lanes (the model)", pairs),
            &pairs,
            |b, _| {
                b.iter(|| {
                    stream.fill(&mut block);
                    let mut acc = DVec3::ZERO;
                    for z in block.chunks_exact(9) {
                        acc += 0.5 * DVec3::new(z[0], z[1], z[2])
                            + 0.2 * DVec3::new(z[3], z[4], z[5])
                            + 0.1 * DVec3::new(z[6], z[7], z[8]);
                    }
                    black_box(acc)
                })
            },
        );
        let mut before: Xoshiro256PlusPlus = SeedStream::for_agent(7, 3).into_rng();
        group.bench_with_input(
            BenchmarkId::new("one xoshiro, rand_distr ziggurat (before)", pairs),
            &pairs,
            |b, &pairs| {
                b.iter(|| {
                    let mut acc = DVec3::ZERO;
                    for _ in 0..pairs {
                        acc += normal3(&mut before, 0.5)
                            + normal3(&mut before, 0.2)
                            + normal3(&mut before, 0.1);
                    }
                    black_box(acc)
                })
            },
        );
    }
    group.throughput(Throughput::Elements(PAIRS as u64));
    // Every `every`-th pair a neighbour: 1 (all), 16 (about 6 %, perturbed-fda at
    // N = 1000 after 5 s), 100 (about 1 %, after 12.5 s).
    for every in [1usize, 16, 100] {
        let mut k = 0u64;
        let seed = mix64(7);
        group.bench_with_input(
            BenchmarkId::new("keyed, 3 normals + 6 for a neighbour, 1 pair in", every),
            &every,
            |b, &every| {
                b.iter(|| {
                    k += 1;
                    let base = mix64(seed ^ mix64(3 ^ (k << 20)));
                    let mut acc = DVec3::ZERO;
                    for j in 0..PAIRS {
                        let mut rng = Keyed(mix64(base ^ (j as u64).wrapping_mul(GAMMA)));
                        acc += normal3(&mut rng, 0.5);
                        if j % every == 0 {
                            acc += normal3(&mut rng, 0.2) + normal3(&mut rng, 0.1);
                        }
                    }
                    black_box(acc)
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, noise);
criterion_main!(benches);
