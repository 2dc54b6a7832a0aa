//! `swarmrt paper`: the paper's experiment, reproduced with the in-process engine.
//!
//! The four configurations (reactive / FDA × nominal / delay + noise) run on the same
//! initial states for N seeds; then the delay + noise configurations again under the
//! readings of docs/model.md. Out come the paper's two figures (seed 0), a table of
//! medians and IQRs, the per-seed FDA/reactive S ratios, and a verdict on each claim,
//! generated from the numbers.

mod output;
mod verdict;

pub use output::{markdown, paper};
use verdict::verdicts;

use serde::Serialize;
use swarmrt_agents::{ControllerFactory, Neighbors, OwnState, Reading};

use swarmrt_record::metrics::step_metrics;
use swarmrt_record::{Outcome, OutcomeAcc};
use swarmrt_runtime::engine::{default_controller, Engine};
use swarmrt_runtime::{Error, Result};
use swarmrt_scenario::{init, Scenario};

/// The four configurations, in the paper's order.
pub const CONFIGS: [&str; 4] = [
    "nominal-reactive",
    "nominal-fda",
    "perturbed-reactive",
    "perturbed-fda",
];

/// The readings of docs/model.md: the default and the three others.
pub const READINGS: [(&str, Reading); 4] = [
    (
        "default",
        Reading {
            neighbors: Neighbors::Perceived,
            own_state: OwnState::Current,
        },
    ),
    (
        "neighbors=true",
        Reading {
            neighbors: Neighbors::True,
            own_state: OwnState::Current,
        },
    ),
    (
        "own_state=delayed",
        Reading {
            neighbors: Neighbors::Perceived,
            own_state: OwnState::Delayed,
        },
    ),
    (
        "both",
        Reading {
            neighbors: Neighbors::True,
            own_state: OwnState::Delayed,
        },
    ),
];

/// One run's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct RunRow {
    pub config: String,
    pub reading: String,
    pub seed: u64,
    #[serde(flatten)]
    pub outcome: Outcome,
}

/// Median and interquartile range.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Spread {
    pub median: f64,
    pub q1: f64,
    pub q3: f64,
    pub n: usize,
}

impl Spread {
    /// Quantiles with linear interpolation between order statistics (R's type 7), over
    /// the values that are not NaN. An infinite value (a time never reached) sorts last,
    /// so a median is infinite only when more than half never got there.
    pub fn of(values: &[f64]) -> Option<Spread> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let h = (v.len() - 1) as f64 * p;
            let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
            if v[lo] == v[hi] || h == lo as f64 {
                v[lo]
            } else {
                v[lo] + (h - lo as f64) * (v[hi] - v[lo])
            }
        };
        Some(Spread {
            median: q(0.5),
            q1: q(0.25),
            q3: q(0.75),
            n: v.len(),
        })
    }
}

/// The table row of one configuration under one reading.
#[derive(Clone, Debug, Serialize)]
pub struct ConfigStats {
    pub config: String,
    pub reading: String,
    pub runs: usize,
    pub path_length: Option<Spread>,
    pub final_gamma: Option<Spread>,
    pub gamma_last5s_mean: Option<Spread>,
    pub gamma_mean: Option<Spread>,
    /// Over the runs that reach gamma ≥ 0.95.
    pub t_gamma95: Option<Spread>,
    pub reached_gamma95: usize,
    pub dmin_run: Option<Spread>,
}

/// A claim of the paper and what the numbers say.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    pub claim: String,
    pub reading: String,
    /// "reproduced", "partly" or "not reproduced".
    pub verdict: String,
    pub evidence: String,
}

/// Everything `paper` computed.
#[derive(Clone, Debug, Serialize)]
pub struct PaperReport {
    pub seeds: u64,
    pub stats: Vec<ConfigStats>,
    /// Per reading and regime ("nominal", "perturbed"): the FDA/reactive S ratio per seed.
    pub s_ratio: Vec<(String, String, Spread)>,
    pub verdicts: Vec<Verdict>,
    #[serde(skip)]
    pub rows: Vec<RunRow>,
}

/// The outcome of one scenario run in memory (no files), on one thread.
pub fn outcome(s: &Scenario) -> Result<Outcome> {
    outcome_threads(s, 1, &default_controller())
}

/// The outcome of one scenario run in memory with `controller`, its steps split over
/// `threads`.
pub fn outcome_threads(
    s: &Scenario,
    threads: usize,
    controller: &ControllerFactory,
) -> Result<Outcome> {
    let initial = init::initial_state(s)?;
    let radius: Vec<f64> = s.agent_params().iter().map(|p| p.r).collect();
    let mut acc = OutcomeAcc::new(s.steps(), s.dt);
    Engine::new(s, initial, controller)
        .threads(threads)
        .run(|k, frames| {
            acc.add(k, &step_metrics(frames, &radius), frames);
            Ok::<(), ()>(())
        })
        .map_err(|_| Error::Fault("engine stopped".into()))?;
    Ok(acc.outcome())
}

/// The scenario of `config` with `seed` and `reading`.
pub fn scenario(config: &str, seed: u64, reading: Reading) -> Result<Scenario> {
    let mut s =
        Scenario::builtin(config).ok_or_else(|| Error::Fault(format!("no built-in {config}")))?;
    s.seed = seed;
    s.reading = reading;
    Ok(s)
}

/// Every (config, reading) the study runs: all four configs under the default reading,
/// the delay + noise ones under each reading (without delay and noise, readings agree).
fn jobs() -> Vec<(&'static str, &'static str, Reading)> {
    let mut jobs: Vec<_> = CONFIGS
        .iter()
        .map(|c| (*c, READINGS[0].0, READINGS[0].1))
        .collect();
    for (name, reading) in &READINGS[1..] {
        for c in &CONFIGS[2..] {
            jobs.push((c, name, *reading));
        }
    }
    jobs
}

/// Runs every job for every seed, spread over `threads` threads (by seed).
pub fn run_all(seeds: u64, threads: usize) -> Result<Vec<RunRow>> {
    let jobs = jobs();
    let threads = threads.clamp(1, seeds.max(1) as usize);
    let chunks: Vec<Vec<u64>> = (0..threads)
        .map(|t| (0..seeds).filter(|s| *s as usize % threads == t).collect())
        .collect();
    let results: Vec<Result<Vec<RunRow>>> = crossbeam::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|seeds| {
                let jobs = &jobs;
                scope.spawn(move |_| {
                    let mut rows = Vec::new();
                    for &seed in seeds {
                        for (config, name, value) in jobs {
                            let o = outcome(&scenario(config, seed, *value)?)?;
                            rows.push(RunRow {
                                config: config.to_string(),
                                reading: name.to_string(),
                                seed,
                                outcome: o,
                            });
                        }
                    }
                    Ok(rows)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::Fault("worker panicked".into())))
            })
            .collect()
    })
    .map_err(|_| Error::Fault("worker panicked".into()))?;
    let mut rows = Vec::new();
    for r in results {
        rows.extend(r?);
    }
    rows.sort_by(|a, b| {
        (a.reading.as_str(), a.config.as_str(), a.seed).cmp(&(
            b.reading.as_str(),
            b.config.as_str(),
            b.seed,
        ))
    });
    Ok(rows)
}

fn stats_of(rows: &[RunRow], config: &str, reading: &str) -> ConfigStats {
    let sel: Vec<&Outcome> = rows
        .iter()
        .filter(|r| r.config == config && r.reading == reading)
        .map(|r| &r.outcome)
        .collect();
    let col = |f: &dyn Fn(&Outcome) -> Option<f64>| {
        Spread::of(&sel.iter().filter_map(|o| f(o)).collect::<Vec<_>>())
    };
    ConfigStats {
        config: config.into(),
        reading: reading.into(),
        runs: sel.len(),
        path_length: col(&|o| Some(o.path_length)),
        final_gamma: col(&|o| o.final_gamma),
        gamma_last5s_mean: col(&|o| o.gamma_last5s_mean),
        gamma_mean: col(&|o| o.gamma_mean),
        t_gamma95: col(&|o| o.t_gamma95),
        reached_gamma95: sel.iter().filter(|o| o.t_gamma95.is_some()).count(),
        dmin_run: col(&|o| o.dmin_run),
    }
}

/// Per-seed S_fda / S_reactive for one regime and reading.
fn ratio(rows: &[RunRow], regime: &str, reading: &str) -> Vec<f64> {
    let s = |config: &str, seed: u64| {
        rows.iter()
            .find(|r| r.config == config && r.reading == reading && r.seed == seed)
            .map(|r| r.outcome.path_length)
    };
    let seeds: Vec<u64> = rows
        .iter()
        .filter(|r| r.reading == reading && r.config == format!("{regime}-fda"))
        .map(|r| r.seed)
        .collect();
    seeds
        .into_iter()
        .filter_map(|seed| {
            Some(s(&format!("{regime}-fda"), seed)? / s(&format!("{regime}-reactive"), seed)?)
        })
        .collect()
}

/// Runs the study and computes the table.
pub fn study(seeds: u64, threads: usize) -> Result<PaperReport> {
    let rows = run_all(seeds, threads)?;
    let stats = jobs()
        .iter()
        .map(|(c, v, _)| stats_of(&rows, c, v))
        .collect();
    let mut s_ratio = Vec::new();
    for (reading, _) in READINGS {
        for regime in ["nominal", "perturbed"] {
            if regime == "nominal" && reading != "default" {
                continue;
            }
            if let Some(sp) = Spread::of(&ratio(&rows, regime, reading)) {
                s_ratio.push((reading.to_string(), regime.to_string(), sp));
            }
        }
    }
    let mut report = PaperReport {
        seeds,
        stats,
        s_ratio,
        verdicts: Vec::new(),
        rows,
    };
    report.verdicts = verdicts(&report);
    Ok(report)
}
