//! The figures of a parameter sweep: heatmaps of a metric over two axes (one panel per
//! value of a third), and lines with IQR bands over one axis.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::{labelled_line, legend, palette, plot_err, Result};

/// One heatmap panel: `z[iy][ix]` is the cell at `x[ix]`, `y[iy]`; NaN has no value.
#[derive(Clone, Debug)]
pub struct Grid {
    pub title: String,
    pub x_label: String,
    pub x: Vec<String>,
    pub y_label: String,
    pub y: Vec<String>,
    pub z: Vec<Vec<f64>>,
    /// A predicted line across the map: for each row (y), the x where it crosses, in
    /// cells (cell i spans i..i + 1; NaN: none in that row). Empty: no line.
    pub line: Vec<f64>,
    /// What the line is, for its label.
    pub line_label: String,
}

/// One line over the axis values, with its interquartile band.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub median: Vec<f64>,
    pub q1: Vec<f64>,
    pub q3: Vec<f64>,
    /// A predicted x for this series, drawn as a vertical line in its colour.
    pub predicted: Option<f64>,
}

/// The colour of `z` in `[lo, hi]`: viridis, or blue–white–red around 0 when diverging.
fn colour(z: f64, lo: f64, hi: f64, diverging: bool) -> RGBColor {
    if !z.is_finite() {
        return RGBColor(200, 200, 200);
    }
    if diverging {
        let map = DerivedColorMap::new(&[RGBColor(33, 102, 172), WHITE, RGBColor(178, 24, 43)]);
        return map.get_color_normalized(z, lo, hi);
    }
    ViridisRGB.get_color_normalized(z, lo, hi.max(lo + 1e-12))
}

/// The colour range shared by every panel (symmetric around 0 when diverging).
fn z_range(grids: &[Grid], diverging: bool) -> (f64, f64) {
    let finite = grids
        .iter()
        .flat_map(|g| g.z.iter().flatten())
        .copied()
        .filter(|z| z.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
        (a.min(z), b.max(z))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if diverging {
        let m = lo.abs().max(hi.abs()).max(1e-12);
        return (-m, m);
    }
    (lo, hi)
}

/// A value as written in a cell: three significant digits, `—` for none.
fn cell_text(z: f64) -> String {
    match z {
        z if z.is_infinite() => "never".into(),
        z if z.is_nan() => "—".into(),
        z if z.abs() >= 100.0 => format!("{z:.0}"),
        z if z.abs() >= 10.0 => format!("{z:.1}"),
        z => format!("{z:.2}"),
    }
}

/// `path`: one heatmap per grid side by side, sharing a colour bar labelled `metric`.
pub fn heatmaps(
    path: &Path,
    title: &str,
    metric: &str,
    grids: &[Grid],
    diverging: bool,
) -> Result<()> {
    let panel_w = 560u32;
    let width = 40 + panel_w * grids.len() as u32 + 130;
    let root = SVGBackend::new(path, (width, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(plot_err)?;
    let (panels, bar) = root.split_horizontally(width - 130);
    let (lo, hi) = z_range(grids, diverging);
    let areas = panels.split_evenly((1, grids.len().max(1)));
    for (area, g) in areas.iter().zip(grids) {
        heatmap(area, g, (lo, hi), diverging)?;
    }
    colour_bar(&bar, metric, (lo, hi), diverging)?;
    root.present().map_err(plot_err)
}

fn heatmap(area: &crate::Area<'_>, g: &Grid, (lo, hi): (f64, f64), diverging: bool) -> Result<()> {
    let (nx, ny) = (g.x.len() as i32, g.y.len() as i32);
    let mut chart = ChartBuilder::on(area)
        .caption(&g.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(plot_err)?;
    let label = |labels: &[String], v: &SegmentValue<i32>| match v {
        SegmentValue::CenterOf(i) => labels.get(*i as usize).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&g.x_label)
        .y_desc(&g.y_label)
        .x_labels(g.x.len())
        .y_labels(g.y.len())
        .x_label_formatter(&|v| label(&g.x, v))
        .y_label_formatter(&|v| label(&g.y, v))
        .draw()
        .map_err(plot_err)?;
    let show_text = g.x.len() * g.y.len() <= 160;
    for (iy, row) in g.z.iter().enumerate() {
        for (ix, &z) in row.iter().enumerate() {
            let (x, y) = (ix as i32, iy as i32);
            let c = colour(z, lo, hi, diverging);
            let corners = [
                (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
            ];
            chart
                .draw_series(std::iter::once(Rectangle::new(corners, c.filled())))
                .map_err(plot_err)?;
            if show_text {
                let dark = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64 > 140.0;
                let ink = if dark { BLACK } else { WHITE };
                let style = ("sans-serif", 11)
                    .into_font()
                    .color(&ink)
                    .pos(Pos::new(HPos::Center, VPos::Center));
                let at = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
                chart
                    .draw_series(std::iter::once(Text::new(cell_text(z), at, style)))
                    .map_err(plot_err)?;
            }
        }
    }
    predicted_line(&chart.plotting_area().strip_coord_spec(), g, (nx, ny))
}

/// [`Grid::line`] over the map's plotting area, in pixels: a white line with a black
/// edge, which shows over any colour, and its label at the top.
fn predicted_line(area: &crate::Area<'_>, g: &Grid, (nx, ny): (i32, i32)) -> Result<()> {
    let (w, h) = area.dim_in_pixel();
    let at = |x: f64, y: f64| {
        (
            (x / nx as f64 * w as f64).round() as i32,
            (h as f64 - y / ny as f64 * h as f64).round() as i32,
        )
    };
    let mut runs: Vec<Vec<(i32, i32)>> = vec![Vec::new()];
    for (row, &x) in g.line.iter().enumerate() {
        if x.is_finite() && (0.0..=nx as f64).contains(&x) {
            let last = runs.last_mut().expect("one run");
            last.push(at(x, row as f64));
            last.push(at(x, row as f64 + 1.0));
        } else if !runs.last().is_some_and(|r| r.is_empty()) {
            runs.push(Vec::new());
        }
    }
    let mut top: Option<(i32, i32)> = None;
    for run in runs.iter().filter(|r| !r.is_empty()) {
        area.draw(&PathElement::new(run.clone(), BLACK.stroke_width(5)))
            .map_err(plot_err)?;
        area.draw(&PathElement::new(run.clone(), WHITE.stroke_width(2)))
            .map_err(plot_err)?;
        let high = run.iter().min_by_key(|p| p.1).copied();
        top = top.or(high);
    }
    if let Some((x, y)) = top {
        let style = ("sans-serif", 13)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        let text = format!(" {}", g.line_label);
        area.draw(&Text::new(
            text.clone(),
            (x + 4, y + 5),
            style.color(&WHITE),
        ))
        .map_err(plot_err)?;
        area.draw(&Text::new(text, (x + 3, y + 4), style))
            .map_err(plot_err)?;
    }
    Ok(())
}

fn colour_bar(
    area: &crate::Area<'_>,
    metric: &str,
    (lo, hi): (f64, f64),
    diverging: bool,
) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(62)
        .margin_right(10)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, lo..hi.max(lo + 1e-12))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(metric)
        .axis_desc_style(("sans-serif", 15))
        .label_style(("sans-serif", 13))
        .y_labels(8)
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()
        .map_err(plot_err)?;
    let steps = 100;
    let dz = (hi - lo) / steps as f64;
    chart
        .draw_series((0..steps).map(|k| {
            let z = lo + dz * k as f64;
            let top = (z + 1.6 * dz).min(hi);
            Rectangle::new(
                [(0.0, z), (1.0, top)],
                colour(z + dz / 2.0, lo, hi, diverging).filled(),
            )
        }))
        .map_err(plot_err)?;
    Ok(())
}

/// `path`: each series' median over the axis values `x`, with its IQR band.
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x: &[String],
    series: &[Series],
) -> Result<()> {
    let numeric: Option<Vec<f64>> = x.iter().map(|v| v.parse::<f64>().ok()).collect();
    let xs: Vec<f64> = numeric
        .clone()
        .unwrap_or_else(|| (0..x.len()).map(|i| i as f64).collect());
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let (y0, y1) = y_range(series);
    let pad = (y1 - y0) * 0.08;
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let xpad = ((x1 - x0) * 0.03).max(1e-9);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((x0 - xpad)..(x1 + xpad), (y0 - pad)..(y1 + pad))
        .map_err(plot_err)?;
    let labels = x.to_vec();
    let is_numeric = numeric.is_some();
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_labels(if is_numeric { 10 } else { x.len() })
        .x_label_formatter(&|v| {
            if is_numeric {
                // Ten decimals at most: 0.1 + 0.2 is labelled 0.3.
                let t = format!("{v:.10}");
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                labels
                    .get(v.round().max(0.0) as usize)
                    .cloned()
                    .unwrap_or_default()
            }
        })
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    for (i, s) in series.iter().enumerate() {
        median_and_band(&mut chart, &xs, s, palette(i))?;
        if let Some(x) = s.predicted.filter(|x| (x0 - xpad..=x1 + xpad).contains(x)) {
            let (a, b) = (y0 - pad, y1 + pad);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, a), (x, b)],
                    palette(i).mix(0.8).stroke_width(2),
                )))
                .map_err(plot_err)?;
        }
    }
    let points: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| xs.iter().copied().zip(s.median.iter().copied()))
        .filter(|(_, y)| y.is_finite())
        .map(|(x, y)| ((x - x0) / (x1 - x0).max(1e-12), (y - y0) / (y1 - y0)))
        .collect();
    legend(&mut chart, emptiest_corner(&points))?;
    root.present().map_err(plot_err)
}

/// The y range of every finite median and quartile of `series` (0..1 if none).
fn y_range(series: &[Series]) -> (f64, f64) {
    let ys = series
        .iter()
        .flat_map(|s| s.q1.iter().chain(&s.q3).chain(&s.median))
        .copied()
        .filter(|v| v.is_finite());
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if y0.is_finite() {
        (y0, y1.max(y0 + 1e-9))
    } else {
        (0.0, 1.0)
    }
}

/// One series of [`lines`]: its IQR band, and its medians as points on a line.
fn median_and_band<CT>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, CT>,
    xs: &[f64],
    s: &Series,
    color: RGBColor,
) -> Result<()>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let ok = |k: usize| s.q1[k].is_finite() && s.q3[k].is_finite();
    let mut band: Vec<(f64, f64)> = (0..xs.len())
        .filter(|&k| ok(k))
        .map(|k| (xs[k], s.q1[k]))
        .collect();
    band.extend(
        (0..xs.len())
            .rev()
            .filter(|&k| ok(k))
            .map(|k| (xs[k], s.q3[k])),
    );
    chart
        .draw_series(std::iter::once(Polygon::new(
            band,
            color.mix(0.18).filled(),
        )))
        .map_err(plot_err)?;
    let pts: Vec<(f64, f64)> = (0..xs.len())
        .filter(|&k| s.median[k].is_finite())
        .map(|k| (xs[k], s.median[k]))
        .collect();
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
        .map_err(plot_err)?;
    labelled_line(
        chart,
        pts,
        color,
        &format!("{} (median, IQR band)", s.label),
    )
}

/// The corner of the plot with the fewest points (in unit coordinates), for the legend.
fn emptiest_corner(points: &[(f64, f64)]) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::LowerRight, 0.5, 0.0),
        (SeriesLabelPosition::UpperRight, 0.5, 0.6),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
        (SeriesLabelPosition::UpperLeft, 0.0, 0.6),
    ];
    let crowd = |&(_, x, y): &(SeriesLabelPosition, f64, f64)| {
        points
            .iter()
            .filter(|(px, py)| *px >= x && *px <= x + 0.5 && *py >= y - 0.05 && *py <= y + 0.45)
            .count()
    };
    corners
        .iter()
        .min_by_key(|c| crowd(c))
        .map_or(SeriesLabelPosition::LowerRight, |c| c.0.clone())
}
