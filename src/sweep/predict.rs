//! The predicted critical delay beside a delay sweep's measurements: `swarmrt margin` for
//! every cell and seed (`tau_c` in sweep.csv and cells.csv, a line on the maps).
//!
//! The prediction depends on neither the delay nor the noise (it linearises the nominal
//! run's end), so each cell's scenario without them is predicted once per seed, and
//! the delay and noise axes share it.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use swarmrt_agents::ControllerFactory;
use swarmrt_scenario::Scenario;

use super::Sweep;

/// Delays searched (s).
pub const MAX_DELAY: f64 = 10.0;

/// τ_c per cell and seed (s): +∞ when the linearised flock is stable at every delay up
/// to [`MAX_DELAY`], NaN when there is no prediction (no steady nominal state, or a law
/// not differentiable there).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Predicted {
    /// `[cell][seed]`, the cell's law.
    pub cell: Vec<Vec<f64>>,
    /// `[cell][seed]`, the reference's (empty without one).
    pub reference: Vec<Vec<f64>>,
    /// How many predictions were made, and how many found no steady, smooth state.
    pub distinct: usize,
    pub failed: usize,
}

/// Whether `sweep` varies the delay: only then is τ_c predicted.
pub fn is_delay_sweep(sweep: &Sweep) -> bool {
    sweep.axes.iter().any(|a| a.param == "params.tau")
}

/// The scenario a prediction depends on: `s` without delay or noise, at `seed`.
fn key(s: &Scenario, seed: u64) -> Scenario {
    let mut s = s.clone();
    s.seed = seed;
    s.params.tau = 0.0;
    for o in &mut s.overrides {
        o.tau = None;
    }
    s.noise = None;
    s
}

/// τ_c of every cell and seed of `sweep`, on `threads` threads.
pub fn predict(sweep: &Sweep, seeds: &[u64], law: &ControllerFactory, threads: usize) -> Predicted {
    let mut jobs: Vec<Scenario> = Vec::new();
    let mut index: HashMap<u64, usize> = HashMap::new();
    let mut slot = |s: &Scenario, seed: u64| {
        let s = key(s, seed);
        *index.entry(s.hash()).or_insert_with(|| {
            jobs.push(s);
            jobs.len() - 1
        })
    };
    let mut cells = Vec::new();
    let mut refs = Vec::new();
    for cell in &sweep.cells {
        cells.push(
            seeds
                .iter()
                .map(|&k| slot(&cell.scenario, k))
                .collect::<Vec<_>>(),
        );
        if let Some(r) = &cell.reference {
            refs.push(seeds.iter().map(|&k| slot(r, k)).collect::<Vec<_>>());
        }
    }
    let found = run_all(&jobs, law, threads);
    let pick = |at: &[Vec<usize>]| -> Vec<Vec<f64>> {
        at.iter()
            .map(|per_seed| per_seed.iter().map(|&j| found[j]).collect())
            .collect()
    };
    Predicted {
        cell: pick(&cells),
        reference: pick(&refs),
        distinct: jobs.len(),
        failed: found.iter().filter(|t| t.is_nan()).count(),
    }
}

fn run_all(jobs: &[Scenario], law: &ControllerFactory, threads: usize) -> Vec<f64> {
    let next = AtomicUsize::new(0);
    let done = Mutex::new(vec![f64::NAN; jobs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, jobs.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(s) = jobs.get(i) else { break };
                let tau_c = match crate::margin::predict_nominal(s, law, MAX_DELAY) {
                    Ok(p) => p.tau_c.unwrap_or(f64::INFINITY),
                    Err(_) => f64::NAN,
                };
                if let Ok(mut d) = done.lock() {
                    d[i] = tau_c;
                }
            });
        }
    });
    done.into_inner().unwrap_or_default()
}

/// The median, q1 and q3 over the seeds of a cell's prediction (`reference`: its
/// reference's), +∞ counting as the largest, the seeds without one left out.
pub fn spread(p: &Predicted, cell: usize, reference: bool) -> Option<crate::paper::Spread> {
    let rows = if reference { &p.reference } else { &p.cell };
    crate::paper::Spread::of(rows.get(cell)?)
}

/// Whether a map of `metric` shows the reference's prediction (`M_ref`) or the cell's.
pub fn of_reference(metric: &str) -> bool {
    metric.ends_with("_ref")
}

/// Where `tau_c` falls on an axis of `values`, in cells (cell i spans i..i + 1, its
/// value at its centre); NaN beyond the axis.
pub fn position(values: &[f64], tau_c: f64) -> f64 {
    let n = values.len();
    if n == 0 || !tau_c.is_finite() {
        return f64::NAN;
    }
    if n == 1 {
        return if tau_c == values[0] { 0.5 } else { f64::NAN };
    }
    for i in 0..n - 1 {
        let (a, b) = (values[i], values[i + 1]);
        if (a..=b).contains(&tau_c) && b > a {
            return i as f64 + 0.5 + (tau_c - a) / (b - a);
        }
    }
    f64::NAN
}

/// The median predicted τ_c of `cell` that a map of `metric` shows.
pub fn median_at(p: Option<&Predicted>, metric: &str, cell: usize) -> Option<f64> {
    spread(p?, cell, of_reference(metric)).map(|s| s.median)
}

/// Whose prediction a map of `metric` shows.
pub fn law_of<'a>(sweep: &'a Sweep, metric: &str) -> &'a str {
    match (&sweep.spec.reference, of_reference(metric)) {
        (Some(r), true) => &r.label,
        _ => &sweep.spec.label,
    }
}

/// A panel title's note of a prediction off the map's delay range.
pub fn off_the_map(
    sweep: &Sweep,
    p: Option<&Predicted>,
    metric: &str,
    cell: usize,
    tau_on_x: bool,
) -> String {
    let Some(t) = median_at(p, metric, cell).filter(|_| tau_on_x) else {
        return String::new();
    };
    let (lo, hi) = sweep.axes[0]
        .values
        .iter()
        .filter_map(super::params::Value::num)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if (lo..=hi).contains(&t) {
        return String::new();
    }
    let t = if t.is_finite() {
        format!("{t:.2} s")
    } else {
        "∞".into()
    };
    format!(
        " · predicted τ_c ({}) = {t}, off the map",
        law_of(sweep, metric)
    )
}

/// sweep.md's section: per cell of the first τ value, the predicted τ_c's median and
/// IQR over the seeds, for the law and its reference.
pub fn markdown(sweep: &Sweep, p: &Predicted) -> String {
    use std::fmt::Write as _;
    let tau_axis = sweep.axes.iter().position(|a| a.param == "params.tau");
    let mut md = format!(
        "## Predicted critical delay\n\n`swarmrt margin` per cell and seed: the law linearised at the end of its nominal run (no delay, noise or faults), τ_c in s, median (q1–q3) over the seeds; ∞: stable at every delay up to {MAX_DELAY} s; {} of {} linearisations found no steady, smooth state.\n\n",
        p.failed, p.distinct
    );
    let others: Vec<&super::spec::Axis> = sweep
        .axes
        .iter()
        .enumerate()
        .filter(|(k, _)| Some(*k) != tau_axis)
        .map(|(_, a)| a)
        .collect();
    let head: Vec<&str> = others.iter().map(|a| a.param.as_str()).collect();
    let mut cols = vec![sweep.spec.label.clone()];
    if let Some(r) = &sweep.spec.reference {
        cols.push(r.label.clone());
    }
    let _ = writeln!(md, "| {} | {} |", head.join(" | "), cols.join(" | "));
    let _ = writeln!(md, "|{}", " --- |".repeat(head.len() + cols.len()));
    for (c, cell) in sweep.cells.iter().enumerate() {
        if tau_axis.is_some_and(|t| cell.index[t] != 0) {
            continue;
        }
        let values = sweep.values(cell);
        let names: Vec<String> = (0..sweep.axes.len())
            .filter(|k| Some(*k) != tau_axis)
            .map(|k| values[k].to_string())
            .collect();
        let mut row = vec![text(spread(p, c, false))];
        if sweep.spec.reference.is_some() {
            row.push(text(spread(p, c, true)));
        }
        let _ = writeln!(md, "| {} | {} |", names.join(" | "), row.join(" | "));
    }
    md.push('\n');
    md
}

fn text(s: Option<crate::paper::Spread>) -> String {
    let f = |x: f64| {
        if x.is_finite() {
            format!("{x:.3}")
        } else {
            "∞".into()
        }
    };
    s.map_or("–".into(), |s| {
        format!("{} ({}–{})", f(s.median), f(s.q1), f(s.q3))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_delay_falls_on_the_map_between_the_centres_of_its_cells() {
        let axis = [0.0, 0.1, 0.2, 0.3];
        assert_eq!(position(&axis, 0.0), 0.5);
        assert!((position(&axis, 0.15) - 2.0).abs() < 1e-12);
        assert!((position(&axis, 0.3) - 3.5).abs() < 1e-12);
        assert!(position(&axis, 0.31).is_nan());
        assert!(position(&axis, -0.1).is_nan());
        assert!(position(&axis, f64::INFINITY).is_nan());
        assert!(position(&[0.4], 0.4) == 0.5 && position(&[0.4], 0.5).is_nan());
    }

    #[test]
    fn reference_maps_show_the_reference_prediction() {
        assert!(of_reference("gamma_last5s_mean_ref"));
        assert!(!of_reference("gamma_last5s_mean_diff"));
        assert!(!of_reference("path_length"));
    }
}
