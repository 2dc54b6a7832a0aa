//! `latency-time.svg`: a realtime run's latency over time, per interval of its `.hlog`
//! files (the step's and the agents' own response, max and p99, against the budget), and
//! below it the late states of each second by cause, from misses.csv. It shows
//! *when* the loop missed, which the percentile figure cannot.
//!
//! Each interval's value is drawn flat over the interval it covers (a staircase, not a
//! line through midpoints), so nothing seems to begin before it did; the injected
//! faults of events.jsonl are shaded over both charts, each named with its agent.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use swarmrt_record::event::{read_events, Event};
use swarmrt_record::hlog::{read_intervals, IntervalStats};
use swarmrt_record::misses::{read_misses, Cause, MissKind};
use swarmrt_record::read_summary;
use swarmrt_scenario::InputError;

use crate::latency::{budget_line, format_ms, FLOOR_US};
use crate::{labelled_line, legend, palette, plot_err, Result};

fn intervals(dir: &Path, stage: &str) -> Result<Vec<IntervalStats>> {
    let path = dir.join("latency").join(format!("{stage}.hlog"));
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_intervals(&path).map_err(|message| {
        InputError::Parse {
            file: path.display().to_string(),
            message,
        }
        .into()
    })
}

/// `latency-time.svg` of a realtime run directory (None: not a realtime run, or no
/// interval logs).
pub fn latency_time_figure(dir: &Path) -> Result<Option<PathBuf>> {
    let summary = read_summary(dir).ok();
    let Some(process) = summary.as_ref().and_then(|s| s.process.as_ref()) else {
        return Ok(None);
    };
    if process.mode != swarmrt_scenario::Mode::Realtime {
        return Ok(None);
    }
    let step = intervals(dir, "step")?;
    let response = intervals(dir, "response")?;
    if step.is_empty() {
        return Ok(None);
    }
    let misses_path = dir.join("misses.csv");
    let misses = if misses_path.exists() {
        read_misses(&misses_path).map_err(|message| InputError::Parse {
            file: misses_path.display().to_string(),
            message,
        })?
    } else {
        Vec::new()
    };
    let budget_us = process.latency.budget_us;
    let t1 = step
        .iter()
        .map(|i| i.start_s + i.length_s)
        .fold(1.0, f64::max);
    let faults = fault_windows(dir, summary.as_ref().map_or(0.02, |s| s.dt), t1)?;
    let path = dir.join("latency-time.svg");
    {
        let root = SVGBackend::new(&path, (960, 640)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (top, bottom) = root.split_vertically(400);
        let title = format!(
            "run `{}`, N = {}: latency over time, per {} s interval",
            process.run,
            summary.as_ref().map_or(0, |s| s.agents),
            step.first().map_or(1.0, |i| i.length_s).round()
        );
        draw_latency(&top, &title, &step, &response, &faults, t1, budget_us)?;
        draw_causes(
            &bottom,
            &misses,
            &faults,
            t1,
            process.latency.deadline_misses,
        )?;
        root.present().map_err(plot_err)?;
    }
    Ok(Some(path))
}

/// The top chart: the step's and the agents' own response, max and p99 per interval,
/// each flat over its interval, the budget, and the faults shaded.
fn draw_latency(
    top: &crate::Area<'_>,
    title: &str,
    step: &[IntervalStats],
    response: &[IntervalStats],
    faults: &[Fault],
    t1: f64,
    budget_us: f64,
) -> Result<()> {
    let us = |ns: u64| (ns as f64 / 1e3).max(FLOOR_US);
    let hi = step
        .iter()
        .chain(response)
        .map(|i| us(i.max_ns))
        .fold(budget_us, f64::max);
    let lo = step
        .iter()
        .chain(response)
        .map(|i| us(i.p99_ns))
        .fold(budget_us, f64::min);
    let mut chart = ChartBuilder::on(top)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .margin_right(45)
        .x_label_area_size(35)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..t1, ((lo / 3.0).max(FLOOR_US)..hi * 20.0).log_scale())
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time since the first tick (s)")
        .y_desc("latency (ms)")
        .y_label_formatter(&|y| format_ms(*y / 1000.0))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    let (y0, y1) = ((lo / 3.0).max(FLOOR_US), hi * 20.0);
    shade(&mut chart, faults, y0, y1, true)?;
    // Max solid, p99 dashed in the same colour: with 50 steps an interval, the two
    // are often one line.
    let series = [
        ("step max", step, true, 3),
        ("step p99 (dashed)", step, false, 3),
        ("response max, the agents' own", response, true, 0),
        ("response p99 (dashed)", response, false, 0),
    ];
    for (label, ivs, max, colour) in series {
        let pts: Vec<(f64, f64)> = ivs
            .iter()
            .flat_map(|i| {
                let v = us(if max { i.max_ns } else { i.p99_ns });
                [(i.start_s, v), (i.start_s + i.length_s, v)]
            })
            .collect();
        let c = palette(colour);
        if max {
            labelled_line(&mut chart, pts, c, label)?;
        } else {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, c.stroke_width(2)))
                .map_err(plot_err)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 7, y)], c.stroke_width(2))
                });
        }
    }
    budget_line(&mut chart, t1, budget_us)?;
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// The late states of each second, stacked by cause.
fn draw_causes(
    area: &crate::Area<'_>,
    misses: &[swarmrt_record::misses::MissRow],
    faults: &[Fault],
    t1: f64,
    total: u64,
) -> Result<()> {
    // Per second of the run, per cause. A row's t is its step's sim time, which a
    // realtime run keeps in step with the wall time since the first tick.
    let mut bins: BTreeMap<u64, BTreeMap<Cause, u64>> = BTreeMap::new();
    for m in misses.iter().filter(|m| m.kind == MissKind::State) {
        *bins
            .entry(m.t.floor() as u64)
            .or_default()
            .entry(m.cause)
            .or_insert(0) += 1;
    }
    let top = bins
        .values()
        .map(|b| b.values().sum::<u64>())
        .max()
        .unwrap_or(0)
        .max(1);
    // Whole counts on the axis: room above the tallest bar for the legend.
    let y1 = ((top as f64 * 1.6).ceil() as usize).max(2);
    let caption = if total == 0 {
        "late states per second by cause: none".to_string()
    } else {
        format!("late states per second by cause ({total} in all)")
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(15)
        .margin_right(45)
        .x_label_area_size(35)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..t1, 0.0..y1 as f64)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time since the first tick (s)")
        .y_desc("late states")
        .y_labels((y1 + 1).min(9))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(plot_err)?;
    shade(&mut chart, faults, 0.0, y1 as f64, false)?;
    for (ci, cause) in Cause::ALL.iter().enumerate() {
        let bars: Vec<Rectangle<(f64, f64)>> = bins
            .iter()
            .filter_map(|(&sec, by)| {
                let below: u64 = Cause::ALL[..ci].iter().filter_map(|c| by.get(c)).sum();
                let n = *by.get(cause)?;
                let x = sec as f64;
                Some(Rectangle::new(
                    [(x + 0.1, below as f64), (x + 0.9, (below + n) as f64)],
                    palette(ci).filled(),
                ))
            })
            .collect();
        if bars.is_empty() {
            continue;
        }
        let colour = palette(ci);
        chart
            .draw_series(bars)
            .map_err(plot_err)?
            .label(cause.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
    }
    if !bins.is_empty() {
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// One injected fault, over [from_s, to_s] of sim time (a kill: from_s = to_s).
#[derive(Debug, PartialEq)]
struct Fault {
    from_s: f64,
    to_s: f64,
    label: String,
}

/// The injected faults of events.jsonl: slow windows, freezes and kills.
fn fault_windows(dir: &Path, dt: f64, t1: f64) -> Result<Vec<Fault>> {
    let events = read_events(&dir.join("events.jsonl"))?;
    let mut out = Vec::new();
    for r in &events {
        let t = r.t.unwrap_or(0.0);
        let (to_s, label) = match &r.event {
            Event::Slow {
                agent,
                steps,
                extra_ms,
                ..
            } => (
                t + *steps as f64 * dt,
                format!("agent {agent} slow +{extra_ms} ms"),
            ),
            Event::Freeze {
                agent, duration_ms, ..
            } => (t + duration_ms / 1000.0, format!("agent {agent} frozen")),
            Event::Kill { agent, .. } => (t, format!("agent {agent} killed")),
            _ => continue,
        };
        out.push(Fault {
            from_s: t,
            to_s: to_s.min(t1),
            label,
        });
    }
    Ok(out)
}

/// Shades each fault's window over a chart (a kill is a line); `named`: with its label.
fn shade<CT>(
    chart: &mut ChartContext<'_, SVGBackend<'_>, CT>,
    faults: &[Fault],
    y0: f64,
    y1: f64,
    named: bool,
) -> Result<()>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let grey = RGBColor(120, 120, 120);
    for (k, f) in faults.iter().enumerate() {
        if f.to_s > f.from_s {
            chart
                .draw_series([Rectangle::new(
                    [(f.from_s, y0), (f.to_s, y1)],
                    grey.mix(0.12).filled(),
                )])
                .map_err(plot_err)?;
        } else {
            chart
                .draw_series([PathElement::new(
                    vec![(f.from_s, y0), (f.from_s, y1)],
                    grey.stroke_width(2),
                )])
                .map_err(plot_err)?;
        }
        if named {
            // At the foot of the chart, clear of the legend; labels of overlapping
            // windows step up, so that none covers another.
            let style = ("sans-serif", 13).into_font().color(&grey);
            let offset = (4, -18 - 16 * (k as i32 % 3));
            chart
                .draw_series([
                    EmptyElement::at((f.from_s, y0)) + Text::new(f.label.clone(), offset, style)
                ])
                .map_err(plot_err)?;
        }
    }
    Ok(())
}
