//! `swarmrt replay`: a run directory recomputed from its journal in this one process
//! ([`swarmrt_protocol::replay`]), into a run directory of its own; or, for a run
//! checking itself, only the digest of the rows.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use swarmrt_agents::controller::Perception;
use swarmrt_agents::{AgentParams, Controller, ControllerFactory, DVec3};
use swarmrt_protocol::journal::Journal;
use swarmrt_protocol::replay::{AgentView, Received, Replay, ReplayError};
use swarmrt_record::journal::{self, scenario_digest};
use swarmrt_record::metrics::step_metrics;
use swarmrt_record::{
    read_summary, AgentRow, Outcome, OutcomeAcc, Plotted, Recorder, ReplayReport, RunEnd,
    RunWriter, Summary, TrajectoryHash,
};
use swarmrt_scenario::{init, InputError, Scenario};

use crate::error::{Error, Result};

/// A run directory, ready to replay.
pub struct Recorded {
    pub dir: PathBuf,
    /// Its scenario.toml.
    pub scenario: Scenario,
    pub journal: Journal,
    pub summary: Summary,
}

impl Recorded {
    /// Reads `dir`'s scenario, journal and summary, and checks that the journal is
    /// this scenario's.
    pub fn load(dir: &Path) -> Result<Recorded> {
        let path = dir.join("scenario.toml");
        if !path.is_file() {
            return Err(InputError::Other(format!(
                "{}: not a run directory (no scenario.toml)",
                dir.display()
            ))
            .into());
        }
        let text = swarmrt_record::safe::read_to_string(&path, swarmrt_record::safe::SMALL_FILE)
            .map_err(|source| InputError::Read {
                path: path.clone(),
                source,
            })?;
        let scenario = Scenario::from_file_text(&text, &path)?;
        let journal = journal::read(dir).map_err(|e| InputError::Other(e.to_string()))?;
        let digest = scenario_digest(&scenario);
        if journal.header.scenario_hash != digest {
            return Err(InputError::Other(format!(
                "{}: the journal is of scenario {:016x}, but {} is {digest:016x} (the files of two runs?)",
                dir.join(journal::FILE).display(),
                journal.header.scenario_hash,
                path.display()
            ))
            .into());
        }
        if journal.header.seed != scenario.seed {
            return Err(InputError::Other(format!(
                "{}: the journal is of seed {}, but {} has seed {}",
                dir.join(journal::FILE).display(),
                journal.header.seed,
                path.display(),
                scenario.seed
            ))
            .into());
        }
        let summary = read_summary(dir)?;
        Ok(Recorded {
            dir: dir.to_path_buf(),
            scenario,
            journal,
            summary,
        })
    }
}

/// How one replay goes.
pub struct ReplayOptions<'a> {
    /// The scenario to replay with: the run's, or a what-if of it (same agents and
    /// steps).
    pub scenario: &'a Scenario,
    pub controller: &'a ControllerFactory,
    /// Threads for one tick (results do not depend on it).
    pub threads: usize,
}

impl<'a> ReplayOptions<'a> {
    /// `scenario` with `controller`, on every core.
    pub fn new(scenario: &'a Scenario, controller: &'a ControllerFactory) -> Self {
        ReplayOptions {
            scenario,
            controller,
            threads: crate::engine::default_threads(controller),
        }
    }

    fn replay<'m>(&self, journal: &Journal, make: &'m MakeFn<'m>) -> Result<Replay<'m>> {
        let initial = init::initial_state(self.scenario)?;
        let replay = Replay::new(self.scenario, initial, journal, make)?;
        Ok(replay.threads(self.threads))
    }
}

type MakeFn<'a> = swarmrt_protocol::replay::MakeController<'a>;

/// Each agent's controller, as the agent processes make it.
fn maker<'a>(
    scenario: &'a Scenario,
    controller: &'a ControllerFactory,
) -> impl Fn(u32) -> Box<dyn swarmrt_agents::Controller> + Sync + 'a {
    move |j| controller.make_with(j, &scenario.controller_values(j as usize))
}

/// The outcome (γ, S, distances…) `journal` replays to under `opts`, in memory: one
/// cell of a what-if sweep (`swarmrt sweep SPEC --replay RUN_DIR`).
pub fn outcome(journal: &Journal, opts: &ReplayOptions) -> Result<Outcome> {
    let make = maker(opts.scenario, opts.controller);
    let mut replay = opts.replay(journal, &make)?;
    let radius: Vec<f64> = opts.scenario.agent_params().iter().map(|p| p.r).collect();
    let mut acc = OutcomeAcc::new(opts.scenario.steps(), opts.scenario.dt);
    replay.run(|step, frames| -> Result<(), ReplayError> {
        acc.add(step, &step_metrics(frames, &radius), frames);
        Ok(())
    })?;
    Ok(acc.outcome())
}

/// The digest of the rows `journal` replays to (a run checking itself).
pub fn digest(journal: &Journal, opts: &ReplayOptions) -> Result<String> {
    let make = maker(opts.scenario, opts.controller);
    let mut replay = opts.replay(journal, &make)?;
    let mut hash = TrajectoryHash::new(opts.scenario.dt);
    replay.run(|step, frames| -> Result<(), ReplayError> {
        hash.step(step, frames);
        Ok(())
    })?;
    Ok(hash.finish())
}

/// Replays `run` into the run directory `out` (with the journal beside it, so the
/// replay replays too); `out` is made if missing, and one of the user's own that holds
/// files is written over (the CLI refuses that without `--force`); `what_if` names what
/// `opts` changed. Returns its summary and
/// what its figures draw.
pub fn replay_into(
    run: &Recorded,
    out: &Path,
    opts: &ReplayOptions,
    what_if: Vec<String>,
) -> Result<(Summary, Plotted)> {
    let make = maker(opts.scenario, opts.controller);
    let mut replay = opts.replay(&run.journal, &make)?;
    let initial = init::initial_state(opts.scenario)?;
    swarmrt_record::prepare_dir(out, true)?;
    let writer = RunWriter::create(out, opts.scenario, &initial)?.keep_plotted();
    let recorder = Recorder::spawn(writer, 64);
    // A refused step means the writer failed; finish() reports its error.
    let result = replay.run(|step, frames: &[AgentRow]| -> Result<(), Error> {
        if recorder.step(step, frames.to_vec()) {
            Ok(())
        } else {
            Err(Error::Fault(
                "the replay's run files could not be written".into(),
            ))
        }
    });
    let rows = run.journal.rows;
    let (mut summary, plotted) = recorder.finish_plotted(RunEnd {
        engine: "replay".into(),
        controller: opts.controller.name().to_string(),
        completed: result.is_ok() && rows == opts.scenario.steps() + 1,
        process: None,
        fault: result.as_ref().err().map(|e| e.to_string()),
    })?;
    // The journal and the events beside the rows: the replay's timing, its kills,
    // deaths and rejoins, are the run's (and its figures mark them the same way).
    let write = |name: &str, text: &str| {
        swarmrt_record::safe::write_whole(&out.join(name), text.as_bytes())
            .map_err(|e| Error::Fault(format!("{}: {e}", out.join(name).display())))
    };
    write(journal::FILE, &run.journal.to_text())?;
    if let Ok(events) = swarmrt_record::safe::read_to_string(
        &run.dir.join("events.jsonl"),
        swarmrt_record::safe::LARGE_FILE,
    ) {
        write("events.jsonl", &events)?;
    }
    summary.replay = Some(ReplayReport {
        of: run.dir.display().to_string(),
        matches: summary.trajectory_sha256 == run.summary.trajectory_sha256,
        original_sha256: run.summary.trajectory_sha256.clone(),
        what_if,
    });
    swarmrt_record::write_summary(out, &summary)?;
    result?;
    Ok((summary, plotted.unwrap_or_default()))
}

/// Replays `run` through tick `step` and returns every agent as it stands then, with
/// what its law received at the step.
pub fn inspect(run: &Recorded, step: u64, opts: &ReplayOptions) -> Result<Vec<AgentView>> {
    let last = run.journal.ticks.saturating_sub(1);
    if step > last {
        return Err(
            InputError::range("--until", step, format!("must be a step in 0..={last}")).into(),
        );
    }
    let inner = maker(opts.scenario, opts.controller);
    let seen: Watched = Arc::new(Mutex::new(vec![None; opts.scenario.agents]));
    let make = |j: u32| -> Box<dyn Controller> {
        Box::new(Watch {
            inner: inner(j),
            agent: j as usize,
            step,
            seen: Arc::clone(&seen),
        })
    };
    let mut replay = opts.replay(&run.journal, &make)?;
    replay.run_until(step, |_, _| -> Result<(), ReplayError> { Ok(()) })?;
    let mut views = replay.inspect(step);
    let seen = seen.lock().map(|s| s.clone()).unwrap_or_default();
    for v in &mut views {
        v.received = seen.get(v.id as usize).cloned().flatten();
    }
    Ok(views)
}

/// Per agent, what its law received at the watched step.
type Watched = Arc<Mutex<Vec<Option<Received>>>>;

/// A law that keeps what it is handed at one step, and otherwise is the law it wraps.
struct Watch {
    inner: Box<dyn Controller>,
    agent: usize,
    step: u64,
    seen: Watched,
}

impl Controller for Watch {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn control(&mut self, params: &AgentParams, perception: &Perception<'_>) -> DVec3 {
        if perception.step == self.step {
            let received = Received {
                p: perception.p,
                v: perception.v,
                others: perception.others.iter().collect(),
            };
            if let Ok(mut seen) = self.seen.lock() {
                if let Some(slot) = seen.get_mut(self.agent) {
                    *slot = Some(received);
                }
            }
        }
        self.inner.control(params, perception)
    }
}
