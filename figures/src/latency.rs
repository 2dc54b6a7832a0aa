//! `latency.svg`: latency against percentile per stage, with the step budget.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use swarmrt_record::latency::{parse_percentile_distribution, Stage};
use swarmrt_record::read_summary;
use swarmrt_scenario::InputError;

use crate::{labelled_line, legend, palette, plot_err, Result};

/// One stage's percentile distribution: (value µs, percentile, count).
type Curve = (&'static str, Vec<(f64, f64, u64)>);

/// x = log10(1 / (1 - percentile)): 0 → 0 %, 1 → 90 %, 2 → 99 %, 3 → 99.9 % ...
fn x_of(q: f64) -> f64 {
    (1.0 / (1.0 - q.min(0.999_999))).log10()
}

/// The stages the run has `.hgrm` files of.
fn read_curves(dir: &Path) -> Result<Vec<Curve>> {
    let mut stages = Vec::new();
    for s in Stage::ALL {
        let path = dir.join("latency").join(format!("{}.hgrm", s.name()));
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let rows = parse_percentile_distribution(&text).map_err(|message| InputError::Parse {
            file: path.display().to_string(),
            message,
        })?;
        stages.push((s.name(), rows));
    }
    Ok(stages)
}

/// `latency.svg` from `latency/<stage>.hgrm`, if the run has latency data.
pub fn latency_figure(dir: &Path) -> Result<Option<PathBuf>> {
    let stages = read_curves(dir)?;
    if stages.is_empty() {
        return Ok(None);
    }
    let budget_us = read_summary(dir)
        .ok()
        .and_then(|s| s.process.map(|p| p.latency.budget_us))
        .unwrap_or(20_000.0);
    let x1 = stages
        .iter()
        .flat_map(|(_, r)| {
            r.iter()
                .filter(|(_, q, _)| *q < 1.0)
                .map(|(_, q, _)| x_of(*q))
        })
        .fold(2.0, f64::max)
        .ceil();
    let lo = stages
        .iter()
        .flat_map(|(_, r)| r.iter().map(|(v, _, _)| *v))
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let hi = stages
        .iter()
        .flat_map(|(_, r)| r.iter().map(|(v, _, _)| *v))
        .fold(budget_us, f64::max);
    let path = dir.join("latency.svg");
    draw(&path, &stages, budget_us, x1, (lo, hi))?;
    Ok(Some(path))
}

/// Draws the curves up to percentile axis `x1`, latency range `(lo, hi)` µs.
fn draw(
    path: &Path,
    stages: &[Curve],
    budget_us: f64,
    x1: f64,
    (lo, hi): (f64, f64),
) -> Result<()> {
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "latency by percentile, per stage (budget = dt)",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x1, ((lo / 2.0).max(0.01)..hi * 2.0).log_scale())
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (µs)")
        .x_labels(x1 as usize + 1)
        .x_label_formatter(&|x| {
            let p = 100.0 * (1.0 - 10f64.powf(-x));
            let digits = (x.round() as usize).saturating_sub(2);
            format!("{p:.digits$}%")
        })
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    for (i, (name, rows)) in stages.iter().enumerate() {
        let color = palette(i);
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|(v, q, _)| *q < 1.0 && *v > 0.0)
            .map(|(v, q, _)| (x_of(*q), *v))
            .collect();
        labelled_line(&mut chart, pts, color, name)?;
    }
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, budget_us), (x1, budget_us)],
            BLACK.stroke_width(3),
        ))
        .map_err(plot_err)?
        .label(format!("budget {} ms", budget_us / 1000.0))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(3)));
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present().map_err(plot_err)?;
    Ok(())
}
