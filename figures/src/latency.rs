//! Latency against percentile: `latency.svg` (a run's stages, with its budget) and the
//! per-stage panels of `swarmrt compare` (several runs on one stage).

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use swarmrt_record::latency::{parse_percentile_distribution, Stage};
use swarmrt_record::read_summary;
use swarmrt_scenario::InputError;

use crate::{labelled_line, legend, palette, plot_err, Area, Result};

/// One percentile distribution: its legend label and its (value µs, percentile, count)
/// rows.
#[derive(Clone, Debug)]
pub struct Curve {
    pub label: String,
    pub rows: Vec<(f64, f64, u64)>,
}

/// x = log10(1 / (1 - percentile)): 0 → 0 %, 1 → 90 %, 2 → 99 %, 3 → 99.9 % ...
fn x_of(q: f64) -> f64 {
    (1.0 / (1.0 - q.min(0.999_999))).log10()
}

/// Stage `stage` of run `dir`, if it has an `.hgrm` file.
pub fn read_curve(dir: &Path, stage: Stage) -> Result<Option<Vec<(f64, f64, u64)>>> {
    let path = dir.join("latency").join(format!("{}.hgrm", stage.name()));
    if std::fs::symlink_metadata(&path).is_err() {
        return Ok(None);
    }
    let text = swarmrt_record::safe::read_to_string(&path, swarmrt_record::safe::LARGE_FILE)
        .map_err(|source| InputError::Read {
            path: path.clone(),
            source,
        })?;
    let rows = parse_percentile_distribution(&text).map_err(|message| InputError::Parse {
        file: path.display().to_string(),
        message,
    })?;
    Ok(Some(rows))
}

/// `latency.svg` from `latency/<stage>.hgrm`, if the run has latency data.
pub fn latency_figure(dir: &Path) -> Result<Option<PathBuf>> {
    let mut curves = Vec::new();
    for s in Stage::ALL {
        if let Some(rows) = read_curve(dir, s)? {
            curves.push(Curve {
                label: s.name().to_string(),
                rows,
            });
        }
    }
    if curves.is_empty() {
        return Ok(None);
    }
    let summary = read_summary(dir).ok();
    let process = summary.as_ref().and_then(|s| s.process.as_ref());
    let budget_us = process.map_or(20_000.0, |p| p.latency.budget_us);
    let title = match (&summary, process) {
        (Some(s), Some(p)) => format!(
            "{}: run `{}`, {} mode, N = {} agents: latency by percentile",
            s.scenario, p.run, p.mode, s.agents
        ),
        _ => "latency by percentile, per stage".to_string(),
    };
    let path = dir.join("latency.svg");
    {
        let root = SVGBackend::new(&path, (960, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw_latency(&root, &title, &curves, Some(budget_us))?;
        root.present().map_err(plot_err)?;
    }
    Ok(Some(path))
}

/// One panel: `curves` against percentile on a log latency axis, with the budget as a
/// line. The axis reaches 1.5 decades above the highest value so the legend (upper
/// left) sits clear of every curve and of the budget line.
pub fn draw_latency(
    area: &Area<'_>,
    title: &str,
    curves: &[Curve],
    budget_us: Option<f64>,
) -> Result<()> {
    let values = || curves.iter().flat_map(|c| c.rows.iter());
    let x1 = values()
        .filter(|(_, q, _)| *q < 1.0)
        .map(|(_, q, _)| x_of(*q))
        .fold(2.0, f64::max)
        .ceil();
    let lo = values()
        .map(|(v, _, _)| *v)
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let hi = values()
        .map(|(v, _, _)| *v)
        .fold(budget_us.unwrap_or(0.0), f64::max);
    // Values below 1 µs (a stage that took no time) sit on the axis' floor instead of
    // stretching it down by decades nobody reads.
    let (lo, hi) = if lo.is_finite() {
        (lo.max(FLOOR_US), hi.max(FLOOR_US))
    } else {
        (1.0, 10.0)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .margin_right(45)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..x1, ((lo / 2.0).max(FLOOR_US)..hi * 30.0).log_scale())
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (ms)")
        .x_labels(x1 as usize + 1)
        .x_label_formatter(&|x| {
            let p = 100.0 * (1.0 - 10f64.powf(-x));
            let digits = (x.round() as usize).saturating_sub(2);
            format!("{p:.digits$}%")
        })
        .y_label_formatter(&|y| format_ms(*y / 1000.0))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    for (i, c) in curves.iter().enumerate() {
        let pts: Vec<(f64, f64)> = c
            .rows
            .iter()
            .filter(|(_, q, _)| *q < 1.0)
            .map(|(v, q, _)| (x_of(*q), v.max(FLOOR_US)))
            .collect();
        labelled_line(&mut chart, pts, palette(i), &c.label)?;
    }
    if let Some(b) = budget_us {
        budget_line(&mut chart, x1, b)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// The budget `b` (µs) as a thick line across a latency chart, with its legend entry.
pub(crate) fn budget_line(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<RangedCoordf64, LogCoord<f64>>>,
    x1: f64,
    b: f64,
) -> Result<()> {
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, b), (x1, b)],
            BLACK.stroke_width(3),
        ))
        .map_err(plot_err)?
        .label(format!("budget {} ms", b / 1000.0))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(3)));
    Ok(())
}

/// The lowest latency a figure shows (µs): 1 µs.
pub(crate) const FLOOR_US: f64 = 1.0;

/// A log axis' tick in ms as people write it: `0.001`, `0.5`, `20`, `1000`.
pub(crate) fn format_ms(v: f64) -> String {
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        // Enough digits for the first significant one, no float tail.
        let digits = (-v.log10()).ceil().max(1.0) as usize;
        let s = format!("{v:.digits$}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_ticks_in_ms_read_as_written() {
        let shown: Vec<String> = [0.001, 0.01, 0.1, 0.5, 1.0, 20.0, 1000.0, 10_000.0]
            .iter()
            .map(|&v| format_ms(v))
            .collect();
        assert_eq!(
            shown,
            ["0.001", "0.01", "0.1", "0.5", "1", "20", "1000", "10000"]
        );
    }
}
