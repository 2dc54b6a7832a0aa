//! `swarmrt sweep`: a grid of scenarios over seeds, in-process, or as what-ifs of a
//! recorded run.

use super::*;

#[derive(Args)]
pub(super) struct SweepArgs {
    /// A sweep spec (TOML) or a built-in: delay-noise, prediction, scale.
    spec: String,
    #[command(flatten)]
    output: OutputArgs,
    /// Print the spec's TOML (to save and edit) instead of running it.
    #[arg(long)]
    show: bool,
    /// A what-if sweep: every cell replays this run directory's journal (its timing,
    /// misses and faults) with the cell's parameters, instead of running the engine.
    #[arg(long, value_name = "RUN_DIR")]
    replay: Option<PathBuf>,
}

/// The sweep's first line: what it runs, how many times, on how many threads.
fn sweep_banner(
    sweep: &crate::sweep::Sweep,
    seeds: usize,
    threads: usize,
    recorded: Option<&swarmrt_runtime::replay::Recorded>,
) -> String {
    let what = match recorded {
        Some(r) => format!(" as what-ifs of {}'s timing", r.dir.display()),
        None => String::new(),
    };
    format!(
        "swarmrt sweep {}{what}: {} cells × {seeds} seeds{} on {threads} thread{}",
        sweep.spec.name,
        sweep.cells.len(),
        sweep
            .spec
            .reference
            .as_ref()
            .map_or(String::new(), |r| format!(", each against {}", r.label)),
        if threads == 1 { "" } else { "s" },
    )
}

pub(super) fn sweep_cmd(args: SweepArgs, controller: &ControllerFactory) -> Result<ExitCode> {
    if args.show {
        match crate::sweep::builtin(&args.spec) {
            Some(text) => print!("{text}"),
            None => print!("{}", std::fs::read_to_string(&args.spec)?),
        }
        return Ok(ExitCode::SUCCESS);
    }
    let recorded = match &args.replay {
        Some(dir) => Some(replay::recorded_for(dir, controller)?),
        None => None,
    };
    let sweep = match &recorded {
        Some(r) => crate::sweep::Sweep {
            replay_of: Some(r.dir.display().to_string()),
            ..crate::sweep::Sweep::load_replay(&args.spec, controller, &r.scenario)?
        },
        None => crate::sweep::Sweep::load(&args.spec, controller)?,
    };
    let (out, mut threads) = args.output.resolve(&format!("sweep-{}", sweep.spec.name))?;
    if args.output.threads.is_none() {
        threads = swarmrt_runtime::engine::default_threads(controller);
    }
    let seeds: Vec<u64> = match &recorded {
        Some(r) => (0..sweep.spec.seeds)
            .map(|k| r.scenario.seed.wrapping_add(k))
            .collect(),
        None => (0..sweep.spec.seeds).collect(),
    };
    let runs = sweep.cells.len() as u64 * seeds.len() as u64;
    println!(
        "{}",
        sweep_banner(&sweep, seeds.len(), threads, recorded.as_ref())
    );
    let bar = crate::progress::counter();
    let started = Instant::now();
    let engine = crate::sweep::run::engine(controller);
    let job = |s: &Scenario| match &recorded {
        Some(r) => swarmrt_runtime::replay::outcome(
            &r.journal,
            &swarmrt_runtime::replay::ReplayOptions {
                scenario: s,
                controller,
                threads: 1,
            },
        ),
        None => engine(s),
    };
    let mut results = crate::sweep::run(
        &sweep,
        &seeds,
        &job,
        threads,
        &mut |n| bar.set_length(n as u64),
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    if recorded.is_none() && crate::sweep::predict::is_delay_sweep(&sweep) {
        let runs_took = started.elapsed().as_secs_f64();
        let p = crate::sweep::predict::predict(&sweep, &seeds, controller, threads);
        println!(
            "  predicted tau_c: {} linearisations in {:.2} s (the runs took {runs_took:.2} s), {} without a steady, smooth nominal state",
            p.distinct,
            started.elapsed().as_secs_f64() - runs_took,
            p.failed
        );
        results.predicted = Some(p);
    }
    let files = crate::sweep::output::write(&sweep, &results, &out)?;
    println!(
        "  {runs} cell runs ({} distinct runs) in {:.2} s; files in {}: {}",
        results.distinct,
        started.elapsed().as_secs_f64(),
        out.display(),
        file_names(&files)
    );
    Ok(ExitCode::SUCCESS)
}
