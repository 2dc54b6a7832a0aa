//! `swarmrt compare`: several runs overlaid, one SVG for the metrics panels and one for
//! the latency curves, a panel per stage.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use swarmrt_record::latency::Stage;

use crate::latency::{draw_latency, read_curve, Curve};
use crate::{draw_metrics_row, load, plot_err, Result};

/// Draws `compare-metrics.svg` and (when any run has latency data)
/// `compare-latency.svg` into `out`, each run labelled as in `labels`. A run directory
/// with no trajectories.csv (a baseline kept as its summary.json alone) is left out of
/// the metrics panels.
pub fn compare_figures(out: &Path, dirs: &[PathBuf], labels: &[String]) -> Result<Vec<PathBuf>> {
    let mut runs = Vec::new();
    for (d, label) in dirs.iter().zip(labels) {
        if d.join("trajectories.csv").exists() {
            runs.push((label.as_str(), load(d)?));
        }
    }
    let named: Vec<(&str, &crate::RunData)> = runs.iter().map(|(l, r)| (*l, r)).collect();
    let metrics = out.join("compare-metrics.svg");
    {
        let root = SVGBackend::new(&metrics, (1500, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw_metrics_row(&root, "", &named)?;
        root.present().map_err(plot_err)?;
    }
    let mut files = vec![metrics];
    let mut panels = Vec::new();
    for stage in Stage::ALL {
        let mut curves = Vec::new();
        for (dir, label) in dirs.iter().zip(labels) {
            if let Some(rows) = read_curve(dir, stage)? {
                curves.push(Curve {
                    label: label.clone(),
                    rows,
                });
            }
        }
        if !curves.is_empty() {
            panels.push((stage, curves));
        }
    }
    if !panels.is_empty() {
        let path = out.join("compare-latency.svg");
        let rows = panels.len().div_ceil(2);
        {
            let root = SVGBackend::new(&path, (1500, 520 * rows as u32)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            let cells = root.split_evenly((rows, 2));
            for (cell, (stage, curves)) in cells.iter().zip(&panels) {
                let title = format!("{}: {}", stage.name(), stage.headline());
                // The budget line only where it means something: the step stage.
                let budget = (*stage == Stage::Step)
                    .then(|| budget_of(&dirs[0]))
                    .flatten();
                draw_latency(cell, &title, curves, budget)?;
            }
            root.present().map_err(plot_err)?;
        }
        files.push(path);
    }
    Ok(files)
}

fn budget_of(dir: &Path) -> Option<f64> {
    swarmrt_record::read_summary(dir)
        .ok()
        .and_then(|s| s.process.map(|p| p.latency.budget_us))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A generous width of `text` in sans-serif at `px` (0.6 em a character; plotters
    /// measures no text without its ttf feature).
    fn width(text: &str, px: f64) -> f64 {
        text.chars().count() as f64 * 0.6 * px
    }

    #[test]
    fn every_latency_panel_title_fits_its_half_of_the_figure() {
        for stage in Stage::ALL {
            let title = format!("{}: {}", stage.name(), stage.headline());
            assert!(width(&title, 18.0) <= 1500.0 / 2.0 - 60.0, "{title}");
        }
    }
}
