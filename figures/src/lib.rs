//! Figures, drawn with plotters into SVG from a run directory's files, so that
//! `swarmrt report RUN_DIR` can redraw any run, whichever engine wrote it.
//!
//! - `trajectories.svg`: the 3D agent paths (the paper's Fig. 2), start and end marked,
//!   agents that died marked with a cross where they died;
//! - `metrics.svg`: the three panels of the paper's Fig. 3: alignment gamma(t),
//!   min/mean/max inter-agent distance, the centroid path with S;
//! - `latency.svg`: latency against percentile per stage, with the step budget.
//!
//! The drawing functions take a drawing area and several runs, so the paper figures
//! compose them into grids.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::ranged3d::Cartesian3d;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use swarmrt_agents::DVec3;

use swarmrt_record::latency::{parse_percentile_distribution, Stage};
use swarmrt_record::read_summary;
use swarmrt_record::schema::{self, MetricsRow};
use swarmrt_scenario::InputError;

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

/// At most this many agents are drawn in a trajectory plot.
const MAX_AGENTS_DRAWN: usize = 100;
/// At most this many points per line.
const MAX_POINTS: usize = 400;

fn plot_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Draw(e.to_string())
}

/// What the figures need of a run.
#[derive(Clone, Debug, Default)]
pub struct RunData {
    pub name: String,
    /// Positions by agent: (t, p).
    pub paths: BTreeMap<u32, Vec<(f64, DVec3)>>,
    pub metrics: Vec<MetricsRow>,
    /// Agents whose rows end before the run does: (id, t, position).
    pub deaths: Vec<(u32, f64, DVec3)>,
    pub path_length: f64,
    pub agents: usize,
}

/// Loads trajectories.csv, metrics.csv and summary.json of a run directory.
pub fn load(dir: &Path) -> Result<RunData, InputError> {
    let summary = read_summary(dir)?;
    let mut paths: BTreeMap<u32, Vec<(f64, DVec3)>> = BTreeMap::new();
    let mut last_t = f64::NEG_INFINITY;
    for row in schema::read_trajectories(&dir.join("trajectories.csv"))? {
        paths.entry(row.id).or_default().push((row.t, row.p()));
        last_t = last_t.max(row.t);
    }
    let metrics = schema::read_metrics(&dir.join("metrics.csv"))?;
    let deaths = paths
        .iter()
        .filter_map(|(id, path)| {
            path.last()
                .filter(|(t, _)| *t < last_t)
                .map(|(t, p)| (*id, *t, *p))
        })
        .collect();
    Ok(RunData {
        name: summary.scenario.clone(),
        paths,
        metrics,
        deaths,
        path_length: summary.outcome.path_length,
        agents: summary.agents,
    })
}

/// At most about MAX_POINTS evenly spaced elements, always with the last one.
fn thin<T: Copy>(v: &[T]) -> Vec<T> {
    if v.is_empty() {
        return Vec::new();
    }
    let stride = v.len().div_ceil(MAX_POINTS).max(1);
    let mut out: Vec<T> = v.iter().step_by(stride).copied().collect();
    if !(v.len() - 1).is_multiple_of(stride) {
        out.extend(v.last().copied());
    }
    out
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// A colour per agent (or per run).
pub fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// A 3D chart around `points` (plotted as x, z, y: z up), axes drawn.
fn chart_3d<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    points: impl Iterator<Item = DVec3> + Clone,
    scale: f64,
) -> Result<
    ChartContext<'a, SVGBackend<'b>, Cartesian3d<RangedCoordf64, RangedCoordf64, RangedCoordf64>>,
> {
    let (x0, x1) = range(points.clone().map(|p| p.x));
    let (y0, y1) = range(points.clone().map(|p| p.y));
    let (z0, z1) = range(points.map(|p| p.z));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(10)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(plot_err)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.35;
        p.yaw = 0.65;
        p.scale = scale;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.08))
        .max_light_lines(3)
        .draw()
        .map_err(plot_err)?;
    Ok(chart)
}

/// The 3D agent paths of one run.
pub fn draw_trajectories(area: &Area<'_>, title: &str, run: &RunData) -> Result<()> {
    let stride = run.paths.len().div_ceil(MAX_AGENTS_DRAWN).max(1);
    let drawn: Vec<(&u32, &Vec<(f64, DVec3)>)> = run.paths.iter().step_by(stride).collect();
    let caption = if stride > 1 {
        format!("{title} ({} of {} agents)", drawn.len(), run.paths.len())
    } else {
        title.to_string()
    };
    let all = drawn.iter().flat_map(|(_, p)| p.iter().map(|(_, x)| *x));
    let mut chart = chart_3d(area, &caption, all, 0.85)?;
    for (i, (_, path)) in drawn.iter().enumerate() {
        let color = palette(i);
        let pts: Vec<(f64, f64, f64)> = thin(path).iter().map(|(_, p)| (p.x, p.z, p.y)).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(1)))
            .map_err(plot_err)?;
        if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
            chart
                .draw_series(std::iter::once(Circle::new(*first, 3, color.filled())))
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    *last,
                    5,
                    color.filled(),
                )))
                .map_err(plot_err)?;
        }
    }
    for (_, _, p) in &run.deaths {
        chart
            .draw_series(std::iter::once(Cross::new(
                (p.x, p.z, p.y),
                6,
                BLACK.stroke_width(2),
            )))
            .map_err(plot_err)?;
    }
    Ok(())
}

/// Alignment gamma(t) of several runs.
pub fn draw_gamma(area: &Area<'_>, title: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let t1 = runs
        .iter()
        .flat_map(|(_, r)| r.metrics.last())
        .map(|m| m.t)
        .fold(1.0, f64::max);
    let lo = runs
        .iter()
        .flat_map(|(_, r)| r.metrics.iter().map(|m| m.gamma))
        .filter(|g| g.is_finite())
        .fold(0.0, f64::min);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..t1, (lo - 0.05).max(-1.05)..1.05)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("gamma")
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    for (i, (label, r)) in runs.iter().enumerate() {
        let color = palette(i);
        let pts: Vec<(f64, f64)> = thin(&r.metrics)
            .iter()
            .filter(|m| m.gamma.is_finite())
            .map(|m| (m.t, m.gamma))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(plot_err)?
            .label(*label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// Min, mean and max inter-agent distance of several runs.
pub fn draw_distances(area: &Area<'_>, title: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let t1 = runs
        .iter()
        .flat_map(|(_, r)| r.metrics.last())
        .map(|m| m.t)
        .fold(1.0, f64::max);
    let (_, hi) = range(
        runs.iter()
            .flat_map(|(_, r)| r.metrics.iter().map(|m| m.dmax)),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..t1, 0.0..hi.max(1.0))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("distance (m)")
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    for (i, (label, r)) in runs.iter().enumerate() {
        let color = palette(i);
        let rows = thin(&r.metrics);
        for (f, width) in [(0usize, 1u32), (1, 2), (2, 1)] {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .map(|m| (m.t, [m.dmin, m.dmean, m.dmax][f]))
                .filter(|(_, d)| d.is_finite())
                .collect();
            let style = if f == 1 {
                color.stroke_width(width)
            } else {
                color.mix(0.6).stroke_width(width)
            };
            let s = chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(plot_err)?;
            if f == 1 {
                s.label(format!("{label} (min/mean/max)"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                    });
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// The flock centroid paths of several runs, with S.
pub fn draw_centroids(area: &Area<'_>, title: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let all = runs
        .iter()
        .flat_map(|(_, r)| r.metrics.iter().map(|m| m.centroid()));
    let mut chart = chart_3d(area, title, all.filter(|c| c.is_finite()), 0.8)?;
    for (i, (label, r)) in runs.iter().enumerate() {
        let color = palette(i);
        let pts: Vec<(f64, f64, f64)> = thin(&r.metrics)
            .iter()
            .filter(|m| m.centroid().is_finite())
            .map(|m| m.centroid())
            .map(|c| (c.x, c.z, c.y))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(plot_err)?
            .label(format!("{label}: S = {:.2} m", r.path_length))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        if let Some(first) = pts.first() {
            chart
                .draw_series(std::iter::once(Circle::new(*first, 3, color.filled())))
                .map_err(plot_err)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// The three panels of Fig. 3 for `runs`, in one row of `area`.
pub fn draw_metrics_row(area: &Area<'_>, prefix: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let panels = area.split_evenly((1, 3));
    draw_gamma(&panels[0], &format!("{prefix}(a) alignment gamma"), runs)?;
    draw_distances(
        &panels[1],
        &format!("{prefix}(b) inter-agent distance"),
        runs,
    )?;
    let s = match runs {
        [(_, r)] => format!("S = {:.2} m", r.path_length),
        _ => runs
            .iter()
            .map(|(l, r)| format!("{l} {:.2} m", r.path_length))
            .collect::<Vec<_>>()
            .join(", "),
    };
    draw_centroids(&panels[2], &format!("{prefix}(c) centroid path, {s}"), runs)?;
    Ok(())
}

/// `trajectories.svg` and `metrics.svg` of one run directory.
pub fn run_figures(dir: &Path) -> Result<Vec<PathBuf>> {
    let run = load(dir)?;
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
        draw_trajectories(&root, &title, &run)?;
        root.present().map_err(plot_err)?;
    }
    let metrics = dir.join("metrics.svg");
    {
        let root = SVGBackend::new(&metrics, (1500, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw_metrics_row(&root, "", &[(run.name.as_str(), &run)])?;
        root.present().map_err(plot_err)?;
    }
    Ok(vec![traj, metrics])
}

/// `latency.svg` from `latency/<stage>.hgrm`, if the run has latency data.
pub fn latency_figure(dir: &Path) -> Result<Option<PathBuf>> {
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
    if stages.is_empty() {
        return Ok(None);
    }
    let budget_us = read_summary(dir)
        .ok()
        .and_then(|s| s.process.map(|p| p.latency.budget_us))
        .unwrap_or(20_000.0);
    // x = log10(1 / (1 - percentile)): 0 → 0 %, 1 → 90 %, 2 → 99 %, 3 → 99.9 % ...
    let x_of = |q: f64| (1.0 / (1.0 - q.min(0.999_999))).log10();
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
    let root = SVGBackend::new(&path, (900, 560)).into_drawing_area();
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
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(plot_err)?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, budget_us), (x1, budget_us)],
            BLACK.stroke_width(3),
        ))
        .map_err(plot_err)?
        .label(format!("budget {} ms", budget_us / 1000.0))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(3)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    drop(chart);
    drop(root);
    Ok(Some(path))
}

/// Every figure of a run directory: what `swarmrt report` draws.
pub fn report(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = run_figures(dir)?;
    files.extend(latency_figure(dir)?);
    Ok(files)
}

/// The paper's Fig. 2 and Fig. 3 from the runs of its four configurations (nominal
/// reactive, nominal FDA, delay + noise reactive, delay + noise FDA), into `out`.
pub fn paper_figures(out: &Path, runs: &[RunData]) -> Result<Vec<PathBuf>> {
    if runs.len() != 4 {
        return Err(Error::Draw(format!(
            "paper figures need 4 runs, got {}",
            runs.len()
        )));
    }
    let traj = out.join("fig2-trajectories.svg");
    {
        let root = SVGBackend::new(&traj, (1400, 1250)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let cells = root.split_evenly((2, 2));
        let titles = [
            "nominal, reactive",
            "nominal, FDA",
            "delay + noise, reactive",
            "delay + noise, FDA",
        ];
        for ((cell, run), title) in cells.iter().zip(runs).zip(titles) {
            draw_trajectories(
                cell,
                &format!("{title} (S = {:.2} m)", run.path_length),
                run,
            )?;
        }
        root.present().map_err(plot_err)?;
    }
    let metrics = out.join("fig3-metrics.svg");
    {
        let root = SVGBackend::new(&metrics, (1500, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let rows = root.split_evenly((2, 1));
        draw_metrics_row(
            &rows[0],
            "nominal ",
            &[("reactive", &runs[0]), ("FDA", &runs[1])],
        )?;
        draw_metrics_row(
            &rows[1],
            "delay + noise ",
            &[("reactive", &runs[2]), ("FDA", &runs[3])],
        )?;
        root.present().map_err(plot_err)?;
    }
    Ok(vec![traj, metrics])
}
