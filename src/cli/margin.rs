//! `swarmrt margin`: the predicted critical delay of a scenario's law.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use swarmrt_agents::ControllerFactory;

use crate::args::{positive_seconds_arg, ModelArgs};
use crate::margin::{check_range, from_file, input, predict, predict_steady, Prediction, Source};

#[derive(Args)]
pub(super) struct MarginArgs {
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    sets: crate::args::sets::SetArgs,
    /// Linearise at this state (an initial-state CSV: `id,px,py,pz,vx,vy,vz`) instead of
    /// the end of the nominal run.
    #[arg(long, value_name = "FILE")]
    equilibrium: Option<PathBuf>,
    /// Linearise at the steady state the run reaches with this delay (and no noise)
    /// instead of without delay: under `own_state = "current"` the delayed samples sit
    /// tau·v behind the moving flock, which moves its steady state.
    #[arg(long, value_name = "TAU", value_parser = crate::args::seconds_arg, conflicts_with = "equilibrium")]
    at_delay: Option<f64>,
    /// Search common delays up to this long (s).
    #[arg(long, default_value = "10", value_parser = positive_seconds_arg)]
    max_delay: f64,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

pub(super) fn margin_cmd(args: MarginArgs, law: &ControllerFactory) -> Result<ExitCode> {
    let scenario = args.sets.apply(args.model.resolve()?, law)?;
    let prediction = match &args.equilibrium {
        Some(path) => {
            check_range(&scenario, args.max_delay)?;
            let eq = from_file(&scenario, law, path)?;
            predict(&scenario, law, &eq, args.max_delay).map_err(input)?
        }
        None => predict_steady(&scenario, law, args.at_delay.unwrap_or(0.0), args.max_delay)?,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&prediction)?);
    } else {
        let tau = scenario
            .agent_params()
            .iter()
            .map(|p| p.tau)
            .fold(0.0, f64::max);
        print!("{}", report(&prediction, tau));
    }
    Ok(ExitCode::SUCCESS)
}

/// The printed report.
pub fn report(p: &Prediction, tau: f64) -> String {
    let mut out = String::new();
    let line = |out: &mut String, s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(
        &mut out,
        format!(
            "margin of {} ({}), {} agents, dt = {} s, reading neighbors = {}, own_state = {}",
            p.scenario,
            p.controller,
            p.agents,
            p.dt,
            word(&p.reading.neighbors),
            word(&p.reading.own_state)
        ),
    );
    let at = match &p.equilibrium {
        Source::Nominal { t, tau } if *tau == 0.0 => {
            format!("the nominal run's end (no delay, noise or faults) at t = {t:.2} s")
        }
        Source::Nominal { t, tau } => {
            format!("the end of the run with tau = {tau} s (no noise or faults) at t = {t:.2} s")
        }
        Source::File { path } => path.clone(),
    };
    line(
        &mut out,
        format!(
            "  equilibrium   {at}: gamma {:.4}, mean speed {:.3} m/s, largest control {:.1e} m/s²",
            p.gamma, p.speed, p.largest_control
        ),
    );
    line(
        &mut out,
        format!(
            "  linearised    {} calls of the law's control (central differences; the one-sided slopes agree within {:.1e})",
            p.evaluations, p.roughness
        ),
    );
    line(
        &mut out,
        format!(
            "  searched      delays up to {} s: roots on |z| = 1 at {} frequencies, {} eigenvalue problems; without delay the slowest mode has |z| = {:.6}",
            p.max_delay,
            p.margin.crossings.len(),
            p.margin.solves,
            p.margin.radius_without_delay
        ),
    );
    match &p.margin.critical {
        Some(c) => critical(&mut out, p, c, tau),
        None => line(
            &mut out,
            format!(
                "  tau_c         none up to {} s: no root reaches the unit circle, the linearised flock is stable at every delay searched",
                p.max_delay
            ),
        ),
    }
    out
}

/// The report's lines of the first crossing: τ_c, the run's ratio, the mode.
fn critical(out: &mut String, p: &Prediction, c: &swarmrt_margin::Crossing, tau: f64) {
    let steps = c.delay_steps;
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(format!(
        "  tau_c         {:.4} s ({steps:.2} steps): the linearised flock is unstable from tau = {:.2} s ({} steps) on",
        steps * p.dt,
        steps.ceil() * p.dt,
        steps.ceil()
    ));
    if tau > 0.0 {
        line(format!(
            "  the scenario's tau = {tau} s is {:.2} tau_c",
            tau / (steps * p.dt)
        ));
    }
    let hz = c.omega / (std::f64::consts::TAU * p.dt);
    let mut top: Vec<(usize, f64)> = c.amplitude.iter().copied().enumerate().collect();
    top.sort_by(|a, b| b.1.total_cmp(&a.1));
    let moving = c.amplitude.iter().filter(|a| **a >= 0.5).count();
    let names: Vec<String> = top
        .iter()
        .take(5)
        .map(|(i, a)| format!("{i} ({a:.2})"))
        .collect();
    line(format!(
        "  mode at tau_c {hz:.3} Hz (period {:.2} s); {moving} of {} agents move at least half as much as the most: {}",
        1.0 / hz,
        c.amplitude.len(),
        names.join(", ")
    ));
}

fn word<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
