//! `swarmrt paper`: the paper's experiment, reproduced with the in-process engine.
//!
//! The four configurations (reactive / FDA × nominal / delay + noise) run on the same
//! initial states for N seeds; then the delay + noise configurations again under the
//! readings of docs/model.md. Out come the paper's two figures (seed 0), a table of
//! medians and IQRs, the per-seed FDA/reactive S ratios, and a verdict on each claim,
//! generated from the numbers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use swarmrt_agents::{Neighbors, OwnState, Reading};

use swarmrt_figures as plot;
use swarmrt_record::metrics::step_metrics;
use swarmrt_record::{Outcome, OutcomeAcc};
use swarmrt_runtime::engine::{default_controller, simulate, Engine};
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
    /// Quantiles with linear interpolation between order statistics (R's type 7).
    pub fn of(values: &[f64]) -> Option<Spread> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let h = (v.len() - 1) as f64 * p;
            let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
            v[lo] + (h - lo as f64) * (v[hi] - v[lo])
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
    outcome_threads(s, 1)
}

/// The outcome of one scenario run in memory, its steps split over `threads`.
pub fn outcome_threads(s: &Scenario, threads: usize) -> Result<Outcome> {
    let initial = init::initial_state(s)?;
    let radius: Vec<f64> = s.agent_params().iter().map(|p| p.r).collect();
    let mut acc = OutcomeAcc::new(s.steps(), s.dt);
    Engine::new(s, initial, default_controller())
        .threads(threads)
        .run(|k, frames| {
            acc.add(k, &step_metrics(frames, &radius));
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

fn med(s: &Option<Spread>) -> f64 {
    s.map_or(f64::NAN, |s| s.median)
}

fn verdict(score: usize, of: usize) -> String {
    match score {
        s if s == of => "reproduced".into(),
        0 => "not reproduced".into(),
        _ => "partly".into(),
    }
}

/// The verdicts, generated from the table.
fn verdicts(report: &PaperReport) -> Vec<Verdict> {
    let get = |config: &str, reading: &str| {
        report
            .stats
            .iter()
            .find(|s| s.config == config && s.reading == reading)
    };
    let mut out = Vec::new();
    if let (Some(r), Some(f)) = (
        get("nominal-reactive", "default"),
        get("nominal-fda", "default"),
    ) {
        let faster =
            med(&f.t_gamma95) < med(&r.t_gamma95) && f.reached_gamma95 >= r.reached_gamma95;
        let higher = med(&f.gamma_mean) > med(&r.gamma_mean);
        out.push(Verdict {
            claim: "FDA aligns faster and higher than reactive (nominal)".into(),
            reading: "default".into(),
            verdict: verdict(usize::from(faster) + usize::from(higher), 2),
            evidence: format!(
                "median time to gamma >= 0.95: FDA {:.2} s vs reactive {:.2} s (reached {}/{} vs {}/{}); median mean gamma over the run: FDA {:.3} vs reactive {:.3}; over the last 5 s: FDA {:.4} vs reactive {:.4}",
                med(&f.t_gamma95), med(&r.t_gamma95), f.reached_gamma95, f.runs, r.reached_gamma95, r.runs,
                med(&f.gamma_mean), med(&r.gamma_mean),
                med(&f.gamma_last5s_mean), med(&r.gamma_last5s_mean)
            ),
        });
    }
    if let Some((_, _, sr)) = report
        .s_ratio
        .iter()
        .find(|(v, reg, _)| v == "default" && reg == "nominal")
    {
        let score = if (1.3..=1.5).contains(&sr.median) {
            2
        } else if sr.median > 1.0 {
            1
        } else {
            0
        };
        out.push(Verdict {
            claim: "FDA's centroid path length S is about 40% larger than reactive's (nominal)"
                .into(),
            reading: "default".into(),
            verdict: verdict(score, 2),
            evidence: format!(
                "per-seed S_FDA / S_reactive: median {:.3} (IQR {:.3} to {:.3}, {} seeds)",
                sr.median, sr.q1, sr.q3, sr.n
            ),
        });
    }
    for (reading, _) in READINGS {
        let (Some(fn_), Some(fp), Some(rp)) = (
            get("nominal-fda", "default"),
            get("perturbed-fda", reading),
            get("perturbed-reactive", reading),
        ) else {
            continue;
        };
        let nominal = med(&fn_.gamma_last5s_mean);
        let fda = med(&fp.gamma_last5s_mean);
        let reactive = med(&rp.gamma_last5s_mean);
        let fda_holds = fda >= 0.9 * nominal;
        let reactive_fails = reactive < 0.95;
        let fda_better = fda > reactive;
        out.push(Verdict {
            claim: "Under delay and noise FDA degrades little while reactive fails to align fully".into(),
            reading: reading.into(),
            verdict: verdict(usize::from(fda_holds) + usize::from(reactive_fails && fda_better), 2),
            evidence: format!(
                "median mean gamma over the last 5 s: FDA {fda:.3} (nominal {nominal:.3}, {}), reactive {reactive:.3} ({}); gamma >= 0.95 reached by FDA {}/{}, reactive {}/{}",
                if fda_holds { "within 10 %" } else { "degraded by more than 10 %" },
                if reactive_fails { "below 0.95" } else { "aligns" },
                fp.reached_gamma95, fp.runs, rp.reached_gamma95, rp.runs
            ),
        });
    }
    out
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

fn fmt_spread(s: &Option<Spread>, digits: usize) -> String {
    s.map_or("n/a".into(), |s| {
        format!("{:.d$} ({:.d$}–{:.d$})", s.median, s.q1, s.q3, d = digits)
    })
}

/// The markdown of the report.
pub fn markdown(r: &PaperReport) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "Median (IQR) over {} seeds; n = 10, T = 25 s, dt = 0.02 s; in-process engine, docs/model.md semantics.\n", r.seeds);
    for (reading, _) in READINGS {
        let rows: Vec<&ConfigStats> = r.stats.iter().filter(|s| s.reading == reading).collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(md, "#### Reading: {reading}\n");
        let _ = writeln!(md, "| configuration | S (m) | final gamma | mean gamma, last 5 s | mean gamma, whole run | t(gamma >= 0.95) (s) | reached | min distance (m) |");
        let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- |");
        for s in rows {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {}/{} | {} |",
                s.config,
                fmt_spread(&s.path_length, 2),
                fmt_spread(&s.final_gamma, 3),
                fmt_spread(&s.gamma_last5s_mean, 3),
                fmt_spread(&s.gamma_mean, 3),
                fmt_spread(&s.t_gamma95, 2),
                s.reached_gamma95,
                s.runs,
                fmt_spread(&s.dmin_run, 3)
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "Per-seed FDA/reactive S ratio (same initial state):\n");
    let _ = writeln!(md, "| reading | regime | median | IQR | seeds |");
    let _ = writeln!(md, "| --- | --- | --- | --- | --- |");
    for (reading, regime, s) in &r.s_ratio {
        let _ = writeln!(
            md,
            "| {reading} | {regime} | {:.3} | {:.3}–{:.3} | {} |",
            s.median, s.q1, s.q3, s.n
        );
    }
    let _ = writeln!(md, "\nVerdicts:\n");
    for v in &r.verdicts {
        let _ = writeln!(
            md,
            "- **{}** — {} (reading: {}). {}.",
            v.verdict, v.claim, v.reading, v.evidence
        );
    }
    md
}

/// `swarmrt paper`: runs the study and writes paper.md, paper.json, paper-runs.csv,
/// the figures of seed 0 and their run directories into `out`.
///
/// Unlike a run directory, `out` may exist: the study overwrites its own files there
/// (so `--out docs/results` regenerates the committed results).
pub fn paper(seeds: u64, out: &Path, threads: usize) -> Result<(PaperReport, Vec<PathBuf>)> {
    std::fs::create_dir_all(out).map_err(|source| swarmrt_scenario::InputError::OutputDir {
        path: out.to_path_buf(),
        source,
    })?;
    let report = study(seeds, threads)?;
    let mut files = Vec::new();
    let md = markdown(&report);
    std::fs::write(out.join("paper.md"), &md)?;
    files.push(out.join("paper.md"));
    std::fs::write(
        out.join("paper.json"),
        serde_json::to_string_pretty(&report).map_err(std::io::Error::other)? + "\n",
    )?;
    files.push(out.join("paper.json"));
    let mut csv = String::from("config,reading,seed,path_length,final_gamma,gamma_last5s_mean,gamma_mean,t_gamma95,dmin_run\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for r in &report.rows {
        let o = &r.outcome;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            r.config,
            r.reading,
            r.seed,
            o.path_length,
            opt(o.final_gamma),
            opt(o.gamma_last5s_mean),
            opt(o.gamma_mean),
            opt(o.t_gamma95),
            opt(o.dmin_run)
        );
    }
    std::fs::write(out.join("paper-runs.csv"), csv)?;
    files.push(out.join("paper-runs.csv"));
    files.extend(figures(out)?);
    Ok((report, files))
}

/// The paper's Fig. 2 and Fig. 3 for seed 0: reactive and FDA side by side, nominal
/// above delay + noise.
fn figures(out: &Path) -> Result<Vec<PathBuf>> {
    let seed_dir = out.join("seed0");
    if seed_dir.is_dir() {
        std::fs::remove_dir_all(&seed_dir)?; // the study's own, from an earlier run
    }
    let mut runs = Vec::new();
    for config in CONFIGS {
        let dir = seed_dir.join(config);
        simulate(
            &scenario(config, 0, Reading::default())?,
            &dir,
            default_controller(),
            Some(1),
        )?;
        runs.push(plot::load(&dir)?);
    }
    plot::paper_figures(out, &runs).map_err(figure_error)
}

fn figure_error(e: plot::Error) -> Error {
    match e {
        plot::Error::Input(e) => Error::Input(e),
        plot::Error::Draw(m) => Error::Fault(format!("figure: {m}")),
    }
}
