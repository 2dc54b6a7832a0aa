//! What the machine allows at best at one N, from costs measured in the same run: a
//! bare baseline step plus the in-process engine's work spread over the cores.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;

use super::builtin;

/// A realtime step p50 against what the machine allows at best in realtime: one bare
/// baseline step (the same processes and wake-ups, realtime too) plus the in-process
/// engine's step spread over the cores. All in ms.
pub(super) fn realtime_vs_limit(
    step_p50_ms: f64,
    baseline_p50_ms: f64,
    engine_ms: f64,
    cores: usize,
) -> f64 {
    step_p50_ms / (baseline_p50_ms + engine_ms / cores.max(1) as f64)
}

/// What the fast mode could reach at best at one N, in steps/s, from costs measured in
/// the same run. Every one is a baseline step plus work spread over the cores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Limits {
    /// Work: the in-process engine's step.
    pub(super) limit: f64,
    /// Work: the engine's step and the recording of it.
    pub(super) recording: f64,
    /// Work: N agents' compute p50 as measured in their own processes, and the
    /// recording. An agent computes more slowly in a process of its own than in the
    /// engine, the more so the longer since its process last ran (the README's
    /// scaling section): that is the price of one process per agent, so the floor
    /// counts it, and what it leaves out is the protocol's.
    pub(super) floor: f64,
}

impl Limits {
    pub(super) fn of(
        base_ms: f64,
        engine_ms: f64,
        record_ms: f64,
        n: usize,
        compute_us: f64,
        cores: usize,
    ) -> Self {
        let cores = cores.max(1) as f64;
        let per_s = |work_ms: f64| 1e3 / (base_ms + work_ms / cores);
        let compute_ms = n as f64 * compute_us / 1e3;
        Limits {
            limit: per_s(engine_ms),
            recording: per_s(engine_ms + record_ms),
            floor: per_s(compute_ms + record_ms),
        }
    }
}

/// The in-process engine's cost at one N, on one thread (ms): its mean step and the
/// mean time to record a step (with the writer the runtime's recorder uses), over the
/// same steps as the runs, since a step's cost changes along a run (the swarm starts
/// packed, every agent a neighbour of every other, then spreads out).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct EngineCost {
    pub(super) step_ms: f64,
    pub(super) record_ms: f64,
}

/// [`EngineCost`] over the first `steps` steps of `scenario` at `n` agents, for each of
/// `spans` (the fast runs' steps, the realtime runs' steps), from one pass over the
/// longest; passes repeat until 0.5 s of stepping, so that a small N is not one
/// clock tick. The run files go to a directory under `work`.
pub(super) fn engine_cost(
    n: usize,
    scenario: &str,
    spans: &[u64],
    work: &Path,
) -> Result<Vec<EngineCost>> {
    let mut s = builtin(scenario)?;
    s.agents = n;
    let longest = spans.iter().copied().max().unwrap_or(1).max(1);
    s.duration = longest as f64 * s.dt;
    s.validate()?;
    let initial = swarmrt_scenario::init::initial_state(&s)?;
    let factory = swarmrt_runtime::engine::default_controller();
    let dir = work.join(format!("engine-{n}"));
    // Per span: time stepping, time recording, steps.
    let mut sums = vec![(Duration::ZERO, Duration::ZERO, 0u64); spans.len()];
    let mut stepped = Duration::ZERO;
    while stepped < Duration::from_millis(500) {
        std::fs::create_dir_all(&dir)?;
        let mut writer = swarmrt_record::RunWriter::create(&dir, &s, &initial)?;
        let mut engine =
            swarmrt_runtime::engine::Engine::new(&s, initial.clone(), &factory).threads(1);
        let (mut stepping, mut recording) = (Duration::ZERO, Duration::ZERO);
        for k in 0..longest {
            let t0 = Instant::now();
            engine.step(k);
            let frames = engine.advance(k);
            let t1 = Instant::now();
            writer.step(k, frames)?;
            stepping += t1 - t0;
            recording += t1.elapsed();
            for (sum, &span) in sums.iter_mut().zip(spans) {
                if k + 1 == span {
                    *sum = (sum.0 + stepping, sum.1 + recording, sum.2 + span);
                }
            }
        }
        stepped += stepping;
        drop(writer);
        let _ = std::fs::remove_dir_all(&dir);
    }
    let ms = |d: Duration, steps: u64| d.as_secs_f64() * 1e3 / steps.max(1) as f64;
    Ok(sums
        .iter()
        .map(|&(step, record, steps)| EngineCost {
            step_ms: ms(step, steps),
            record_ms: ms(record, steps),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_is_measured_against_a_baseline_step_plus_the_engine_over_the_cores() {
        // 2 ms of bare pattern and 6 ms of engine over 2 cores: a limit of 5 ms.
        assert_eq!(realtime_vs_limit(7.5, 2.0, 6.0, 2), 1.5);
        assert_eq!(realtime_vs_limit(5.0, 2.0, 6.0, 2), 1.0);
        // No core count is no division by zero.
        assert_eq!(realtime_vs_limit(8.0, 2.0, 6.0, 0), 1.0);
    }

    #[test]
    fn the_limits_spread_the_work_over_the_cores_after_one_baseline_step() {
        // Baseline 0.4 ms; engine 0.3 ms, recording 0.1 ms; 100 agents computing 4.6 µs.
        let l = Limits::of(0.4, 0.3, 0.1, 100, 4.6, 2);
        assert!((l.limit - 1e3 / 0.55).abs() < 1e-9, "{l:?}");
        assert!((l.recording - 1e3 / 0.6).abs() < 1e-9, "{l:?}");
        assert!((l.floor - 1e3 / (0.4 + 0.56 / 2.0)).abs() < 1e-9, "{l:?}");
        // Zero cores reported: one.
        let one = Limits::of(0.4, 0.3, 0.1, 100, 4.6, 0);
        assert!((one.limit - 1e3 / 0.7).abs() < 1e-9, "{one:?}");
    }
}
