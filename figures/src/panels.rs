//! The panels: 3D trajectories, alignment, distances and centroid paths, each drawn
//! into a given area for one run or several.

use plotters::coord::ranged3d::Cartesian3d;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use swarmrt_agents::DVec3;
use swarmrt_record::schema::MetricsRow;

use crate::{labelled_line, legend, plot_err, Area, Result, RunData};

/// At most this many agents are drawn in a trajectory plot.
const MAX_AGENTS_DRAWN: usize = 100;
/// At most this many points per line.
const MAX_POINTS: usize = 400;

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
    // Enough decimals that five ticks over the axis' span differ (a short path spans
    // centimetres).
    let digits = |span: f64| ((-(span / 5.0).log10()).ceil().clamp(1.0, 4.0)) as usize;
    let (xd, yd, zd) = (digits(x1 - x0), digits(y1 - y0), digits(z1 - z0));
    let x_ticks = move |v: &f64| format!("{v:.xd$}");
    let z_ticks = move |v: &f64| format!("{v:.zd$}");
    // The y axis (plotters' third) ends at the corner where the x axis ends: its last
    // tick would print over x's.
    let y_ticks = move |v: &f64| {
        if (y1 - v).abs() < 0.05 * (y1 - y0) {
            String::new()
        } else {
            format!("{v:.yd$}")
        }
    };
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.08))
        .max_light_lines(3)
        .x_labels(5)
        .y_labels(5)
        .z_labels(5)
        .x_formatter(&x_ticks)
        .y_formatter(&z_ticks)
        .z_formatter(&y_ticks)
        .draw()
        .map_err(plot_err)?;
    // plotters' 3D axes take no titles: name them at the edges that carry their ticks
    // (fixed by the projection above: x along the front left, y along the front right,
    // z up the left), just outside the tick labels.
    let style = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK);
    let (dx, dy, dz) = (x1 - x0, y1 - y0, z1 - z0);
    let titles = [
        ("x (m)", ((x0 + x1) / 2.0, z0, y1 + 0.22 * dy)),
        ("y (m)", (x1 + 0.22 * dx, z0, (y0 + y1) / 2.0)),
        ("z (m)", (x0, z1 + 0.08 * dz, y1)),
    ];
    for (text, at) in titles {
        chart
            .draw_series(std::iter::once(Text::new(text, at, style.clone())))
            .map_err(plot_err)?;
    }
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
        let at = |p: &DVec3| (p.x, p.z, p.y);
        // A gap in an agent's rows stays a gap.
        for piece in crate::data::segments(path, run.dt) {
            let pts = thin(piece).into_iter().map(|(_, p)| at(&p));
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(1)))
                .map_err(plot_err)?;
        }
        let first = path.first().map(|(_, p)| at(p));
        let last = path.last().map(|(_, p)| at(p));
        if let (Some(first), Some(last)) = (first, last) {
            chart
                .draw_series(std::iter::once(Circle::new(first, 3, color.filled())))
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    last,
                    5,
                    color.filled(),
                )))
                .map_err(plot_err)?;
        }
    }
    // A death in its agent's colour, named, so several deaths read apart.
    let colour_of: std::collections::BTreeMap<u32, RGBColor> = drawn
        .iter()
        .enumerate()
        .map(|(i, (id, _))| (**id, palette(i)))
        .collect();
    for (id, t, p) in &run.deaths {
        let color = colour_of.get(id).copied().unwrap_or(BLACK);
        let at = (p.x, p.z, p.y);
        chart
            .draw_series(std::iter::once(Cross::new(at, 7, color.stroke_width(3))))
            .map_err(plot_err)?;
        let label = format!("agent {id} died, t = {t} s");
        let style = TextStyle::from(("sans-serif", 13).into_font()).color(&color);
        let tag = EmptyElement::at(at) + Text::new(label, (9, -14), style);
        chart.draw_series(std::iter::once(tag)).map_err(plot_err)?;
    }
    Ok(())
}

/// The latest time any of `runs` reached (at least 1 s, for an axis).
fn end_time(runs: &[(&str, &RunData)]) -> f64 {
    runs.iter()
        .flat_map(|(_, r)| r.metrics.last())
        .map(|m| m.t)
        .fold(1.0, f64::max)
}

/// Alignment gamma(t) of several runs.
pub fn draw_gamma(area: &Area<'_>, title: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let t1 = end_time(runs);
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
        labelled_line(&mut chart, pts, color, label)?;
    }
    mark_deaths(&mut chart, runs, (lo - 0.05).max(-1.05), 1.05)?;
    legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    Ok(())
}

/// A dashed line at each death's time, in its run's colour, labelled with the agent.
fn mark_deaths(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    runs: &[(&str, &RunData)],
    y0: f64,
    y1: f64,
) -> Result<()> {
    let mut labelled = false;
    for (i, (_, r)) in runs.iter().enumerate() {
        let color = palette(i);
        for (id, t, _) in &r.deaths {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(*t, y0), (*t, y1)],
                    6,
                    4,
                    color.mix(0.7).stroke_width(1),
                ))
                .map_err(plot_err)?;
            let label = Text::new(
                format!("✕ {id}"),
                (*t, y1 - (y1 - y0) * 0.02),
                ("sans-serif", 12).into_font().color(&color),
            );
            let drawn = chart
                .draw_series(std::iter::once(label))
                .map_err(plot_err)?;
            if !labelled {
                labelled = true;
                drawn.label("died").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.mix(0.7).stroke_width(1))
                });
            }
        }
    }
    Ok(())
}

/// Min, mean and max inter-agent distance of several runs.
pub fn draw_distances(area: &Area<'_>, title: &str, runs: &[(&str, &RunData)]) -> Result<()> {
    let t1 = end_time(runs);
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
    mark_deaths(&mut chart, runs, 0.0, hi.max(1.0))?;
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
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
        let at = |m: &MetricsRow| {
            let c = m.centroid();
            (c.x, c.z, c.y)
        };
        // The centroid of the rows jumps where their agents change: a new line there.
        let mut pieces: Vec<Vec<MetricsRow>> = vec![Vec::new()];
        for m in r.metrics.iter().filter(|m| m.centroid().is_finite()) {
            if r.changes.contains(&m.t) {
                pieces.push(Vec::new());
            }
            pieces.last_mut().into_iter().for_each(|p| p.push(*m));
        }
        for (k, piece) in pieces.iter().filter(|p| !p.is_empty()).enumerate() {
            let pts: Vec<(f64, f64, f64)> = thin(piece).iter().map(at).collect();
            let drawn = chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(plot_err)?;
            if k == 0 {
                drawn
                    .label(format!("{label}: S = {:.2} m", r.path_length))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                    });
            }
        }
        let first = r.metrics.iter().find(|m| m.centroid().is_finite()).map(at);
        if let Some(first) = first.as_ref() {
            chart
                .draw_series(std::iter::once(Circle::new(*first, 3, color.filled())))
                .map_err(plot_err)?;
        }
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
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
    // Several runs' S are in the legend: the title stays short enough for its panel.
    let title = match runs {
        [(_, r)] => format!("{prefix}(c) centroid path, S = {:.2} m", r.path_length),
        _ => format!("{prefix}(c) centroid path"),
    };
    draw_centroids(&panels[2], &title, runs)?;
    Ok(())
}
