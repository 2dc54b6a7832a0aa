//! Subcommands and their flags.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::{Parser, Subcommand};
use swarmrt::args::{seconds_arg, AgentArgs, ClockArgs, ModeArg, ScenarioArgs};
use swarmrt::output::{draw, pid_range, print_faults, print_latency, print_summary};
use swarmrt::progress::Bar;
use swarmrt_runtime::engine::{default_controller, simulate};
use swarmrt_runtime::supervisor::{self, RunOptions};
use swarmrt_scenario::{Mode, Scenario, BUILTINS};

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
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Do not draw the figures at the end.
        #[arg(long)]
        no_plots: bool,
        /// Threads for one step (results do not depend on it; default: all cores).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
        threads: Option<u16>,
    },
    /// Run the swarm as separate OS processes: a clock and one process per agent.
    #[command(allow_negative_numbers = true)]
    Run {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// lockstep: wait for every agent (equals `simulate`); realtime: paced at dt,
        /// late states are deadline misses; fast: lockstep, unpaced.
        #[arg(long, value_enum, default_value = "realtime")]
        mode: ModeArg,
        /// Run name: names the iceoryx2 services and files (default: <scenario>-<pid>).
        #[arg(long)]
        run: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Do not draw the figures at the end.
        #[arg(long)]
        no_plots: bool,
        /// Restart a dead agent after this delay (`0.5s`, `500ms`); it resumes from its
        /// last published sample and rejoins the roster.
        #[arg(long, value_name = "AFTER", value_parser = seconds_arg)]
        respawn: Option<f64>,
        /// SIGKILL the clock at this sim time (fault injection): every agent exits, and
        /// `run` reports the fault and exits with 1.
        #[arg(long, value_name = "T", value_parser = seconds_arg)]
        kill_clock_at: Option<f64>,
    },
    /// Remove what runs killed outright (every process SIGKILLed) left in /dev/shm and
    /// /tmp/iceoryx2. Runs with a live process are left alone.
    Clean,
    /// Reproduce the paper: its four configurations over many seeds, the reading
    /// variants, the figures, a table and a verdict on each claim.
    Paper {
        /// Seeds per configuration.
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        seeds: u64,
        /// Output directory (default: runs/paper-<timestamp>).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Threads (default: all cores).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
        threads: Option<u16>,
    },
    /// Draw a run directory's figures: trajectories.svg, metrics.svg, latency.svg.
    Report {
        /// The run directory.
        dir: std::path::PathBuf,
    },
    /// The clock process of a run (what `run` spawns); start agents with `swarmrt agent`.
    #[command(allow_negative_numbers = true)]
    Clock(ClockArgs),
    /// One agent process of a run (what `run` spawns).
    #[command(allow_negative_numbers = true)]
    Agent(AgentArgs),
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
            threads,
            no_plots,
        } => {
            let (scenario, dir) = scenario.resolve()?;
            let started = Instant::now();
            let summary = simulate(
                &scenario,
                &dir,
                default_controller(),
                threads.map(usize::from),
            )?;
            let wall = started.elapsed().as_secs_f64();
            print_summary(&summary, &dir, wall);
            if !no_plots {
                draw(&dir)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Run {
            scenario,
            mode,
            run,
            quiet,
            no_plots,
            respawn,
            kill_clock_at,
        } => {
            let (scenario, dir) = scenario.resolve()?;
            let mode = Mode::from(mode);
            let started = Instant::now();
            let mut opts = RunOptions::new(mode, &dir, &std::env::current_exe()?);
            opts.run = run;
            opts.respawn = respawn.map(std::time::Duration::from_secs_f64);
            opts.kill_clock_at = kill_clock_at;
            println!(
                "swarmrt run {}: {} agent processes + clock, {} mode, T = {} s",
                scenario.name, scenario.agents, mode, scenario.duration
            );
            let mut bar = Bar::new(scenario.steps(), scenario.dt, !quiet);
            let report = supervisor::run(&scenario, &opts, &mut bar)?;
            println!(
                "  run `{}`: clock pid {}, agent pids {} (all in {}/pids.json)",
                report.pids.run,
                report.pids.clock,
                pid_range(&report.pids.agents),
                dir.display()
            );
            print_summary(&report.summary, &dir, started.elapsed().as_secs_f64());
            if let Some(p) = &report.summary.process {
                print_latency(p);
                print_faults(p);
            }
            if !no_plots {
                draw(&dir)?;
            }
            if !report.leftovers.is_empty() {
                eprintln!(
                    "swarmrt: warning: {} iceoryx2 files of the run were left behind",
                    report.leftovers.len()
                );
            }
            if report.interrupted || !report.summary.completed {
                eprintln!("swarmrt: run interrupted; the run files hold every completed step");
                return Ok(ExitCode::from(130));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Clock(args) => {
            let summary = args.execute(default_controller().name())?;
            if !args.spawned {
                let dir = args.scenario.resolve()?.1;
                print_summary(&summary, &dir, 0.0);
            }
            Ok(if summary.completed {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(130)
            })
        }
        Command::Agent(args) => {
            args.execute(default_controller())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Paper {
            seeds,
            out,
            threads,
        } => {
            let out = out.unwrap_or_else(|| swarmrt_record::default_run_dir("paper"));
            let threads = threads.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                usize::from,
            );
            let started = Instant::now();
            let (report, files) = swarmrt::paper::paper(seeds, &out, threads)?;
            print!("{}", swarmrt::paper::markdown(&report));
            println!(
                "\n{} runs in {:.2} s; files in {}: {}",
                report.rows.len(),
                started.elapsed().as_secs_f64(),
                out.display(),
                files
                    .iter()
                    .filter_map(|f| f.file_name())
                    .map(|f| f.to_string_lossy())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Clean => {
            let cleaned = swarmrt_runtime::transport::clean_all()?;
            println!("removed the leftovers of {} runs", cleaned.len());
            for run in cleaned {
                println!("  {run}");
            }
            Ok(ExitCode::SUCCESS)
        }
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
                ScenarioAction::Show { name } => print!("{}", Scenario::load(&name)?.to_toml()),
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
