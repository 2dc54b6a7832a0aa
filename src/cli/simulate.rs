//! `swarmrt simulate`: the whole swarm in this one process, the reference engine.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use swarmrt_agents::ControllerFactory;
use swarmrt_runtime::engine::{simulate, simulate_plotted};

use crate::args::ScenarioArgs;
use crate::output::{draw_of, print_summary};

#[derive(Args)]
pub(super) struct SimulateArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    sets: crate::args::sets::SetArgs,
    /// Do not draw the figures at the end.
    #[arg(long)]
    no_plots: bool,
    /// Write the run's page (view.html) at the end, as `swarmrt view` does.
    #[arg(long)]
    view: bool,
    /// Threads for one step (results do not depend on it; default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: Option<u16>,
}

pub(super) fn simulate_cmd(args: SimulateArgs, controller: &ControllerFactory) -> Result<ExitCode> {
    let (scenario, dir) = args.scenario.resolve()?;
    let scenario = args.sets.apply(scenario, controller)?;
    let started = Instant::now();
    let threads = args.threads.map(usize::from);
    if args.no_plots {
        let mut summary = simulate(&scenario, &dir, controller, threads)?;
        let wall = started.elapsed().as_secs_f64();
        crate::margin::annotate(&mut summary, &dir, &scenario, controller)?;
        print_summary(&summary, &dir, wall);
    } else {
        let (mut summary, plotted) = simulate_plotted(&scenario, &dir, controller, threads)?;
        let wall = started.elapsed().as_secs_f64();
        crate::margin::annotate(&mut summary, &dir, &scenario, controller)?;
        print_summary(&summary, &dir, wall);
        draw_of(&dir, &swarmrt_figures::RunData::new(&summary, plotted))?;
    }
    if args.view {
        super::view::write_view(&dir)?;
    }
    Ok(ExitCode::SUCCESS)
}
