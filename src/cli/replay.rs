//! `swarmrt replay`: a run recomputed from its journal, a what-if under its timing, or
//! one step of it laid open.

use super::*;
use swarmrt_protocol::journal::Record;
use swarmrt_runtime::replay::{self, Recorded, ReplayOptions};

#[derive(Args)]
pub(super) struct ReplayArgs {
    /// The run directory to replay (it has journal.txt).
    run: PathBuf,
    /// Where the replay writes its run directory (default: RUN-replay, or
    /// RUN-whatif); must be new or empty unless --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite the replay's files in an existing --out directory.
    #[arg(long)]
    force: bool,
    /// What-if: replay the same timing with a scenario parameter set, as in sweeps
    /// (`params.theta=0`, `noise.scale=0`, `controller.gain=2`); repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    sets: Vec<String>,
    /// What-if: replay the same timing with another controller of this binary.
    #[arg(long, value_name = "NAME")]
    controller: Option<String>,
    /// Stop at this step and print every agent's state and the samples it perceives
    /// its neighbours by (no run directory is written).
    #[arg(long, value_name = "STEP")]
    until: Option<u64>,
    /// With --until: write the agents and their perceived neighbours to this CSV
    /// instead of printing them.
    #[arg(long, value_name = "FILE", requires = "until")]
    csv: Option<PathBuf>,
    /// Threads for one step (results do not depend on it; default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: Option<u16>,
    /// Do not draw the figures at the end.
    #[arg(long)]
    no_plots: bool,
    /// Write the replay's page (view.html) at the end, as `swarmrt view` does: a
    /// what-if to watch beside its run's.
    #[arg(long)]
    view: bool,
}

/// Paths a what-if may not change: the journal's timing is of these.
const FIXED: &[&str] = &["agents", "duration", "dt"];

/// `dir`'s recorded run, for a what-if sweep of this binary's law: a run of another
/// law is refused (its `[controller]` values are that law's).
pub(super) fn recorded_for(
    dir: &std::path::Path,
    controller: &ControllerFactory,
) -> Result<Recorded> {
    let run = Recorded::load(dir)?;
    if run.summary.controller != controller.name() {
        return Err(InputError::Other(format!(
            "--replay {}: the run's controller is {}, this binary's {}: sweep it with the binary that ran it",
            dir.display(),
            run.summary.controller,
            controller.name()
        ))
        .into());
    }
    Ok(run)
}

pub(super) fn replay_cmd(args: ReplayArgs, binary: &ControllerFactory) -> Result<ExitCode> {
    let run = Recorded::load(&args.run)?;
    // This binary's law, and the paper's, which every binary has.
    let mut controllers = vec![binary.clone()];
    let paper = swarmrt_runtime::engine::default_controller();
    if paper.name() != binary.name() {
        controllers.push(paper);
    }
    let (controller, mut what_if) =
        pick_controller(&controllers, &run, args.controller.as_deref())?;
    let scenario = what_if_scenario(&run, controller, &args.sets, &mut what_if)?;
    let threads = args.threads.map_or_else(
        || swarmrt_runtime::engine::default_threads(controller),
        usize::from,
    );
    let opts = ReplayOptions {
        scenario: &scenario,
        controller,
        threads,
    };
    if let Some(step) = args.until {
        return super::until::until(&run, step, &opts, args.csv.as_deref());
    }
    let suffix = if what_if.is_empty() {
        "replay"
    } else {
        "whatif"
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let name = args
            .run
            .file_name()
            .map_or("run".into(), |n| n.to_string_lossy().to_string());
        args.run.with_file_name(format!("{name}-{suffix}"))
    });
    out_dir(&out, args.force)?;
    let j = &run.journal;
    println!(
        "swarmrt replay {}: {} agents, {} ticks and {} rows from {} journal records{}",
        args.run.display(),
        scenario.agents,
        j.ticks,
        j.rows,
        j.records.len(),
        if what_if.is_empty() {
            String::new()
        } else {
            format!(", what-if {}", what_if.join(", "))
        }
    );
    let started = Instant::now();
    let (mut summary, plotted) = replay::replay_into(&run, &out, &opts, what_if.clone())?;
    let wall = started.elapsed().as_secs_f64();
    crate::margin::annotate(&mut summary, &out, opts.scenario, opts.controller)?;
    print_summary(&summary, &out, wall);
    if !args.no_plots {
        draw_of(&out, &swarmrt_figures::RunData::new(&summary, plotted))?;
    }
    if args.view {
        super::view::write_view(&out)?;
    }
    let same = summary.replay.as_ref().is_some_and(|r| r.matches);
    if what_if.is_empty() && !same {
        return Err(swarmrt_runtime::Error::Fault(format!(
            "the replay's trajectory {} is not the run's {} (the journal does not hold the run's timing)",
            summary.trajectory_sha256, run.summary.trajectory_sha256
        ))
        .into());
    }
    if !what_if.is_empty() {
        println!(
            "  compare       swarmrt compare {} {}",
            args.run.display(),
            out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The scenario to replay `run` with under `controller`: the run's, its `[controller]`
/// values left out for another law, with each `--set` applied (and named in `what_if`).
fn what_if_scenario(
    run: &Recorded,
    controller: &ControllerFactory,
    sets: &[String],
    what_if: &mut Vec<String>,
) -> Result<Scenario> {
    let mut scenario = run.scenario.clone();
    if controller.name() != run.summary.controller {
        // The recorded `[controller]` values are the run's law's, not this one's: the
        // what-if's law starts from its own defaults (and --set controller.NAME).
        scenario.controller = Default::default();
        for o in &mut scenario.overrides {
            o.controller = Default::default();
        }
    }
    for set in sets {
        scenario = set_param(&scenario, set)?;
        what_if.push(set.clone());
    }
    Ok(with_controller(scenario, controller)?)
}

/// The controller to replay with: `--controller`, or the run's own. A what-if names it.
fn pick_controller<'a>(
    controllers: &'a [ControllerFactory],
    run: &Recorded,
    asked: Option<&str>,
) -> Result<(&'a ControllerFactory, Vec<String>)> {
    let names: Vec<&str> = controllers.iter().map(|c| c.name()).collect();
    let name = asked.unwrap_or(&run.summary.controller);
    let Some(c) = controllers.iter().find(|c| c.name() == name) else {
        let which = match asked {
            Some(_) => "--controller".to_string(),
            None => format!("the run's controller `{name}`"),
        };
        return Err(InputError::Other(format!(
            "{which}: `{name}` is not a controller of this binary (it has: {}){}",
            names.join(", "),
            if asked.is_none() {
                "; pass --controller NAME for a what-if with one of them"
            } else {
                ""
            }
        ))
        .into());
    };
    let what_if = match asked {
        Some(n) if n != run.summary.controller => vec![format!("controller={n}")],
        _ => Vec::new(),
    };
    Ok((c, what_if))
}

/// `scenario` with `PATH=VALUE` set, but not a path the journal's timing is of.
fn set_param(scenario: &Scenario, set: &str) -> Result<Scenario> {
    let (path, value) = crate::args::sets::parse_set(set)?;
    if FIXED.contains(&path) {
        return Err(InputError::Other(format!(
            "--set {path}: a what-if keeps the run's timing, so `{path}` stays {}",
            crate::sweep::params::leaf(scenario, path).map_or(String::new(), |v| v.to_string())
        ))
        .into());
    }
    Ok(crate::args::sets::apply_set(scenario, path, value)?)
}

/// A run checks itself: its journal's size, and (when `check` wants it) whether the
/// journal replays to the run's own trajectory, into its summary.json. A journal that
/// cannot be read or replayed is a failed check, said in one line, never a failed run.
pub(super) fn check_run(
    dir: &std::path::Path,
    summary: &mut swarmrt_record::Summary,
    controller: &ControllerFactory,
    check: crate::args::CheckArg,
) -> Result<()> {
    let path = dir.join(swarmrt_record::journal::FILE);
    let Ok(meta) = std::fs::metadata(&path) else {
        return Ok(());
    };
    let wanted = check.wanted(summary.agents, summary.steps);
    let (records, ticks, replays, lost_ticks) = match Recorded::load(dir) {
        Ok(run) => {
            let lost_ticks: u64 = run
                .journal
                .records
                .iter()
                .map(|r| match r {
                    Record::Lost { count, .. } => *count,
                    _ => 0,
                })
                .sum();
            // Such a run cannot be replayed; the summary says why (no warning besides).
            let replays = (wanted || lost_ticks > 0).then(|| {
                if lost_ticks > 0 {
                    return false;
                }
                let digest = with_controller(run.scenario.clone(), controller)
                    .map_err(anyhow::Error::from)
                    .and_then(|scenario| {
                        let opts = ReplayOptions::new(&scenario, controller);
                        Ok(replay::digest(&run.journal, &opts)?)
                    });
                match digest {
                    Ok(d) => d == summary.trajectory_sha256,
                    Err(e) => {
                        eprintln!("swarmrt: warning: the run's journal does not replay: {e}");
                        false
                    }
                }
            });
            (
                run.journal.records.len() as u64,
                run.journal.ticks,
                replays,
                lost_ticks,
            )
        }
        Err(e) => {
            eprintln!("swarmrt: warning: the run's journal cannot be read: {e}");
            (
                0,
                summary.last_step.map_or(0, |s| s + 1),
                wanted.then_some(false),
                0,
            )
        }
    };
    let bytes = meta.len();
    summary.journal = Some(swarmrt_record::JournalReport {
        bytes,
        records,
        bytes_per_step: bytes as f64 / ticks.max(1) as f64,
        replays,
        lost_ticks,
    });
    swarmrt_record::write_summary(dir, summary)?;
    Ok(())
}
