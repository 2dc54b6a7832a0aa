//! The process-scaling benchmark: the real runtime in `fast` and `realtime` mode (the
//! latter also under SCHED_FIFO, as a soft-real-time tester would run it), and the bare
//! iceoryx2 baseline with the same processes and wake-ups, for each N, in one run
//! (ratios from one run, on one noisy machine, are what can be compared).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrt_runtime::supervisor::RunOptions;
use swarmrt_scenario::{Mode, Scenario};

use crate::baseline::{baseline, BaselineResult};
use crate::memory::{cpu_seconds, sample_memory};

mod limits;
mod table;

use limits::{engine_cost, realtime_vs_limit, Limits};
use swarmrt_protocol::miss::Cause;
use swarmrt_runtime::probe::ProbeReport;
use table::{cpu_model, markdown_row};

/// One runtime run's figures.
#[derive(Debug, Default, Clone, serde::Serialize)]
struct Measured {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    steps_per_s: f64,
    misses: u64,
    cpu_cores: f64,
    rss_mib: f64,
    pss_mib: f64,
    /// Pages of this agent alone (smaps' Private_Clean + Private_Dirty): what one more
    /// agent costs. RSS also counts the shared pages it maps (the ticks, the libraries).
    private_mib: f64,
    /// Clock start to first tick (s).
    startup_s: f64,
    /// An agent's perceive → control → integrate, p50 (µs): the `compute` stage.
    compute_p50_us: f64,
    /// Realtime runs: the machine's own wake-up latency meanwhile (the run's probe,
    /// `swarmrt run --probe on`).
    probe: Option<ProbeReport>,
    /// Realtime runs: the late states by cause (summary.json's `misses`).
    misses_by_cause: std::collections::BTreeMap<String, u64>,
    /// Realtime runs: the steps over budget, and of them those the machine's own stall
    /// explains (their last state's cause is `machine_stall`).
    over_budget: OverBudget,
    /// journal.txt's bytes over the ticks run.
    journal_bytes_per_step: f64,
    /// Realtime runs: the in-process replay of the journal, on every core (s), and
    /// whether it gave the run's own trajectory.
    replay_s: f64,
    replays: Option<bool>,
}

/// A run's steps over budget, told apart by whether a stall of the machine itself
/// (longer than the state's slack) explains them: the runtime's own are the rest.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Serialize)]
struct OverBudget {
    steps: u64,
    behind_machine_stall: u64,
}

impl OverBudget {
    /// From summary.json's steps over budget by the cause of their last state (the step
    /// records of misses.csv; the latency report's `steps_over_budget` counts the step
    /// histogram above the budget instead).
    fn of(steps_by_cause: &std::collections::BTreeMap<Cause, u64>) -> Self {
        OverBudget {
            steps: steps_by_cause.values().sum(),
            behind_machine_stall: steps_by_cause
                .get(&Cause::MachineStall)
                .copied()
                .unwrap_or(0),
        }
    }

    /// The steps over budget the machine's stalls do not explain.
    fn own(&self) -> u64 {
        self.steps - self.behind_machine_stall
    }
}

/// The real-time priorities of the `realtime_fifo` runs: those of `swarmrt run
/// --priority 80 --agent-priority 70`, the clock above its agents, as cyclictest's `-p`.
const CLOCK_PRIORITY: u8 = 80;
const AGENT_PRIORITY: u8 = 70;

/// One N of scale.json.
#[derive(Debug, serde::Serialize)]
struct Row {
    agents: usize,
    realtime: Measured,
    /// Realtime with the clock at SCHED_FIFO 80 and the agents at SCHED_FIFO 70.
    realtime_fifo: Measured,
    fast: Measured,
    /// Sim seconds of the fast runs (see [`MIN_FAST_AGENT_STEPS`]).
    fast_sim_s: f64,
    /// Steps/s of each fast run, runtime and baseline alternating; `fast` and
    /// `baseline_fast` are the median runs.
    fast_runs_steps_per_s: Vec<f64>,
    baseline_fast_runs_steps_per_s: Vec<f64>,
    baseline_realtime: BaselineResult,
    baseline_fast: BaselineResult,
    /// The in-process engine's mean step at this N over the fast runs' steps, on one
    /// thread (ms).
    engine_step_ms: f64,
    /// The same over the realtime runs' steps (ms).
    engine_step_realtime_ms: f64,
    /// Recording one step at this N in-process, on one thread (ms): what the runtime's
    /// recorder does for each step (the CSV rows, the metrics, the hash).
    record_step_ms: f64,
    /// Fast-mode steps/s the machine could reach at best: one baseline step plus the
    /// engine's step spread over the cores.
    limit_steps_per_s: f64,
    /// runtime fast steps/s ÷ limit.
    fast_vs_limit: f64,
    /// The limit with the recording: one baseline step plus the engine's step and the
    /// recording of it spread over the cores. The runtime records every step; the
    /// limit above leaves that out.
    limit_recording_steps_per_s: f64,
    /// runtime fast steps/s ÷ the limit with the recording.
    fast_vs_limit_recording: f64,
    /// An agent's compute p50 in its own process (fast run) ÷ the engine's step per
    /// agent: what the same computation costs in a process of its own.
    compute_process_vs_engine: f64,
    /// The floor: the limit with the recording, with the agents' compute as measured
    /// in their own processes in place of the engine's (see [`Limits`]).
    floor_steps_per_s: f64,
    /// runtime fast steps/s ÷ the floor: what the runtime's own protocol leaves of it.
    fast_vs_floor: f64,
    /// The realtime run's step p50 ÷ its limit (see [`realtime_vs_limit`]).
    realtime_vs_limit: f64,
}

/// The scheduling of a runtime run.
#[derive(Clone, Copy, PartialEq)]
enum Policy {
    /// SCHED_OTHER, as `swarmrt run` without real-time flags.
    Default,
    /// SCHED_FIFO: [`CLOCK_PRIORITY`] for the clock, [`AGENT_PRIORITY`] for the agents.
    Fifo,
}

fn runtime(
    n: usize,
    scenario: &str,
    mode: Mode,
    policy: Policy,
    duration: f64,
    work: &Path,
    tag: &str,
) -> Result<Measured> {
    let mut s = builtin(scenario)?;
    s.agents = n;
    s.duration = duration;
    s.name = format!("scale-{tag}");
    s.validate()?;
    let tag = match policy {
        Policy::Default => tag.to_string(),
        Policy::Fifo => format!("{tag}fifo"),
    };
    let out = work.join(format!("{tag}-{n}-{}", mode.name()));
    let sampler = sample_memory(
        out.clone(),
        Duration::from_secs_f64((duration / 2.0).clamp(0.5, 10.0)),
    );
    let cpu0 = cpu_seconds();
    let t0 = Instant::now();
    let mut opts = RunOptions::new(mode, &out, &std::env::current_exe()?);
    opts.clock.probe = mode == Mode::Realtime;
    if policy == Policy::Fifo {
        opts.clock.rt.priority = Some(CLOCK_PRIORITY);
        opts.agent_rt.priority = Some(AGENT_PRIORITY);
    }
    opts.run = Some(format!(
        "scale-{tag}-{n}-{}-{}",
        mode.name(),
        std::process::id()
    ));
    let run = crate::run_clean(&s, &opts);
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    let (rss, pss, private) = sampler.join().unwrap_or((0.0, 0.0, 0.0));
    let (report, process) = run?;
    let latency = &process.latency;
    let step = latency.stages.get("step").cloned().unwrap_or_default();
    let journal = swarmrt_record::journal::read(&out)?;
    let journal_bytes = std::fs::metadata(out.join(swarmrt_record::journal::FILE))?.len();
    let (replay_s, replays) = if mode == Mode::Realtime {
        let t = Instant::now();
        let law = swarmrt_runtime::engine::default_controller();
        let opts = swarmrt_runtime::replay::ReplayOptions::new(&s, &law);
        let digest = swarmrt_runtime::replay::digest(&journal, &opts)?;
        let same = digest == report.summary.trajectory_sha256;
        (t.elapsed().as_secs_f64(), Some(same))
    } else {
        (0.0, None)
    };
    let _ = std::fs::remove_dir_all(&out);
    Ok(Measured {
        p50: step.p50_us / 1000.0,
        p99: step.p99_us / 1000.0,
        p999: step.p999_us / 1000.0,
        max: step.max_us / 1000.0,
        steps_per_s: process.steps_per_s,
        misses: latency.deadline_misses,
        cpu_cores: cpu / wall,
        rss_mib: rss,
        pss_mib: pss,
        private_mib: private,
        probe: process.probe.clone(),
        misses_by_cause: process
            .misses
            .states_by_cause
            .iter()
            .filter(|(_, &n)| n > 0)
            .map(|(c, &n)| (c.name().to_string(), n))
            .collect(),
        over_budget: OverBudget::of(&process.misses.steps_by_cause),
        startup_s: process.startup_s,
        compute_p50_us: latency.stages.get("compute").map_or(0.0, |c| c.p50_us),
        journal_bytes_per_step: journal_bytes as f64 / journal.ticks.max(1) as f64,
        replay_s,
        replays,
    })
}

/// A fast run lasts at least this many agent steps (N × steps): at N = 10, 25 s of sim
/// time is 1,250 steps, about 0.15 s of wall time, and one 100 ms stall of this machine
/// halved a run's steps/s (4,866, against 8,100 to 8,500 in three single runs of the
/// same length that met no stall).
const MIN_FAST_AGENT_STEPS: usize = 200_000;

/// Fast runs per N, runtime and baseline alternating: the table takes the median run
/// of each. One fast run of each, one after the other, met different phases of this
/// machine: at N = 10 the baseline did 12,747 steps/s in one benchmark and 8,494 to
/// 9,504 in three later ones of the same day, the runtime 7,650 to 8,154.
const FAST_REPEATS: usize = 3;

/// The run of the median `key` (the upper one of an even count).
fn median_by<T>(mut runs: Vec<T>, key: impl Fn(&T) -> f64) -> T {
    runs.sort_by(|a, b| key(a).total_cmp(&key(b)));
    runs.swap_remove(runs.len() / 2)
}

/// The sim seconds of the fast runs at N agents.
fn fast_sim_s(n: usize, fast_duration: f64) -> f64 {
    let steps = MIN_FAST_AGENT_STEPS.div_ceil(n.max(1));
    fast_duration.max(steps as f64 * 0.02)
}

/// The built-in scenario `name`, or an error that names the ones there are.
fn builtin(name: &str) -> Result<Scenario> {
    Scenario::builtin(name).with_context(|| {
        format!(
            "--scenario: no built-in scenario `{name}` (one of {})",
            swarmrt_scenario::BUILTINS
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

/// A built-in scenario's one-line description.
fn described(name: &str) -> &'static str {
    swarmrt_scenario::BUILTINS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or("", |(_, d)| *d)
}

/// Runs the benchmark of the built-in `scenario` and writes `out` (markdown) and,
/// beside it, the same name in `.json`.
pub fn scale(
    agents: &[usize],
    scenario: &str,
    duration: f64,
    fast_duration: f64,
    out: &Path,
) -> Result<String> {
    // Before any run: a wrong name fails at once, not after the first N.
    builtin(scenario)?;
    let described = described(scenario);
    let work = std::env::temp_dir().join(format!("swarmrt-scale-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    for &n in agents {
        let row = measure(n, scenario, duration, fast_duration, cores, &work)?;
        rows.push(markdown_row(&row));
        eprintln!("{}", rows.last().map(String::as_str).unwrap_or(""));
        json_rows.push(row);
    }
    let _ = std::fs::remove_dir_all(&work);
    let host = cpu_model();
    let date = crate::today();
    let table = format!(
        "Measured {date} on {cores} cores ({host}), scenario {scenario} ({described}), dt = 20 ms.\n\
         Realtime: {duration} s per run; fast: {fast_duration} s of sim time, or more for at least {MIN_FAST_AGENT_STEPS} agent steps (N = 10: 20,000 steps), so that one stall of the machine does not decide a short run; {FAST_REPEATS} fast runs of the runtime and of the baseline per N, alternating, and the median run of each in the table.\n\n\
         Limit: the fast-mode steps/s the machine allows at best, 1 / (baseline step p50 + the in-process engine's mean step over the fast runs' steps on one thread / {cores} cores), measured in the same run (a step costs more while the swarm is packed, at the start). \
         Limit with recording: the same with the in-process recording of each step (CSV rows, metrics, hash; the runtime's recorder does it for every step) added to the engine's step. \
         Compute, process ÷ engine: an agent's compute p50 in its own process in the fast run, against the engine's step per agent. \
         Floor: the limit with recording, with N times that compute p50 in place of the engine's step: what is left after the agents' own compute and the recording is the runtime's protocol.\n\n\
         SCHED_FIFO: the same realtime run with `--priority {CLOCK_PRIORITY} --agent-priority {AGENT_PRIORITY}` (the clock above its agents, as cyclictest's `-p`).\n\n\
         Machine stall: the latest wake-up of probe threads at SCHED_FIFO 99, one pinned to each CPU, that ask to wake every 1 ms during the realtime run (as `cyclictest -t -a -p 99`), default / SCHED_FIFO run: how long the machine itself stopped a CPU.\n\n\
         Steps over budget: the step records of the realtime run's misses.csv, default / SCHED_FIFO, and in brackets the runtime's own, that is all but those whose last state's cause is `machine_stall` (the machine itself stopped longer than the state's slack).\n\n\
         Misses by cause: the late states of the realtime run, default / SCHED_FIFO, by the cause summary.json gives each (docs/latency.md); `machine_stall` are those the machine's own stall explains.\n\n\
         Realtime ÷ limit: the realtime run's step p50 against the baseline's realtime step p50 plus the in-process engine's mean step over the same steps on one thread / {cores} cores, all measured in the same run: 1.00 would be the bare pattern plus the model's computation spread over the cores, with nothing else.\n\n\
         Journal: journal.txt's bytes per tick of the realtime run, default / SCHED_FIFO, and whether its in-process replay on {cores} cores (`swarmrt replay`) gave the run's own trajectory, and in how long.\n\n\
         | N | runtime step p50 / p99 / p99.9 / max, realtime (ms) | the same, SCHED_FIFO (ms) | deadline misses in {duration} s, SCHED_FIFO | steps over budget (own), default / SCHED_FIFO | misses by cause, default / SCHED_FIFO | journal, and its replay, default / SCHED_FIFO | machine stall max, realtime / SCHED_FIFO run (ms) | baseline step p50, realtime (ms) | overhead ratio, realtime | realtime ÷ limit | runtime steps/s, fast | baseline steps/s, fast | limit steps/s | fast ÷ limit | limit with recording steps/s | fast ÷ limit with recording | compute, process ÷ engine | floor steps/s | fast ÷ floor | overhead ratio, fast | deadline misses in {duration} s (runtime) | (baseline) | CPU (cores), realtime | RSS / PSS / private per agent (MiB) | start-up (s) |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n{}\n",
        rows.join("\n")
    );
    let json = serde_json::json!({
        "date": date,
        "cores": cores,
        "cpu": host,
        "scenario": scenario,
        "realtime_s": duration,
        "fast_sim_s_min": fast_duration,
        "rows": json_rows,
    });
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(out, &table)?;
    // scale.md → scale.json; another table's name → its own json.
    let json_path = out.with_extension("json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&json)? + "\n")?;
    Ok(table)
}

/// Every run of the table at N agents: fast runs of the runtime and the baseline in
/// turn, the realtime runs, and the in-process engine's step.
fn measure(
    n: usize,
    scenario: &str,
    duration: f64,
    fast_duration: f64,
    cores: usize,
    work: &Path,
) -> Result<Row> {
    let steps_rt = (duration / 0.02).round() as u64 + 1;
    let fast_duration = fast_sim_s(n, fast_duration);
    let steps_fast = (fast_duration / 0.02).round() as u64 + 1;
    let (mut fasts, mut base_fasts) = (Vec::new(), Vec::new());
    for r in 1..=FAST_REPEATS {
        eprintln!(
            "N = {n}: runtime fast ({fast_duration} s of sim time), {r} of {FAST_REPEATS} ..."
        );
        fasts.push(runtime(
            n,
            scenario,
            Mode::Fast,
            Policy::Default,
            fast_duration,
            work,
            "rt",
        )?);
        eprintln!("N = {n}: baseline fast, {r} of {FAST_REPEATS} ...");
        base_fasts.push(baseline(n, false, steps_fast, work)?);
    }
    let fast_runs: Vec<f64> = fasts.iter().map(|m| m.steps_per_s).collect();
    let baseline_fast_runs: Vec<f64> = base_fasts.iter().map(|b| b.steps_per_s).collect();
    let fast = median_by(fasts, |m| m.steps_per_s);
    let base_fast = median_by(base_fasts, |b| b.steps_per_s);
    eprintln!("N = {n}: runtime realtime ({duration} s) ...");
    let rt = runtime(
        n,
        scenario,
        Mode::Realtime,
        Policy::Default,
        duration,
        work,
        "rt",
    )?;
    eprintln!("N = {n}: runtime realtime, SCHED_FIFO ({duration} s) ...");
    let fifo = runtime(
        n,
        scenario,
        Mode::Realtime,
        Policy::Fifo,
        duration,
        work,
        "rt",
    )?;
    eprintln!("N = {n}: baseline realtime ({duration} s) ...");
    let base_rt = baseline(n, true, steps_rt, work)?;
    eprintln!("N = {n}: in-process engine step, over the fast and the realtime runs' steps ...");
    let costs = engine_cost(n, scenario, &[steps_fast - 1, steps_rt - 1], work)?;
    let (engine_fast, engine_rt) = (costs[0], costs[1]);
    let (engine_ms, record_ms) = (engine_fast.step_ms, engine_fast.record_ms);
    let base_ms = base_fast.step_p50_us / 1000.0;
    let limits = Limits::of(base_ms, engine_ms, record_ms, n, fast.compute_p50_us, cores);
    Ok(Row {
        agents: n,
        fast_sim_s: fast_duration,
        fast_runs_steps_per_s: fast_runs,
        baseline_fast_runs_steps_per_s: baseline_fast_runs,
        engine_step_ms: engine_ms,
        record_step_ms: record_ms,
        limit_steps_per_s: limits.limit,
        fast_vs_limit: fast.steps_per_s / limits.limit,
        limit_recording_steps_per_s: limits.recording,
        fast_vs_limit_recording: fast.steps_per_s / limits.recording,
        compute_process_vs_engine: fast.compute_p50_us / (engine_ms * 1e3 / n as f64),
        floor_steps_per_s: limits.floor,
        fast_vs_floor: fast.steps_per_s / limits.floor,
        realtime_vs_limit: realtime_vs_limit(
            rt.p50,
            base_rt.step_p50_us / 1000.0,
            engine_rt.step_ms,
            cores,
        ),
        engine_step_realtime_ms: engine_rt.step_ms,
        realtime: rt,
        realtime_fifo: fifo,
        fast,
        baseline_realtime: base_rt,
        baseline_fast: base_fast,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_that_is_not_built_in_is_named_with_the_ones_there_are() {
        let e = builtin("perturbed").unwrap_err().to_string();
        assert!(e.contains("--scenario") && e.contains("`perturbed`"), "{e}");
        assert!(
            e.contains("nominal-fda") && e.contains("perturbed-fda"),
            "{e}"
        );
        assert!(builtin("nominal-fda").is_ok());
        assert!(described("nominal-fda").contains("no delay"));
    }

    #[test]
    fn steps_over_budget_are_told_apart_by_the_machine_stall() {
        let by_cause = [
            (Cause::ComputeOverrun, 2),
            (Cause::MachineStall, 5),
            (Cause::LateWake, 1),
            (Cause::Frozen, 0),
        ]
        .into_iter()
        .collect();
        let o = OverBudget::of(&by_cause);
        assert_eq!((o.steps, o.behind_machine_stall, o.own()), (8, 5, 3));
        assert_eq!(OverBudget::of(&Default::default()).own(), 0);
    }

    #[test]
    fn the_median_run_is_the_middle_one_by_its_key() {
        let runs = vec![(1, 7062.0), (2, 12125.0), (3, 7297.0)];
        assert_eq!(median_by(runs, |r| r.1), (3, 7297.0));
        assert_eq!(median_by(vec![(1, 5.0)], |r| r.1), (1, 5.0));
    }
}
