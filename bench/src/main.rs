//! `swarmrt-bench`: the process-scaling benchmark (`scale`), and the child processes it
//! starts: the real runtime's `clock` and `agent` (the same code as `swarmrt`), and the
//! bare iceoryx2 baseline's.

mod baseline;
mod chaos;
mod engine;
mod hostile;
mod hosts;
mod memory;
mod scale;
mod soak;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use swarmrt::args::execute_launched;
use swarmrt_runtime::engine::default_controller;

#[derive(Parser)]
#[command(name = "swarmrt-bench", about = "swarmrt benchmarks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Runtime (fast and realtime) against the bare iceoryx2 baseline, per agent count.
    Scale {
        /// Agent counts to measure.
        #[arg(long, value_delimiter = ',', default_value = "10,50,100,200,500")]
        agents: Vec<usize>,
        /// The built-in scenario every run steps.
        #[arg(long, default_value = "perturbed-fda")]
        scenario: String,
        /// Seconds of each realtime run.
        #[arg(long, default_value_t = 25.0)]
        duration: f64,
        /// Sim seconds of each fast run.
        #[arg(long, default_value_t = 25.0)]
        fast_duration: f64,
        /// Where the markdown table goes.
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results/scale.md"))]
        out: PathBuf,
    },
    /// One swarm over 2 hosts (each with its own iceoryx2 files, joined by Zenoh bridges) against 1,
    /// per agent count, realtime and fast.
    Hosts {
        #[arg(long, value_delimiter = ',', default_value = "10,50,100")]
        agents: Vec<usize>,
        /// Seconds of each realtime run.
        #[arg(long, default_value_t = 25.0)]
        duration: f64,
        /// Sim seconds of each fast run.
        #[arg(long, default_value_t = 10.0)]
        fast_duration: f64,
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results/hosts.md"))]
        out: PathBuf,
    },
    /// Fault soak: many short realtime runs with random kills, external kill -9s and
    /// respawns; counts hangs and stale files, measures detection latency.
    Soak {
        #[arg(long, default_value_t = 100)]
        trials: usize,
        /// Seconds of each trial.
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results/soak.md"))]
        out: PathBuf,
    },
    /// Chaos soak: SIGKILL or SIGSTOP/SIGCONT of a random process (agent, clock,
    /// supervisor) of `swarmrt run` at a random time; counts hangs, stale files,
    /// orphans, torn rows and wrong exit codes.
    Chaos {
        #[arg(long, default_value_t = 100)]
        trials: usize,
        /// Seconds of each run.
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        /// Hosts each run spans (`run --hosts`): 2 adds bridges to the targets.
        #[arg(long, default_value_t = 1)]
        hosts: u32,
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results/chaos.md"))]
        out: PathBuf,
    },
    /// Hostile soak: runs against a shared --out with planted symlinks, a run directory
    /// removed or renamed mid-run, and a host with the wrong host key; counts files
    /// written outside the run directory, foreign hosts accepted and hangs.
    Hostile {
        #[arg(long, default_value_t = 50)]
        trials: usize,
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results/hostile.md"))]
        out: PathBuf,
    },
    /// In-process engine timings: the paper study and n = 1000 runs.
    Engine {
        #[arg(long, default_value_t = 100)]
        seeds: u64,
        #[arg(long, default_value_t = 1000)]
        agents: usize,
    },
    /// A process of a run, as `swarmrt run` starts it (its launch is in the environment).
    #[command(hide = true)]
    Launched {
        /// What `ps` shows: `clock`, `agent-3`, `bridge-1`, and the run's name.
        label: Vec<String>,
    },
    #[command(hide = true)]
    BaselineClock {
        #[arg(long)]
        run: String,
        #[arg(long)]
        agents: usize,
        #[arg(long)]
        steps: u64,
        #[arg(long)]
        realtime: bool,
        #[arg(long)]
        out: PathBuf,
    },
    #[command(hide = true)]
    BaselineAgent {
        #[arg(long)]
        run: String,
        #[arg(long)]
        agents: usize,
        #[arg(long)]
        id: u32,
    },
}

/// A supervised run that must leave nothing behind and report on its processes: its
/// report, and the process report taken out of its summary.
pub fn run_clean(
    s: &swarmrt_scenario::Scenario,
    opts: &swarmrt_runtime::supervisor::RunOptions,
) -> anyhow::Result<(
    swarmrt_runtime::supervisor::RunReport,
    swarmrt_record::ProcessReport,
)> {
    use swarmrt_runtime::supervisor::{run, Quiet};
    let mut report = run(s, opts, &mut Quiet)?;
    anyhow::ensure!(
        report.leftovers.is_empty(),
        "run left iceoryx2 files: {:?}",
        report.leftovers
    );
    let process = report
        .summary
        .process
        .take()
        .ok_or_else(|| anyhow::anyhow!("the run's summary has no process report"))?;
    Ok((report, process))
}

/// Today's UTC date, for the "measured on" line of a result file.
pub fn today() -> String {
    time::OffsetDateTime::now_utc()
        .format(time::macros::format_description!("[year]-[month]-[day]"))
        .unwrap_or_default()
}

/// The `swarmrt` binary beside this one, which the soaks run.
pub fn swarmrt_beside() -> anyhow::Result<PathBuf> {
    use anyhow::Context;
    let exe = std::env::current_exe()?
        .parent()
        .map(|d| d.join("swarmrt"))
        .context("no directory of the benchmark binary")?;
    anyhow::ensure!(
        exe.is_file(),
        "{} not found: `cargo build --release --workspace` first",
        exe.display()
    );
    Ok(exe)
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Scale {
            agents,
            scenario,
            duration,
            fast_duration,
            out,
        } => scale::scale(&agents, &scenario, duration, fast_duration, &out).map(|t| {
            println!("{t}");
            eprintln!("written to {}", out.display());
        }),
        Command::Hosts {
            agents,
            duration,
            fast_duration,
            out,
        } => hosts::hosts(&agents, duration, fast_duration, &out).map(|t| {
            println!("{t}");
            eprintln!("written to {}", out.display());
        }),
        Command::Soak {
            trials,
            duration,
            out,
        } => soak::soak(trials, duration, &out).map(|t| {
            println!("{t}");
            eprintln!("written to {}", out.display());
        }),
        Command::Chaos {
            trials,
            duration,
            hosts,
            out,
        } => chaos::chaos(
            chaos::Soak {
                trials,
                duration,
                hosts,
            },
            &out,
        )
        .map(|t| {
            println!("{t}");
            eprintln!("written to {}", out.display());
        }),
        Command::Hostile { trials, out } => hostile::hostile(trials, &out).map(|t| {
            println!("{t}");
            eprintln!("written to {}", out.display());
        }),
        Command::Engine { seeds, agents } => engine::engine(seeds, agents).map(|t| println!("{t}")),
        Command::Launched { .. } => execute_launched(&default_controller())
            .map(|_| ())
            .map_err(Into::into),
        Command::BaselineClock {
            run,
            agents,
            steps,
            realtime,
            out,
        } => baseline::clock(&run, agents, steps, realtime, &out),
        Command::BaselineAgent { run, agents, id } => baseline::agent(&run, agents, id),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("swarmrt-bench: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
