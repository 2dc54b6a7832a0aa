//! What a sweep writes: sweep.csv (one row per run), cells.csv (median and IQR per
//! cell), sweep.md (readable tables) and one figure per metric.
//!
//! Everything is a function of the spec and the outcomes, so a rerun of the same spec
//! writes byte-identical CSVs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use swarmrt_figures::sweep::{heatmaps, lines, Grid, Series};
use swarmrt_record::Outcome;
use swarmrt_runtime::{Error, Result};

use super::params::Value;
use super::spec::{split_metric, METRICS};
use super::{predict, Results, Sweep};
use crate::paper::Spread;

/// A metric of one outcome; a time never reached is +inf, a missing value NaN.
fn base_value(o: &Outcome, metric: &str) -> f64 {
    match metric {
        "final_gamma" => o.final_gamma.unwrap_or(f64::NAN),
        "gamma_last5s_mean" => o.gamma_last5s_mean.unwrap_or(f64::NAN),
        "gamma_mean" => o.gamma_mean.unwrap_or(f64::NAN),
        "t_gamma95" => o.t_gamma95.unwrap_or(f64::INFINITY),
        "path_length" => o.path_length,
        "dmin_run" => o.dmin_run.unwrap_or(f64::NAN),
        _ => f64::NAN,
    }
}

/// A metric (`M`, `M_ref`, `M_diff`, `M_ratio`) of one seed of a cell.
fn value(run: &(Outcome, Option<Outcome>), metric: &str) -> f64 {
    let (base, derived) = split_metric(metric);
    let cell = base_value(&run.0, base);
    let reference = run.1.as_ref().map_or(f64::NAN, |r| base_value(r, base));
    match derived {
        None => cell,
        Some("ref") => reference,
        Some("diff") => cell - reference,
        Some(_) => cell / reference,
    }
}

/// Every metric name the files carry: the base ones, and with a reference the derived.
fn all_metrics(sweep: &Sweep) -> Vec<String> {
    let mut out: Vec<String> = METRICS.iter().map(|m| m.to_string()).collect();
    if sweep.spec.reference.is_some() {
        for suffix in ["ref", "diff", "ratio"] {
            out.extend(METRICS.iter().map(|m| format!("{m}_{suffix}")));
        }
    }
    out
}

/// The median and IQR of a metric in a cell, over its seeds.
fn spread(results: &Results, cell: usize, metric: &str) -> Option<Spread> {
    let v: Vec<f64> = results.runs[cell]
        .iter()
        .map(|r| value(r, metric))
        .collect();
    Spread::of(&v)
}

fn num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

fn csv_field(v: &Value) -> String {
    match v {
        Value::Num(x) => format!("{x}"),
        Value::Text(t) if t.contains([',', '"']) => format!("\"{}\"", t.replace('"', "\"\"")),
        Value::Text(t) => t.clone(),
    }
}

fn axis_header(sweep: &Sweep) -> String {
    sweep
        .axes
        .iter()
        .map(|a| a.param.as_str())
        .collect::<Vec<_>>()
        .join(",")
}

/// sweep.csv: one row per run (cell, seed, and which run), every outcome metric.
pub fn sweep_csv(sweep: &Sweep, results: &Results) -> String {
    let p = results.predicted.as_ref();
    let tau_c = if p.is_some() { ",tau_c" } else { "" };
    let mut out = format!(
        "{},seed,run,{}{tau_c}\n",
        axis_header(sweep),
        METRICS.join(",")
    );
    let reference = sweep.spec.reference.as_ref().map(|r| r.label.as_str());
    for (c, cell) in sweep.cells.iter().enumerate() {
        let axes: Vec<String> = sweep.values(cell).into_iter().map(csv_field).collect();
        for (k, (&seed, run)) in results.seeds.iter().zip(&results.runs[c]).enumerate() {
            let roles = [
                (sweep.spec.label.as_str(), Some(&run.0), p.map(|p| &p.cell)),
                (
                    reference.unwrap_or(""),
                    run.1.as_ref(),
                    p.map(|p| &p.reference),
                ),
            ];
            for (label, o, predicted) in roles.into_iter().filter(|(l, ..)| !l.is_empty()) {
                let Some(o) = o else { continue };
                let m: Vec<String> = METRICS.iter().map(|m| num(base_value(o, m))).collect();
                let t = predicted.map_or(String::new(), |t| format!(",{}", num(t[c][k])));
                let _ = writeln!(out, "{},{seed},{label},{}{t}", axes.join(","), m.join(","));
            }
        }
    }
    out
}

/// cells.csv: per cell, the runs and the median, q1 and q3 of every metric.
pub fn cells_csv(sweep: &Sweep, results: &Results) -> String {
    let metrics = all_metrics(sweep);
    let p = results.predicted.as_ref();
    let mut predicted = Vec::new();
    if p.is_some() {
        predicted.push(("tau_c", false));
        if sweep.spec.reference.is_some() {
            predicted.push(("tau_c_ref", true));
        }
    }
    let names = metrics
        .iter()
        .map(String::as_str)
        .chain(predicted.iter().map(|x| x.0));
    let cols: Vec<String> = names
        .flat_map(|m| [format!("{m}_median"), format!("{m}_q1"), format!("{m}_q3")])
        .collect();
    let mut out = format!("{},seeds,{}\n", axis_header(sweep), cols.join(","));
    for (c, cell) in sweep.cells.iter().enumerate() {
        let axes: Vec<String> = sweep.values(cell).into_iter().map(csv_field).collect();
        let three = |s: Option<Spread>| match s {
            Some(s) => [num(s.median), num(s.q1), num(s.q3)],
            None => [String::new(), String::new(), String::new()],
        };
        let mut stats: Vec<String> = metrics
            .iter()
            .flat_map(|m| three(spread(results, c, m)))
            .collect();
        if let Some(p) = p {
            for &(_, reference) in &predicted {
                stats.extend(three(predict::spread(p, c, reference)));
            }
        }
        let _ = writeln!(
            out,
            "{},{},{}",
            axes.join(","),
            results.runs[c].len(),
            stats.join(",")
        );
    }
    out
}

/// The cell at the given axis indices (cells are in combination order, the last axis
/// fastest).
fn cell_at(sweep: &Sweep, index: &[usize]) -> usize {
    index
        .iter()
        .zip(&sweep.axes)
        .fold(0, |at, (&i, a)| at * a.values.len() + i)
}

fn median_text(s: Option<Spread>) -> String {
    match s {
        Some(s) if s.median.is_infinite() => "not reached".into(),
        Some(s) => format!("{:.3}", s.median),
        None => "n/a".into(),
    }
}

/// What a metric means, for titles.
fn describe(sweep: &Sweep, metric: &str) -> String {
    let (base, derived) = split_metric(metric);
    let reference = sweep
        .spec
        .reference
        .as_ref()
        .map_or("", |r| r.label.as_str());
    let label = &sweep.spec.label;
    match derived {
        None => format!("{base} ({label})"),
        Some("ref") => format!("{base} ({reference})"),
        Some("diff") => format!("{base}: {label} − {reference}"),
        Some(_) => format!("{base}: {label} / {reference}"),
    }
}

/// sweep.md: per metric, the median per cell as a table (rows: axis 1, columns: axis 2,
/// one table per value of axis 3).
pub fn markdown(sweep: &Sweep, results: &Results) -> String {
    let s = &sweep.spec;
    let over = match &sweep.replay_of {
        Some(dir) => format!(
            "What-ifs of the run `{dir}`: each cell replays its journal (its scenario, misses and faults) with the cell's parameters, {} seeds per cell from the run's",
            s.seeds
        ),
        None => format!("Base scenario `{}`, {} seeds per cell", s.base, s.seeds),
    };
    let mut md = format!(
        "# Sweep `{}`\n\n{over}, {} cells; ",
        s.name,
        sweep.cells.len()
    );
    let axes: Vec<String> = sweep
        .axes
        .iter()
        .map(|a| {
            let v: Vec<String> = a.values.iter().map(|v| v.to_string()).collect();
            format!("`{}` ∈ {{{}}}", a.param, v.join(", "))
        })
        .collect();
    let _ = writeln!(
        md,
        "{}. Entries are medians over the seeds; cells.csv has the IQRs.\n",
        axes.join(" × ")
    );
    for metric in &s.metrics {
        let _ = writeln!(md, "## {}\n", describe(sweep, metric));
        let pages = sweep.axes.get(2).map_or(1, |a| a.values.len());
        for page in 0..pages {
            if let Some(a) = sweep.axes.get(2) {
                let _ = writeln!(md, "`{}` = {}\n", a.param, a.values[page]);
            }
            md.push_str(&table(sweep, results, metric, page));
            md.push('\n');
        }
    }
    if let Some(p) = &results.predicted {
        md.push_str(&predict::markdown(sweep, p));
    }
    md
}

fn table(sweep: &Sweep, results: &Results, metric: &str, page: usize) -> String {
    let a = &sweep.axes[0];
    let columns: Vec<String> = match sweep.axes.get(1) {
        Some(b) => b
            .values
            .iter()
            .map(|v| format!("{} = {v}", b.param))
            .collect(),
        None => vec![metric.to_string()],
    };
    let mut md = format!(
        "| {} | {} |\n|{}\n",
        a.param,
        columns.join(" | "),
        " --- |".repeat(columns.len() + 1)
    );
    for (i, v) in a.values.iter().enumerate() {
        let cells: Vec<String> = (0..columns.len())
            .map(|j| {
                let mut index = vec![i];
                if sweep.axes.len() > 1 {
                    index.push(j);
                }
                if sweep.axes.len() > 2 {
                    index.push(page);
                }
                median_text(spread(results, cell_at(sweep, &index), metric))
            })
            .collect();
        let _ = writeln!(md, "| {v} | {} |", cells.join(" | "));
    }
    md
}

/// The figure of one metric: lines with IQR bands over axis 1 when there is one axis or
/// the second has at most 4 values; otherwise a heatmap per value of axis 3.
fn figure(sweep: &Sweep, results: &Results, metric: &str, path: &Path) -> Result<()> {
    let title = format!("{}: {}", sweep.spec.name, describe(sweep, metric));
    let a = &sweep.axes[0];
    let draw_err =
        |e: swarmrt_figures::Error| Error::Fault(format!("figure {}: {e}", path.display()));
    let lines_plot =
        sweep.axes.len() == 1 || (sweep.axes.len() == 2 && sweep.axes[1].values.len() <= 4);
    if lines_plot {
        let x: Vec<String> = a.values.iter().map(|v| v.to_string()).collect();
        let (x_label, y_label) = (with_unit(&a.param), with_unit(metric));
        let series = line_series(sweep, results, metric);
        return lines(path, &title, &x_label, &y_label, &x, &series).map_err(draw_err);
    }
    let pages = sweep.axes.get(2).map_or(1, |c| c.values.len());
    let grids: Vec<Grid> = (0..pages)
        .map(|page| grid(sweep, results, metric, page))
        .collect();
    let diverging = split_metric(metric).1 == Some("diff");
    heatmaps(path, &title, &with_unit(metric), &grids, diverging).map_err(draw_err)
}

/// The cell at axis-1 index `i`, axis-2 index `j` (if there is an axis 2) and axis-3
/// index `page` (if there is an axis 3).
fn cell_of(sweep: &Sweep, i: usize, j: usize, page: usize) -> usize {
    let index = [i, j, page];
    cell_at(sweep, &index[..sweep.axes.len().min(3)])
}

/// One line per value of axis 2 (or one): its medians and IQR over axis 1, and a
/// delay sweep's predicted τ_c.
fn line_series(sweep: &Sweep, results: &Results, metric: &str) -> Vec<Series> {
    let a = &sweep.axes[0];
    let tau_on_x = a.param == "params.tau";
    let groups = sweep.axes.get(1).map_or(1, |b| b.values.len());
    (0..groups)
        .map(|j| {
            let stats: Vec<Option<Spread>> = (0..a.values.len())
                .map(|i| spread(results, cell_of(sweep, i, j, 0), metric))
                .collect();
            let pick = |f: fn(&Spread) -> f64| {
                stats
                    .iter()
                    .map(|s| s.as_ref().map_or(f64::NAN, f))
                    .collect()
            };
            let predicted =
                predict::median_at(results.predicted.as_ref(), metric, cell_of(sweep, 0, j, 0))
                    .filter(|_| tau_on_x);
            let label = sweep.axes.get(1).map_or(metric.to_string(), |b| {
                format!("{} = {}", b.param, b.values[j])
            });
            Series {
                label: match predicted {
                    Some(t) => format!("{label}; predicted τ_c {t:.3} s (vertical)"),
                    None => label,
                },
                median: pick(|s| s.median),
                q1: pick(|s| s.q1),
                q3: pick(|s| s.q3),
                predicted,
            }
        })
        .collect()
}

/// The heatmap of one value of axis 3: medians over axes 1 × 2, and a delay sweep's
/// predicted τ_c as a line (or, off the map, in its title).
fn grid(sweep: &Sweep, results: &Results, metric: &str, page: usize) -> Grid {
    let (a, b) = (&sweep.axes[0], &sweep.axes[1]);
    let tau_on_x = a.param == "params.tau";
    let predicted = results.predicted.as_ref();
    let x_values: Vec<f64> = a
        .values
        .iter()
        .map(|v| v.num().unwrap_or(f64::NAN))
        .collect();
    let off = predict::off_the_map(
        sweep,
        predicted,
        metric,
        cell_of(sweep, 0, 0, page),
        tau_on_x,
    );
    Grid {
        title: sweep.axes.get(2).map_or(String::new(), |c| {
            format!("{} = {}", c.param, c.values[page])
        }) + &off,
        line: if tau_on_x && predicted.is_some() {
            (0..b.values.len())
                .map(|j| {
                    predict::median_at(predicted, metric, cell_of(sweep, 0, j, page))
                        .map_or(f64::NAN, |t| predict::position(&x_values, t))
                })
                .collect()
        } else {
            Vec::new()
        },
        line_label: format!("predicted τ_c ({})", predict::law_of(sweep, metric)),
        x_label: with_unit(&a.param),
        x: a.values.iter().map(|v| v.to_string()).collect(),
        y_label: with_unit(&b.param),
        y: b.values.iter().map(|v| v.to_string()).collect(),
        z: (0..b.values.len())
            .map(|j| {
                (0..a.values.len())
                    .map(|i| {
                        spread(results, cell_of(sweep, i, j, page), metric)
                            .map_or(f64::NAN, |s| s.median)
                    })
                    .collect()
            })
            .collect(),
    }
}

/// Writes sweep.csv, cells.csv, sweep.md and `<metric>.svg` into `out`; returns the
/// files written.
pub fn write(sweep: &Sweep, results: &Results, out: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (name, text) in [
        ("sweep.csv", sweep_csv(sweep, results)),
        ("cells.csv", cells_csv(sweep, results)),
        ("sweep.md", markdown(sweep, results)),
    ] {
        let path = out.join(name);
        swarmrt_record::safe::write_whole(&path, text.as_bytes())?;
        files.push(path);
    }
    for metric in &sweep.spec.metrics {
        let path = out.join(format!("{metric}.svg"));
        figure(sweep, results, metric, &path)?;
        files.push(path);
    }
    Ok(files)
}

/// An axis or metric name with its unit: `params.tau (s)`, `path_length (m)`.
pub fn with_unit(name: &str) -> String {
    let base = name.rsplit('.').next().unwrap_or(name);
    let base = base
        .trim_end_matches("_diff")
        .trim_end_matches("_ratio")
        .trim_end_matches("_ref");
    let unit = match base {
        "tau" | "t_ph" | "duration" | "dt" | "t_gamma95" => "s",
        "r" | "delta" | "side" | "path_length" | "dmin_run" => "m",
        "v_max" | "speed_sigma" => "m/s",
        "u_max" => "m/s²",
        "agents" => "agents",
        "scale" => "× the paper's sigmas",
        "theta" | "gamma_last5s_mean" | "gamma_mean" | "final_gamma" => "1",
        _ => return name.to_string(),
    };
    if name.ends_with("_ratio") {
        return format!("{name} (ratio)");
    }
    format!("{name} ({unit})")
}

#[cfg(test)]
mod unit_tests {
    use super::with_unit;

    #[test]
    fn axes_and_metrics_carry_their_units() {
        assert_eq!(with_unit("params.tau"), "params.tau (s)");
        assert_eq!(
            with_unit("noise.scale"),
            "noise.scale (× the paper's sigmas)"
        );
        assert_eq!(with_unit("path_length_ratio"), "path_length_ratio (ratio)");
        assert_eq!(
            with_unit("gamma_last5s_mean_diff"),
            "gamma_last5s_mean_diff (1)"
        );
        assert_eq!(with_unit("reading"), "reading");
    }
}
