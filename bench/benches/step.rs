//! One swarm step of the in-process engine (perceive, control, integrate every agent),
//! at n = 10, 100 and 1000, nominal and perturbed (delay + noise).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use swarmrt_runtime::engine::{default_controller, Engine};
use swarmrt_scenario::{init, Scenario};

fn engine(name: &str, n: usize, threads: usize) -> Engine {
    let mut s = Scenario::builtin(name).expect("built-in");
    s.agents = n;
    s.duration = 1e6;
    let initial = init::random(n, s.seed, s.init.side, s.init.speed_sigma);
    Engine::new(&s, initial, &default_controller()).threads(threads)
}

fn swarm_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("swarm_step");
    for name in ["nominal-fda", "perturbed-fda"] {
        for n in [10usize, 100, 1000] {
            for threads in [1usize, 2] {
                if n < 1000 && threads > 1 {
                    continue;
                }
                let mut e = engine(name, n, threads);
                // Warm the delay queues past the start-up steps.
                for k in 0..40 {
                    e.step(k);
                    e.advance(k);
                }
                let mut k = 40u64;
                group.throughput(Throughput::Elements(n as u64));
                group.bench_function(
                    BenchmarkId::new(format!("{name}/threads={threads}"), n),
                    |b| {
                        b.iter(|| {
                            e.step(k);
                            e.advance(k);
                            k += 1;
                        })
                    },
                );
            }
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = swarm_step
}
criterion_main!(benches);
