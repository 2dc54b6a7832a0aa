//! Subcommands and their flags: one `Args` struct and one function per subcommand.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use crate::args::{
    execute_clock, execute_launched_with, parse_ids, seconds_arg, with_controller, AgentArgs,
    BridgeArgs, ClockArgs, ModeArg, ScenarioArgs,
};
use crate::output::{draw, draw_of, file_names, print_faults, print_latency, print_summary};
use crate::progress::Bar;

mod margin;
mod replay;
mod run;
mod simulate;
mod sweep;
mod tools;
mod until;
mod view;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use margin::{margin_cmd, MarginArgs};
use replay::{replay_cmd, ReplayArgs};
use run::{run_cmd, RunArgs};
use simulate::{simulate_cmd, SimulateArgs};
use swarmrt_agents::ControllerFactory;
use swarmrt_runtime::rt::{parse_priority, CpuList, RtSettings};
use swarmrt_runtime::supervisor::{self, Hosts, RunOptions};
use swarmrt_runtime::{Error, InputError};
use swarmrt_scenario::{Mode, Scenario, BUILTINS};
use tools::{clean_cmd, compare_cmd, CompareArgs};
use view::{export_cmd, view_cmd, ExportArgs, ViewArgs};

#[derive(Parser)]
#[command(
    name = "swarmrt",
    version,
    about = "Zero-copy, shared-memory, soft-real-time swarm runtime",
    arg_required_else_help = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole swarm in this one process (the reference engine).
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Run the swarm as separate OS processes: a clock and one process per agent.
    #[command(allow_negative_numbers = true)]
    Run(RunArgs),
    /// Remove what your runs killed outright (every process SIGKILLed) left in /dev/shm
    /// and your iceoryx2 root. Runs with a live process, and other users' files, are
    /// left alone.
    Clean,
    /// Reproduce the paper: its four configurations over many seeds, the other
    /// readings, the figures, a table and a verdict on each claim.
    Paper(PaperArgs),
    /// Sweep scenario parameters over a grid on the in-process engine: CSVs, tables and
    /// maps of the outcome metrics.
    Sweep(sweep::SweepArgs),
    /// Recompute a run from its journal, bit for bit, misses and faults included; or,
    /// with --set or --controller, what another law would have done under the same
    /// timing; or, with --until, one step laid open.
    Replay(ReplayArgs),
    /// Compare runs: S, gamma, step latency and misses of each against the first, and
    /// their metrics and latency curves overlaid (compare-metrics.svg,
    /// compare-latency.svg, compare.csv).
    Compare(CompareArgs),
    /// Predict the critical delay of a scenario's law: linearised at the equilibrium
    /// its nominal run ends in, the smallest common delay tau_c at which the flock turns
    /// unstable, and the mode that grows.
    #[command(allow_negative_numbers = true)]
    Margin(MarginArgs),
    /// Write a run directory's page (view.html): the swarm in 3D over a timeline of its
    /// metrics, latency, misses and faults, one file that works offline.
    View(ViewArgs),
    /// Export a run directory for other tools: `--mcap`, for Foxglove and ROS 2 tools.
    Export(ExportArgs),
    /// Draw a run directory's figures: trajectories.svg, metrics.svg, latency.svg.
    Report {
        /// The run directory.
        dir: PathBuf,
    },
    /// The clock process of a run (what `run` spawns); start agents with `swarmrt agent`.
    #[command(allow_negative_numbers = true)]
    Clock(ClockArgs),
    /// One agent process of a run (what `run` spawns), or with `--ids` every agent of
    /// one host of a run over several machines.
    #[command(allow_negative_numbers = true)]
    Agent(AgentArgs),
    /// The bridge of one host of a run over several hosts: carries ticks, states and
    /// faults between this host's iceoryx2 files and the other hosts over Zenoh.
    #[command(allow_negative_numbers = true)]
    Bridge(BridgeArgs),
    /// A process of a run as `swarmrt run` starts it: what it is to do is in the
    /// environment (`SWARMRT_LAUNCH`), not in flags.
    #[command(hide = true)]
    Launched {
        /// What `ps` shows: `clock`, `agent-3`, `bridge-1`, and the run's name.
        label: Vec<String>,
    },
    /// List or print the built-in scenarios.
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
    },
}

#[derive(Args)]
struct PaperArgs {
    /// Seeds per configuration.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    seeds: u64,
    #[command(flatten)]
    output: OutputArgs,
}

/// Where a study writes, and on how many threads.
#[derive(Args)]
struct OutputArgs {
    /// Output directory (default: runs/<name>-<timestamp>); must be new or empty unless
    /// --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite this command's files in an existing --out directory.
    #[arg(long)]
    force: bool,
    /// Threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: Option<u16>,
}

impl OutputArgs {
    /// The output directory (made ready) and the thread count.
    fn resolve(&self, default_name: &str) -> Result<(PathBuf, usize)> {
        let out = self
            .out
            .clone()
            .unwrap_or_else(|| swarmrt_record::default_run_dir(default_name));
        out_dir(&out, self.force)?;
        let threads = self.threads.map_or_else(
            || std::thread::available_parallelism().map_or(1, |n| n.get()),
            usize::from,
        );
        Ok((out, threads))
    }
}

#[derive(Subcommand)]
enum ScenarioAction {
    /// List the built-in scenarios.
    List,
    /// Print the full TOML of a scenario (built-in or file), to save and edit.
    Show {
        /// A built-in name (see `swarmrt scenario list`) or a scenario file.
        name: String,
    },
}

/// The whole `swarmrt` command line, every agent running `controller`: the `swarmrt`
/// binary is `main(default_controller())`, and a binary of your own with your
/// controller gets every command, mode, file and figure the same way.
pub fn main(controller: ControllerFactory) -> ExitCode {
    main_with(controller, std::env::args_os().collect(), None)
}

/// [`main`] over the command line `args` (the program's name first); with `zygote`,
/// `run` forks its agents from one process that has made itself ready, with `zygote`
/// as the fork that its runtime needs ([`swarmrt_runtime::zygote`]): how `swarmrt-py`
/// starts a hundred Python agents in the time one interpreter takes to start.
pub fn main_with(
    controller: ControllerFactory,
    args: Vec<std::ffi::OsString>,
    zygote: Option<swarmrt_runtime::zygote::Fork>,
) -> ExitCode {
    // Piped into `head`: end quietly, as Unix tools do, instead of panicking on EPIPE.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    match dispatch(&controller, args, zygote) {
        Ok(code) => code,
        Err(e) if matches!(e.downcast_ref::<Error>(), Some(Error::Reported)) => ExitCode::from(1),
        Err(e) => {
            eprintln!("swarmrt: error: {}", message(&e));
            if is_input_error(&e) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn is_input_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<InputError>().is_some()
            || matches!(c.downcast_ref::<Error>(), Some(Error::Input(_)))
            || c.downcast_ref::<swarmrt_view::ViewError>()
                .is_some_and(|v| v.is_input())
            || matches!(
                c.downcast_ref::<swarmrt_figures::Error>(),
                Some(swarmrt_figures::Error::Input(_))
            )
    })
}

/// The error and its causes on one line, each cause once: an error that already shows
/// its source in its own text is not followed by that source again.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
    }
    out
}

fn dispatch(
    controller: &ControllerFactory,
    args: Vec<std::ffi::OsString>,
    zygote: Option<swarmrt_runtime::zygote::Fork>,
) -> Result<ExitCode> {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            e.print()?;
            return Ok(ExitCode::SUCCESS);
        }
        Err(e) => {
            // clap's whole message: the error, the possible values or a suggestion,
            // and the usage.
            e.print()?;
            return Ok(ExitCode::from(2));
        }
    };
    match cli.command {
        Command::Simulate(args) => simulate_cmd(args, controller),
        Command::Margin(args) => margin_cmd(args, controller),
        Command::View(args) => view_cmd(args),
        Command::Export(args) => export_cmd(args),
        Command::Run(args) => run_cmd(args, controller, zygote.is_some()),
        Command::Clock(args) => {
            let launch = args.launch(controller.name())?;
            let summary = execute_clock(&launch)?;
            print_summary(&summary, &launch.options.out, 0.0);
            Ok(exit(summary.completed))
        }
        Command::Launched { .. } => {
            let fork = zygote.unwrap_or(swarmrt_runtime::zygote::plain_fork);
            Ok(exit(execute_launched_with(controller, fork)?))
        }
        Command::Agent(args) => {
            args.execute(controller, zygote.is_some())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bridge(args) => {
            args.execute(controller)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Paper(args) => {
            let paper_law = swarmrt_runtime::engine::default_controller();
            if controller.name() != paper_law.name() {
                return Err(InputError::Other(format!(
                    "`paper` reproduces the paper with its flocking law; this binary's controller is `{}` (run `swarmrt paper`, or `sweep` to study your own law)",
                    controller.name()
                ))
                .into());
            }
            paper_cmd(args)
        }
        Command::Sweep(args) => sweep::sweep_cmd(args, controller),
        Command::Clean => clean_cmd(),
        Command::Compare(args) => compare_cmd(args),
        Command::Replay(args) => replay_cmd(args, controller),
        Command::Report { dir } => {
            draw(&dir)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Scenario { action } => {
            match action {
                ScenarioAction::List => {
                    for (name, about) in BUILTINS {
                        println!("{name:<20} {about}");
                    }
                }
                ScenarioAction::Show { name } => {
                    let scenario = with_controller(Scenario::load(&name)?, controller)?;
                    print!("{}", scenario.to_toml())
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// 0, or 130 for a run that did not reach its end (interrupted).
fn exit(completed: bool) -> ExitCode {
    if completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    }
}

/// Out of `--out` and `--force`: the directory to write into, created and empty unless
/// `force` allows files of an earlier run there.
fn out_dir(out: &std::path::Path, force: bool) -> Result<()> {
    Ok(swarmrt_record::prepare_dir(out, force)?)
}

fn paper_cmd(args: PaperArgs) -> Result<ExitCode> {
    let (out, threads) = args.output.resolve("paper")?;
    let started = Instant::now();
    let (report, files) = crate::paper::paper(args.seeds, &out, threads)?;
    print!("{}", crate::paper::markdown(&report));
    println!(
        "\n{} runs in {:.2} s; files in {}: {}",
        report.rows.len(),
        started.elapsed().as_secs_f64(),
        out.display(),
        file_names(&files)
    );
    Ok(ExitCode::SUCCESS)
}
