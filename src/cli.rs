//! Subcommands and their flags.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use swarmrt_runtime::engine::{default_controller, simulate};
use swarmrt_runtime::record::{default_run_dir, Summary};
use swarmrt_runtime::scenario::{Kill, Overrides, BUILTINS};
use swarmrt_runtime::Scenario;

#[derive(Parser)]
#[command(
    name = "swarmrt",
    version,
    about = "Zero-copy, shared-memory, soft-real-time swarm runtime"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole swarm in this one process (the reference engine).
    #[command(allow_negative_numbers = true)]
    Simulate {
        /// A scenario TOML file or a built-in name (see `swarmrt scenario list`).
        #[arg(default_value = "perturbed-fda")]
        scenario: String,
        #[command(flatten)]
        common: Common,
        /// Threads for one step (results do not depend on it; default: all cores).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
        threads: Option<u16>,
    },
    /// List or print the built-in scenarios.
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
    },
}

#[derive(Subcommand)]
enum ScenarioAction {
    /// List the built-in scenarios.
    List,
    /// Print the full TOML of a scenario (built-in or file), to save and edit.
    Show { name: String },
}

/// Flags that override the scenario.
#[derive(Args, Clone, Debug)]
struct Common {
    /// Number of agents (>= 2).
    #[arg(long)]
    agents: Option<usize>,
    /// Seed of the initial state and of the noise.
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated duration T in seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Initial-state CSV (`id,px,py,pz,vx,vy,vz`, ids 0..n-1).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Run directory (default: runs/<scenario>-<timestamp>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Kill agent ID at sim time T: `ID@T`, T in s (`10`, `10s`) or ms (`500ms`). Repeatable.
    #[arg(long = "kill", value_name = "ID@T", value_parser = parse_kill)]
    kills: Vec<Kill>,
}

impl Common {
    fn resolve(&self, spec: &str) -> Result<(Scenario, PathBuf)> {
        let mut scenario = Scenario::load(spec)?;
        scenario.apply(&Overrides {
            agents: self.agents,
            seed: self.seed,
            duration: self.duration,
            init: self.init.clone(),
            kills: self.kills.clone(),
        })?;
        let dir = self
            .out
            .clone()
            .unwrap_or_else(|| default_run_dir(&scenario.name));
        Ok((scenario, dir))
    }
}

/// `ID@T` with T in seconds (`10`, `10s`, `2.5s`) or milliseconds (`500ms`).
fn parse_kill(s: &str) -> Result<Kill, String> {
    let err = || format!("`{s}`: expected ID@T, e.g. 3@10s or 3@500ms");
    let (id, at) = s.split_once('@').ok_or_else(err)?;
    let agent = id.trim().parse::<usize>().map_err(|_| err())?;
    Ok(Kill {
        agent,
        at: parse_seconds(at).ok_or_else(err)?,
    })
}

/// A duration in seconds: `10`, `10s`, `2.5s` or `500ms`.
pub fn parse_seconds(s: &str) -> Option<f64> {
    let s = s.trim();
    let (num, scale) = if let Some(ms) = s.strip_suffix("ms") {
        (ms, 1e-3)
    } else if let Some(sec) = s.strip_suffix('s') {
        (sec, 1.0)
    } else {
        (s, 1.0)
    };
    let v = num.trim().parse::<f64>().ok()? * scale;
    (v.is_finite() && v >= 0.0).then_some(v)
}

pub fn main() -> Result<ExitCode> {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            e.print()?;
            return Ok(ExitCode::SUCCESS);
        }
        Err(e) => {
            // One line, like every other bad input.
            let rendered = e.to_string();
            let first = rendered.lines().next().unwrap_or("invalid arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            eprintln!("swarmrt: error: {first} (see `swarmrt --help`)");
            return Ok(ExitCode::from(2));
        }
    };
    match cli.command {
        Command::Simulate {
            scenario,
            common,
            threads,
        } => {
            let (scenario, dir) = common.resolve(&scenario)?;
            let started = Instant::now();
            let summary = simulate(
                &scenario,
                &dir,
                default_controller(),
                threads.map(usize::from),
            )?;
            let wall = started.elapsed().as_secs_f64();
            print_summary(&summary, &dir, wall);
            Ok(ExitCode::SUCCESS)
        }
        Command::Scenario { action } => {
            match action {
                ScenarioAction::List => {
                    for (name, about) in BUILTINS {
                        println!("{name:<20} {about}");
                    }
                }
                ScenarioAction::Show { name } => print!("{}", Scenario::load(&name)?.to_toml()),
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("n/a".to_string(), |x| format!("{x:.digits$}"))
}

/// The human summary printed at the end of a run.
pub fn print_summary(s: &Summary, dir: &std::path::Path, wall: f64) {
    let o = &s.outcome;
    println!(
        "{} ({}): {} agents, {} steps of {} s, seed {}{}",
        s.scenario,
        s.engine,
        s.agents,
        s.steps,
        s.dt,
        s.seed,
        if s.completed { "" } else { " — INTERRUPTED" }
    );
    println!(
        "  alignment     final gamma {}, mean over the last 5 s {}, gamma >= 0.95 at {}",
        fmt_opt(o.final_gamma, 4),
        fmt_opt(o.gamma_last5s_mean, 4),
        o.t_gamma95
            .map_or("never".to_string(), |t| format!("t = {t:.2} s")),
    );
    println!(
        "  path length   S = {:.3} m (flock centroid)",
        o.path_length
    );
    println!(
        "  distance      min over the run {} m",
        fmt_opt(o.dmin_run, 3)
    );
    println!("  trajectory    sha256 {}", s.trajectory_sha256);
    println!("  run files     {}  ({wall:.3} s wall)", dir.display());
}
