//! Figures, drawn with plotters into SVG from a run directory's files, so that
//! `swarmrt report RUN_DIR` can redraw any run, whichever engine wrote it.
//!
//! - `trajectories.svg`: the 3D agent paths (the paper's Fig. 2), start and end marked,
//!   agents that died marked with a cross where they died;
//! - `metrics.svg`: the three panels of the paper's Fig. 3: alignment gamma(t),
//!   min/mean/max inter-agent distance, the centroid path with S; a death is a dashed
//!   line at its time;
//! - `latency.svg`: latency against percentile per stage, with the step budget;
//! - `latency-time.svg` (realtime): latency over time per interval, max and p99 against
//!   the budget, and the late states of each second by cause;
//! - `compare-metrics.svg`, `compare-latency.svg`: several runs overlaid (`swarmrt compare`).
//!
//! The drawing functions take a drawing area and several runs, so the paper figures
//! compose them into grids.

mod compare;
mod data;
mod latency;
mod over_time;
mod panels;
mod paper;
pub mod sweep;

use std::path::{Path, PathBuf};

use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use swarmrt_scenario::InputError;

pub use compare::compare_figures;
pub use data::{load, RunData};
pub use latency::{draw_latency, latency_figure, Curve};
pub use over_time::latency_time_figure;
pub use panels::{
    draw_centroids, draw_distances, draw_gamma, draw_metrics_row, draw_trajectories, palette,
};
pub use paper::paper_figures;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The run directory's files are missing or malformed.
    #[error(transparent)]
    Input(#[from] InputError),
    /// Drawing or writing the SVG failed.
    #[error("figure: {0}")]
    Draw(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

fn plot_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Draw(e.to_string())
}

/// A line of `color` with a legend entry `label`.
fn labelled_line<CT>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, CT>,
    points: Vec<CT::From>,
    color: RGBColor,
    label: &str,
) -> Result<()>
where
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    chart
        .draw_series(LineSeries::new(points, color.stroke_width(2)))
        .map_err(plot_err)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
    Ok(())
}

/// The legend box, at `position`.
fn legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)
}

/// The drawing area every panel draws into.
pub type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// `trajectories.svg` and `metrics.svg` of one run directory.
pub fn run_figures(dir: &Path) -> Result<Vec<PathBuf>> {
    run_figures_of(dir, &load(dir)?)
}

/// `trajectories.svg` and `metrics.svg` of `run`, into its directory `dir`.
pub fn run_figures_of(dir: &Path, run: &RunData) -> Result<Vec<PathBuf>> {
    let traj = dir.join("trajectories.svg");
    {
        let root = SVGBackend::new(&traj, (800, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let title = format!(
            "{}: {} agents, start ● end ▲{}",
            run.name,
            run.agents,
            if run.deaths.is_empty() {
                ""
            } else {
                ", died ✕"
            }
        );
        draw_trajectories(&root, &title, run)?;
        root.present().map_err(plot_err)?;
    }
    let metrics = dir.join("metrics.svg");
    {
        let root = SVGBackend::new(&metrics, (1500, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw_metrics_row(&root, "", &[(run.name.as_str(), run)])?;
        root.present().map_err(plot_err)?;
    }
    Ok(vec![traj, metrics])
}

/// Every figure of a run directory: what `swarmrt report` draws.
pub fn report(dir: &Path) -> Result<Vec<PathBuf>> {
    report_of(dir, &load(dir)?)
}

/// [`report`] for a run already in memory: the same figures, to the byte, without
/// reading the CSVs back.
pub fn report_of(dir: &Path, run: &RunData) -> Result<Vec<PathBuf>> {
    let mut files = run_figures_of(dir, run)?;
    files.extend(latency_figure(dir)?);
    files.extend(latency_time_figure(dir)?);
    Ok(files)
}
