//! Plugging your own controller into swarmrt.
//!
//! A controller is anything that implements [`Controller`]: perception in, acceleration
//! out, as a pure function. This binary runs one (pure cohesion towards the perceived
//! neighbours) in one process (`simulate`) or as one process per agent (`run`): for
//! `run`, it embeds the `clock` and `agent` subcommands that the supervisor spawns, so
//! every agent process runs *your* controller.
//!
//! ```sh
//! cargo run --release --example custom_controller -- simulate nominal-fda --out runs/cohesion
//! cargo run --release --example custom_controller -- run nominal-fda --out runs/cohesion-mp
//! ```

use std::sync::Arc;

use clap::{Parser, Subcommand};
use swarmrt::args::{AgentArgs, ClockArgs, ScenarioArgs};
use swarmrt_agents::{sat, AgentParams, Controller, DVec3, Perception};
use swarmrt_runtime::engine::simulate;
use swarmrt_runtime::supervisor::{self, Quiet, RunOptions};
use swarmrt_scenario::Mode;

/// Steer towards the perceived centroid of the neighbours within r, bounded by u_max.
struct Cohesion;

impl Controller for Cohesion {
    fn name(&self) -> &str {
        "cohesion"
    }

    fn control(&self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let near: Vec<DVec3> = view
            .others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .map(|o| o.p)
            .collect();
        if near.is_empty() {
            return DVec3::ZERO;
        }
        let centroid = near.iter().sum::<DVec3>() / near.len() as f64;
        sat(centroid - view.p, params.u_max)
    }
}

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole swarm in this process.
    Simulate(ScenarioArgs),
    /// One process per agent, in lockstep as fast as possible.
    Run(ScenarioArgs),
    #[command(hide = true)]
    Clock(ClockArgs),
    #[command(hide = true)]
    Agent(AgentArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Simulate(args) => {
            let (scenario, dir) = args.resolve()?;
            let s = simulate(&scenario, &dir, Arc::new(Cohesion), None)?;
            println!(
                "{} S = {:.3} m, sha256 {}",
                dir.display(),
                s.outcome.path_length,
                s.trajectory_sha256
            );
        }
        Command::Run(args) => {
            let (scenario, dir) = args.resolve()?;
            let exe = std::env::current_exe()?;
            let mut opts = RunOptions::new(Mode::Fast, &dir, &exe);
            opts.controller = Cohesion.name().into();
            let report = supervisor::run(&scenario, &opts, &mut Quiet)?;
            let s = &report.summary;
            println!(
                "{} S = {:.3} m, sha256 {}",
                dir.display(),
                s.outcome.path_length,
                s.trajectory_sha256
            );
        }
        Command::Clock(args) => {
            args.execute(Cohesion.name())?;
        }
        Command::Agent(args) => {
            args.execute(Arc::new(Cohesion))?;
        }
    }
    Ok(())
}
