//! The run directory: the files every engine writes, in the formats of docs/model.md.
//!
//! [`RunWriter`] is fed one step at a time and writes trajectories.csv and metrics.csv
//! as it goes (through buffers, hashing the trajectory bytes on the way), so an
//! interrupted run keeps every completed step, and finishing costs nothing extra.

use std::fs::File;
use std::io::{self, Write};
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use swarmrt_agents::Kinematics;
use swarmrt_scenario::{init, InputError, Scenario};

use crate::metrics::{step_metrics, step_time, AgentRow, OutcomeAcc, StepMetrics};
use crate::plotted::Plotted;
use crate::safe;
use crate::schema::{self, METRICS_HEADER, TRAJECTORIES_HEADER};
use crate::summary::{hex, write_summary, ProcessReport, Summary};

/// Creates `dir` (and parents). An existing non-empty directory is refused so that a
/// run never mixes its files with another's; so is one that is not this user's own or
/// that other users may write to ([`safe::check_dir`]).
pub fn create_run_dir(dir: &Path) -> Result<(), InputError> {
    prepare_dir(dir, false)
}

/// What [`create_run_dir`] would refuse, checked without creating anything: for a
/// command to say so before it starts.
pub fn check_out_dir(dir: &Path) -> Result<(), InputError> {
    let err = |source| InputError::OutputDir {
        path: dir.to_path_buf(),
        source,
    };
    if std::fs::symlink_metadata(dir).is_err() {
        return safe::check_parents(dir).map_err(err);
    }
    safe::check_dir(dir).map_err(err)?;
    if std::fs::read_dir(dir).map_err(err)?.next().is_some() {
        return Err(err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            "exists and is not empty (choose another --out)",
        )));
    }
    Ok(())
}

/// [`create_run_dir`], with `reuse`: an existing directory of this user's may hold files
/// already (a command's `--force`, which overwrites its own files there).
pub fn prepare_dir(dir: &Path, reuse: bool) -> Result<(), InputError> {
    let err = |source| InputError::OutputDir {
        path: dir.to_path_buf(),
        source,
    };
    let exists = std::fs::symlink_metadata(dir).is_ok();
    if exists {
        if !dir.is_dir() {
            return Err(err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                "exists and is not a directory",
            )));
        }
        // Whose it is comes first: a stranger's directory is refused whatever it holds.
        safe::check_dir(dir).map_err(err)?;
        if !reuse && std::fs::read_dir(dir).map_err(err)?.next().is_some() {
            return Err(err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                "exists and is not empty (choose another --out)",
            )));
        }
    } else {
        safe::check_parents(dir).map_err(err)?;
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o755)
            .create(dir)
            .map_err(err)?;
        if let Err(e) = safe::check_dir(dir) {
            // Nothing half-made is left: the directory was new.
            let _ = std::fs::remove_dir(dir);
            return Err(err(e));
        }
    }
    // Probe writability now rather than after the run.
    let probe = dir.join(".swarmrt-write-test");
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(err)?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// `runs/<scenario>-<UTC timestamp>`, with a numeric suffix if that exists already.
pub fn default_run_dir(scenario: &str) -> PathBuf {
    let stamp = time::OffsetDateTime::now_utc()
        .format(time::macros::format_description!(
            "[year][month][day]-[hour][minute][second]"
        ))
        .unwrap_or_else(|_| "now".into());
    let base = PathBuf::from("runs").join(format!("{scenario}-{stamp}"));
    let mut dir = base.clone();
    let mut i = 2;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{i}", base.display()));
        i += 1;
    }
    dir
}

/// Writes `scenario.toml`, and `init.csv` beside it when the initial state came from a
/// file, so that `swarmrt simulate DIR/scenario.toml` reruns the same run. Returns the
/// path of scenario.toml.
///
/// Each file appears whole or not at all (see [`write_whole`]): in a multi-process run the
/// supervisor writes them, the agents read them as they start, and the clock writes
/// them again (the same bytes) while they do.
pub fn write_resolved_scenario(
    dir: &Path,
    scenario: &Scenario,
    initial: &[Kinematics],
) -> io::Result<PathBuf> {
    let mut resolved = scenario.clone();
    if resolved.init.file.is_some() {
        write_whole(&dir.join("init.csv"), init::to_csv(initial).as_bytes())?;
        resolved.init.file = Some(PathBuf::from("init.csv"));
    }
    let path = dir.join("scenario.toml");
    write_whole(&path, resolved.to_toml().as_bytes())?;
    Ok(path)
}

use crate::safe::write_whole;

/// Writes a run directory step by step.
///
/// Each step's rows go out in one `write` of whole lines, so whatever kills the writer
/// (even SIGKILL) leaves only complete steps behind. A write that fails (a full disk)
/// is cut back to the last whole step, in both CSVs, and the error names the file.
pub struct RunWriter {
    dir: PathBuf,
    scenario: Scenario,
    radius: Vec<f64>,
    trajectories: File,
    /// SHA-256 of trajectories.csv's whole steps.
    hash: TrajectoryHash,
    metrics: File,
    /// The files' lengths after the last whole step.
    lengths: (u64, u64),
    line: String,
    outcome: OutcomeAcc,
    last_step: Option<u64>,
    /// What the figures will draw, when they are drawn right after the run.
    plotted: Option<Plotted>,
}

use crate::safe::named;

impl RunWriter {
    /// Writes scenario.toml (and init.csv, so the resolved scenario reruns the same
    /// run) and opens the CSVs. `dir` must exist (see [`create_run_dir`]).
    pub fn create(dir: &Path, scenario: &Scenario, initial: &[Kinematics]) -> io::Result<Self> {
        write_resolved_scenario(dir, scenario, initial)?;
        let open = |name: &str, header: &str| -> io::Result<File> {
            let path = dir.join(name);
            let mut f = safe::create(&path)?;
            f.write_all(format!("{header}\n").as_bytes())
                .map_err(|e| named(&path, e))?;
            Ok(f)
        };
        let trajectories = open("trajectories.csv", TRAJECTORIES_HEADER)?;
        let metrics = open("metrics.csv", METRICS_HEADER)?;
        Ok(RunWriter {
            hash: TrajectoryHash::new(scenario.dt),
            lengths: (
                TRAJECTORIES_HEADER.len() as u64 + 1,
                METRICS_HEADER.len() as u64 + 1,
            ),
            dir: dir.to_path_buf(),
            radius: scenario.agent_params().iter().map(|p| p.r).collect(),
            outcome: OutcomeAcc::new(scenario.steps(), scenario.dt),
            scenario: scenario.clone(),
            trajectories,
            metrics,
            line: String::new(),
            last_step: None,
            plotted: None,
        })
    }

    /// Also keeps in memory what the figures draw ([`Plotted`]), for a caller that draws
    /// them right after the run: [`RunWriter::take_plotted`].
    pub fn keep_plotted(mut self) -> Self {
        self.plotted = Some(Plotted::default());
        self
    }

    /// The plotted of the steps recorded so far, if [`RunWriter::keep_plotted`] asked for it.
    pub fn take_plotted(&mut self) -> Option<Plotted> {
        self.plotted.take()
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The scenario's step length (s).
    pub fn dt(&self) -> f64 {
        self.scenario.dt
    }

    /// Records step `step`: the live agents in ascending id order.
    pub fn step(&mut self, step: u64, agents: &[AgentRow]) -> io::Result<StepMetrics> {
        let t = step_time(step, self.scenario.dt);
        let line = &mut self.line;
        line.clear();
        for a in agents {
            schema::trajectory_line(line, step, t, a);
        }
        let m = step_metrics(agents, &self.radius);
        let mut metrics_line = String::new();
        schema::metrics_line(&mut metrics_line, step, t, &m);
        let wrote = self
            .trajectories
            .write_all(self.line.as_bytes())
            .map_err(|e| (e, "trajectories.csv"))
            .and_then(|_| {
                self.metrics
                    .write_all(metrics_line.as_bytes())
                    .map_err(|e| (e, "metrics.csv"))
            });
        if let Err((e, name)) = wrote {
            // Keep whole steps only: cut both files back to the last one.
            let _ = self.trajectories.set_len(self.lengths.0);
            let _ = self.metrics.set_len(self.lengths.1);
            return Err(named(&self.dir.join(name), e));
        }
        self.hash.add(&self.line);
        self.lengths.0 += self.line.len() as u64;
        self.lengths.1 += metrics_line.len() as u64;
        self.outcome.add(step, &m, agents);
        if let Some(plotted) = &mut self.plotted {
            plotted.add(step, t, agents, &m);
        }
        self.last_step = Some(step);
        Ok(m)
    }

    /// Flushes the CSVs and writes summary.json.
    pub fn finish(mut self, end: RunEnd) -> io::Result<Summary> {
        self.trajectories.flush()?;
        self.metrics.flush()?;
        let s = &self.scenario;
        let summary = Summary {
            scenario: s.name.clone(),
            engine: end.engine,
            controller: end.controller,
            controller_params: s.controller.clone(),
            completed: end.completed,
            agents: s.agents,
            steps: s.steps(),
            last_step: self.last_step,
            dt: s.dt,
            seed: s.seed,
            outcome: self.outcome.outcome(),
            trajectory_sha256: self.hash.finish(),
            process: end.process,
            fault: end.fault,
            machine: crate::summary::Machine::this(),
            journal: None,
            replay: None,
            margin: None,
        };
        write_summary(&self.dir, &summary).map_err(|e| named(&self.dir.join("summary.json"), e))?;
        Ok(summary)
    }
}

/// The `trajectory_sha256` of rows, as [`RunWriter`] would write them, without writing
/// them: for a run that checks that its journal replays to its own trajectory.
pub struct TrajectoryHash {
    dt: f64,
    hash: Sha256,
    line: String,
}

impl TrajectoryHash {
    pub fn new(dt: f64) -> Self {
        let mut hash = Sha256::new();
        hash.update(format!("{TRAJECTORIES_HEADER}\n").as_bytes());
        TrajectoryHash {
            dt,
            hash,
            line: String::new(),
        }
    }

    /// Adds the rows of `step`.
    pub fn step(&mut self, step: u64, agents: &[AgentRow]) {
        let t = step_time(step, self.dt);
        self.line.clear();
        for a in agents {
            schema::trajectory_line(&mut self.line, step, t, a);
        }
        self.hash.update(self.line.as_bytes());
    }

    /// Adds lines of trajectories.csv as written.
    fn add(&mut self, lines: &str) {
        self.hash.update(lines.as_bytes());
    }

    /// The digest, as summary.json writes it.
    pub fn finish(self) -> String {
        hex(&self.hash.finalize())
    }
}

/// How a run ended, for its summary.
#[derive(Clone, Debug)]
pub struct RunEnd {
    /// `simulate` or `run <mode>`.
    pub engine: String,
    pub controller: String,
    pub completed: bool,
    pub process: Option<ProcessReport>,
    /// Why the run ended early, if it did.
    pub fault: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The race that once lost an agent: readers of scenario.toml while it is rewritten.
    #[test]
    fn a_reader_never_sees_a_torn_scenario_file() {
        let dir = tempfile::tempdir().unwrap();
        let scenario = Scenario::load("perturbed-fda").unwrap();
        let initial = init::initial_state(&scenario).unwrap();
        let path = write_resolved_scenario(dir.path(), &scenario, &initial).unwrap();
        let done = std::sync::atomic::AtomicBool::new(false);
        std::thread::scope(|s| {
            let reader = s.spawn(|| {
                let mut reads = 0u32;
                while !done.load(std::sync::atomic::Ordering::Relaxed) || reads < 100 {
                    let text = std::fs::read_to_string(&path).unwrap();
                    Scenario::from_toml(&text, "scenario.toml")
                        .unwrap_or_else(|e| panic!("read {reads}: {e} in {text:?}"));
                    reads += 1;
                }
            });
            for _ in 0..2000 {
                write_resolved_scenario(dir.path(), &scenario, &initial).unwrap();
            }
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            reader.join().unwrap();
        });
        // No temporary file is left beside it.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["scenario.toml"]);
    }
}
