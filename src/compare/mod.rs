//! `swarmrt compare RUN_DIR...`: what differs between runs, as a table (printed, and
//! `compare.csv`, or JSON) and as overlaid figures; with `--fail-if`, a gate ([`gate`]).

pub mod gate;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;
use swarmrt_record::{read_summary, Summary};
use swarmrt_scenario::InputError;

/// One run's row of the comparison.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Row {
    pub label: String,
    pub scenario: String,
    pub engine: String,
    pub agents: usize,
    /// K · dt: the run's planned length (s).
    pub duration_s: f64,
    pub dt: f64,
    /// The deadline budget of a realtime run (µs).
    pub budget_us: Option<f64>,
    pub wall_s: Option<f64>,
    pub path_length: f64,
    pub final_gamma: Option<f64>,
    pub gamma_last5s_mean: Option<f64>,
    /// Step latency (µs), for multi-process runs.
    pub step_p50_us: Option<f64>,
    pub step_p99_us: Option<f64>,
    pub step_p999_us: Option<f64>,
    pub misses: Option<u64>,
    /// Realtime: the late states by cause (those with any).
    pub misses_by_cause: std::collections::BTreeMap<String, u64>,
    pub stale: Option<u64>,
    pub tick_jitter_p99_us: Option<f64>,
    pub deaths: Option<u64>,
    pub rows_lost: Option<u64>,
    pub trajectory_sha256: String,
    /// The controller and its own parameters.
    pub controller: String,
    pub controller_params: std::collections::BTreeMap<String, f64>,
    /// A replay's what-if: what it changed (`params.theta=0`, `controller=consensus`).
    pub what_if: Vec<String>,
    /// The machine it ran on (summary.json's `machine`): its CPU model and CPU count.
    pub machine_cpu: String,
    pub machine_cores: usize,
}

impl Row {
    pub fn of(label: String, s: &Summary) -> Row {
        let p = s.process.as_ref();
        let stage = |name: &str| p.and_then(|p| p.latency.stages.get(name));
        let step = stage("step");
        Row {
            label,
            what_if: s
                .replay
                .as_ref()
                .map_or_else(Vec::new, |r| r.what_if.clone()),
            machine_cpu: s.machine.cpu.clone(),
            machine_cores: s.machine.cores,
            scenario: s.scenario.clone(),
            engine: s.engine.clone(),
            agents: s.agents,
            duration_s: s.steps as f64 * s.dt,
            dt: s.dt,
            budget_us: p
                .filter(|p| p.mode == swarmrt_scenario::Mode::Realtime)
                .map(|p| p.latency.budget_us),
            wall_s: p.map(|p| p.wall_s),
            path_length: s.outcome.path_length,
            final_gamma: s.outcome.final_gamma,
            gamma_last5s_mean: s.outcome.gamma_last5s_mean,
            step_p50_us: step.map(|st| st.p50_us),
            step_p99_us: step.map(|st| st.p99_us),
            step_p999_us: step.map(|st| st.p999_us),
            misses: p.map(|p| p.latency.deadline_misses),
            misses_by_cause: p
                .map(|p| {
                    p.misses
                        .states_by_cause
                        .iter()
                        .filter(|(_, &n)| n > 0)
                        .map(|(c, &n)| (c.name().to_string(), n))
                        .collect()
                })
                .unwrap_or_default(),
            stale: p.map(|p| p.latency.stale_samples),
            tick_jitter_p99_us: stage("tick_jitter").map(|st| st.p99_us),
            deaths: p.map(|p| p.faults.deaths),
            rows_lost: p.map(|p| p.faults.rows_lost),
            trajectory_sha256: s.trajectory_sha256.clone(),
            controller: s.controller.clone(),
            controller_params: s.controller_params.clone(),
        }
    }
}

/// Short labels for the runs: their directory names, numbered if two are the same.
pub fn labels(dirs: &[PathBuf]) -> Vec<String> {
    let names: Vec<String> = dirs
        .iter()
        .map(|d| {
            d.file_name().map_or_else(
                || d.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            )
        })
        .collect();
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            if names.iter().filter(|m| *m == n).count() > 1 {
                format!("{}:{n}", i + 1)
            } else {
                n.clone()
            }
        })
        .collect()
}

/// The rows of `dirs`, each run's summary.json read and checked.
pub fn rows(dirs: &[PathBuf]) -> Result<Vec<Row>> {
    if dirs.len() < 2 {
        return Err(
            InputError::range("RUN_DIR", dirs.len(), "give at least 2 run directories").into(),
        );
    }
    let labels = labels(dirs);
    dirs.iter()
        .zip(labels)
        .map(|(d, label)| Ok(Row::of(label, &read_summary(d)?)))
        .collect()
}

fn count(v: Option<u64>) -> String {
    v.map_or("-".into(), |m| m.to_string())
}

/// `v / reference` as `1.23x`, or `-`.
fn ratio(v: Option<f64>, reference: Option<f64>) -> String {
    match (v, reference) {
        (Some(v), Some(r)) if r > 0.0 => format!("{:.2}x", v / r),
        _ => "-".into(),
    }
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// `v - reference`, signed, or blank for the reference row itself.
fn delta(v: Option<f64>, reference: Option<f64>, digits: usize, first: bool) -> String {
    if first {
        return String::new();
    }
    match (v, reference) {
        (Some(a), Some(b)) => format!("{:+.digits$}", a - b),
        _ => "-".into(),
    }
}

/// The table as printed: every figure, and its difference from the first run.
pub fn table(rows: &[Row]) -> String {
    let w = rows.iter().map(|r| r.label.len()).max().unwrap_or(3).max(3);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<w$}  {:<13} {:>4} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>7} {:>9} {:>9} {:>7} {:>6} {:>6}  trajectory",
        "run",
        "engine",
        "N",
        "T (s)",
        "S (m)",
        "ΔS",
        "gamma",
        "Δgamma",
        "last 5 s",
        "p50 µs",
        "p99 µs",
        "p99 ×",
        "p99.9 µs",
        "jit99 µs",
        "misses",
        "stale",
        "deaths"
    );
    let first = &rows[0];
    for (i, r) in rows.iter().enumerate() {
        let same = if i == 0 {
            "reference"
        } else if r.trajectory_sha256 == first.trajectory_sha256 {
            "identical"
        } else {
            "differs"
        };
        let _ = writeln!(
            out,
            "{:<w$}  {:<13} {:>4} {:>6} {:>8.3} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>7} {:>9} {:>9} {:>7} {:>6} {:>6}  {same}",
            r.label,
            r.engine,
            r.agents,
            r.duration_s,
            r.path_length,
            delta(Some(r.path_length), Some(first.path_length), 3, i == 0),
            num(r.final_gamma, 4),
            delta(r.final_gamma, first.final_gamma, 4, i == 0),
            num(r.gamma_last5s_mean, 4),
            num(r.step_p50_us, 1),
            num(r.step_p99_us, 1),
            ratio(r.step_p99_us, first.step_p99_us),
            num(r.step_p999_us, 1),
            num(r.tick_jitter_p99_us, 1),
            count(r.misses),
            count(r.stale),
            count(r.deaths),
        );
    }
    notes(&mut out, rows, w);
    out
}

/// Below the table: each run's late states by cause, and what differs from the first
/// run in law or parameters.
fn notes(out: &mut String, rows: &[Row], w: usize) {
    let first = &rows[0];
    let causes: Vec<String> = rows
        .iter()
        .filter(|r| !r.misses_by_cause.is_empty())
        .map(|r| {
            format!(
                "  {:<w$}  {}",
                r.label,
                causes_field(&r.misses_by_cause, ", ")
            )
        })
        .collect();
    if !causes.is_empty() {
        let _ = writeln!(out, "late states by cause:");
        for line in causes {
            let _ = writeln!(out, "{line}");
        }
    }
    let differ: Vec<String> = rows[1..]
        .iter()
        .filter_map(|r| {
            let what_if =
                (!r.what_if.is_empty()).then(|| format!("what-if {}", r.what_if.join(", ")));
            let law = law_difference(r, first);
            let both: Vec<String> = what_if.into_iter().chain(law).collect();
            (!both.is_empty()).then(|| format!("  {:<w$}  {}", r.label, both.join("; ")))
        })
        .collect();
    if !differ.is_empty() {
        let _ = writeln!(
            out,
            "what differs from {} in law or parameters:",
            first.label
        );
        for line in differ {
            let _ = writeln!(out, "{line}");
        }
    }
}

/// How run `r`'s controller or its parameters differ from `first`'s, if they do.
fn law_difference(r: &Row, first: &Row) -> Option<String> {
    if r.controller != first.controller {
        return Some(format!(
            "controller {} (reference {})",
            r.controller, first.controller
        ));
    }
    let names: std::collections::BTreeSet<&String> = r
        .controller_params
        .keys()
        .chain(first.controller_params.keys())
        .collect();
    let show = |v: Option<&f64>| v.map_or("unset".to_string(), |v| v.to_string());
    let diffs: Vec<String> = names
        .into_iter()
        .filter(|n| r.controller_params.get(*n) != first.controller_params.get(*n))
        .map(|n| {
            format!(
                "controller.{n} = {} (reference {})",
                show(r.controller_params.get(n)),
                show(first.controller_params.get(n))
            )
        })
        .collect();
    (!diffs.is_empty()).then(|| diffs.join(", "))
}

/// `compute_overrun 25, frozen 3`: the late states by cause.
fn causes_field(c: &std::collections::BTreeMap<String, u64>, sep: &str) -> String {
    let parts: Vec<String> = c.iter().map(|(k, n)| format!("{k} {n}")).collect();
    parts.join(sep)
}

/// `gain=2;k=1`: a controller's parameters in one CSV field.
fn params_field(p: &std::collections::BTreeMap<String, f64>) -> String {
    let parts: Vec<String> = p.iter().map(|(k, v)| format!("{k}={v}")).collect();
    parts.join(";")
}

/// `compare.csv`: one row per run.
pub fn write_csv(path: &Path, rows: &[Row], dirs: &[PathBuf]) -> Result<()> {
    let mut w = csv::Writer::from_writer(swarmrt_record::safe::create(path)?);
    w.write_record([
        "run",
        "dir",
        "engine",
        "agents",
        "path_length",
        "final_gamma",
        "gamma_last5s_mean",
        "step_p50_us",
        "step_p99_us",
        "step_p999_us",
        "deadline_misses",
        "trajectory_sha256",
        "controller",
        "controller_params",
        "duration_s",
        "step_p99_ratio",
        "tick_jitter_p99_us",
        "stale_samples",
        "deaths",
        "rows_lost",
        "misses_by_cause",
        "what_if",
    ])?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for (r, d) in rows.iter().zip(dirs) {
        w.write_record([
            r.label.clone(),
            d.display().to_string(),
            r.engine.clone(),
            r.agents.to_string(),
            r.path_length.to_string(),
            opt(r.final_gamma),
            opt(r.gamma_last5s_mean),
            opt(r.step_p50_us),
            opt(r.step_p99_us),
            opt(r.step_p999_us),
            r.misses.map_or(String::new(), |m| m.to_string()),
            r.trajectory_sha256.clone(),
            r.controller.clone(),
            params_field(&r.controller_params),
            r.duration_s.to_string(),
            match (r.step_p99_us, rows[0].step_p99_us) {
                (Some(v), Some(f)) if f > 0.0 => (v / f).to_string(),
                _ => String::new(),
            },
            opt(r.tick_jitter_p99_us),
            r.stale.map_or(String::new(), |m| m.to_string()),
            r.deaths.map_or(String::new(), |m| m.to_string()),
            r.rows_lost.map_or(String::new(), |m| m.to_string()),
            causes_field(&r.misses_by_cause, ";"),
            r.what_if.join(";"),
        ])?;
    }
    w.flush()?;
    Ok(())
}
