//! The sensor noise of one perceiver over 500 perceived agents, per pair: the current
//! stream (one Xoshiro256++ per agent, 9 normals for every other agent, in roster
//! order), against a candidate counter-based stream keyed by (seed, perceiver,
//! perceived, step), which could leave out the velocity and acceleration noise of the
//! pairs the law never reads (the non-neighbours). The candidate is not the model's
//! noise: this measures what it would buy (bench/results/noise-keyed.md).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::DVec3;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;
use swarmrt_agents::noise::SeedStream;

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
fn normal3(rng: &mut Keyed, sigma: f64) -> DVec3 {
    let x: f64 = StandardNormal.sample(rng);
    let y: f64 = StandardNormal.sample(rng);
    let z: f64 = StandardNormal.sample(rng);
    sigma * DVec3::new(x, y, z)
}

fn noise(c: &mut Criterion) {
    let mut group = c.benchmark_group("noise_per_pair");
    group.throughput(Throughput::Elements(PAIRS as u64));
    let mut stream = SeedStream::for_agent(7, 3);
    group.bench_function("xoshiro, 9 normals for every pair", |b| {
        b.iter(|| {
            let mut acc = DVec3::ZERO;
            for _ in 0..PAIRS {
                acc += stream.gaussian3(0.5) + stream.gaussian3(0.2) + stream.gaussian3(0.1);
            }
            black_box(acc)
        })
    });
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
