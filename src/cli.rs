//! Subcommands and their flags.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::{Parser, Subcommand};
use swarmrt_runtime::clock::Mode;
use swarmrt_runtime::command::{seconds_arg, AgentArgs, ClockArgs, ScenarioArgs};
use swarmrt_runtime::engine::{default_controller, simulate};
use swarmrt_runtime::latency::LatencyReport;
use swarmrt_runtime::record::Summary;
use swarmrt_runtime::scenario::BUILTINS;
use swarmrt_runtime::supervisor::{self, RunOptions};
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
        mode: Mode,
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
            let started = Instant::now();
            let mut opts = RunOptions::new(mode, &dir, &std::env::current_exe()?);
            opts.run = run;
            opts.progress = !quiet;
            opts.respawn = respawn.map(std::time::Duration::from_secs_f64);
            opts.kill_clock_at = kill_clock_at;
            println!(
                "swarmrt run {}: {} agent processes + clock, {} mode, T = {} s",
                scenario.name,
                scenario.agents,
                mode.name(),
                scenario.duration
            );
            let report = supervisor::run(&scenario, &opts)?;
            println!(
                "  run `{}`: clock pid {}, agent pids {} (all in {}/pids.json)",
                report.run,
                report.clock_pid,
                pid_range(&report.agent_pids),
                dir.display()
            );
            print_summary(&report.summary, &dir, started.elapsed().as_secs_f64());
            if let Some(latency) = report.summary.extra.get("latency") {
                if let Ok(l) = serde_json::from_value::<LatencyReport>(latency.clone()) {
                    print_latency(&l, &report.summary.extra);
                }
            }
            if let Some(f) = report.summary.extra.get("faults") {
                if f["kills"].as_u64().unwrap_or(0) + f["deaths"].as_u64().unwrap_or(0) > 0 {
                    let ms = |k: &str| f[k].as_f64().map_or("n/a".into(), |v| format!("{v:.2} ms"));
                    println!(
                        "  faults        {} kills, {} deaths detected (detection p50 {}, max {}), {} respawns, {} rejoins, {} rows lost",
                        f["kills"], f["deaths"], ms("detection_ms_p50"), ms("detection_ms_max"), f["respawns"], f["rejoins"], f["rows_lost"]
                    );
                }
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
            let summary = args.execute()?;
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
            let out = out.unwrap_or_else(|| swarmrt_runtime::record::default_run_dir("paper"));
            let threads = threads.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                usize::from,
            );
            let started = Instant::now();
            let (report, files) = swarmrt_runtime::paper::paper(seeds, &out, threads)?;
            print!("{}", swarmrt_runtime::paper::markdown(&report));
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

/// Draws a run directory's figures and says where they are.
fn draw(dir: &std::path::Path) -> Result<()> {
    let files = swarmrt_runtime::plot::report(dir)?;
    let names: Vec<String> = files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    println!("  figures       {}", names.join(", "));
    Ok(())
}

/// "1200-1209" for consecutive pids, else a list.
fn pid_range(pids: &[u32]) -> String {
    match (pids.first(), pids.last()) {
        (Some(a), Some(b)) if pids.windows(2).all(|w| w[1] == w[0] + 1) => format!("{a}-{b}"),
        _ => pids
            .iter()
            .map(u32::to_string)
            .collect::<Vec<_>>()
            .join(","),
    }
}

/// The stage table printed at the end of a multi-process run.
fn print_latency(l: &LatencyReport, extra: &serde_json::Map<String, serde_json::Value>) {
    println!(
        "  latency (µs)  {:<12} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "stage", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    for (name, s) in &l.stages {
        println!(
            "                {:<12} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            name, s.count, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us
        );
    }
    println!(
        "  budget        step p99 uses {:.1}% of the {:.0} ms budget; deadline misses: {}",
        100.0 * l.step_p99_budget_share,
        l.budget_us / 1000.0,
        l.deadline_misses
    );
    if let (Some(sps), Some(rtf)) = (extra.get("steps_per_s"), extra.get("realtime_factor")) {
        println!(
            "  pace          {:.0} steps/s, {:.2}x real time",
            sps.as_f64().unwrap_or(0.0),
            rtf.as_f64().unwrap_or(0.0)
        );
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
