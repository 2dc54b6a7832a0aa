//! The run directory: the files every engine writes, in the formats of model.md.
//!
//! [`RunWriter`] is fed one step at a time and writes trajectories.csv and metrics.csv
//! as it goes (through buffers, hashing the trajectory bytes on the way), so an
//! interrupted run keeps every completed step, and finishing costs nothing extra.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::InputError;
use crate::init;
use crate::metrics::{step_metrics, AgentFrame, Outcome, OutcomeAcc, StepMetrics};
use crate::scenario::Scenario;
use swarmrt_agents::Kinematics;

pub const TRAJECTORIES_HEADER: &str = "step,t,id,px,py,pz,vx,vy,vz,ux,uy,uz";
pub const METRICS_HEADER: &str = "step,t,gamma,dmin,dmean,dmax,cx,cy,cz";

/// summary.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    /// Which engine ran it: `simulate`, or `run` with its mode.
    pub engine: String,
    /// False when the run was interrupted (Ctrl-C) or lost its clock.
    pub completed: bool,
    pub agents: usize,
    /// K: the last step index (the run has K + 1 recorded steps when complete).
    pub steps: u64,
    /// The last step actually recorded.
    pub last_step: Option<u64>,
    pub dt: f64,
    pub seed: u64,
    #[serde(flatten)]
    pub outcome: Outcome,
    pub trajectory_sha256: String,
    /// Engine-specific sections (latency, faults, ...).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Creates `dir` (and parents). An existing non-empty directory is refused so that a
/// run never mixes its files with another's.
pub fn create_run_dir(dir: &Path) -> Result<(), InputError> {
    let err = |source| InputError::OutputDir {
        path: dir.to_path_buf(),
        source,
    };
    if dir.exists() {
        if !dir.is_dir() {
            return Err(err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                "exists and is not a directory",
            )));
        }
        if std::fs::read_dir(dir).map_err(err)?.next().is_some() {
            return Err(err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                "exists and is not empty (choose another --out)",
            )));
        }
    }
    std::fs::create_dir_all(dir).map_err(err)?;
    // Probe writability now rather than after the run.
    let probe = dir.join(".swarmrt-write-test");
    File::create(&probe).map_err(err)?;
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
pub fn write_resolved_scenario(
    dir: &Path,
    scenario: &Scenario,
    initial: &[Kinematics],
) -> io::Result<PathBuf> {
    let mut resolved = scenario.clone();
    if resolved.init.file.is_some() {
        std::fs::write(dir.join("init.csv"), init::to_csv(initial))?;
        resolved.init.file = Some(PathBuf::from("init.csv"));
    }
    let path = dir.join("scenario.toml");
    std::fs::write(&path, resolved.to_toml())?;
    Ok(path)
}

/// A writer that hashes what passes through it.
struct Hashing<W> {
    inner: W,
    hash: Sha256,
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hash.update(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Writes a run directory step by step.
///
/// Each step's rows go out in one `write` of whole lines, so whatever kills the writer
/// (even SIGKILL) leaves only complete steps behind.
pub struct RunWriter {
    dir: PathBuf,
    scenario: Scenario,
    radius: Vec<f64>,
    trajectories: Hashing<File>,
    metrics: File,
    line: String,
    outcome: OutcomeAcc,
    last_step: Option<u64>,
}

impl RunWriter {
    /// Writes scenario.toml (and init.csv, so the resolved scenario reruns the same
    /// run) and opens the CSVs. `dir` must exist (see [`create_run_dir`]).
    pub fn create(dir: &Path, scenario: &Scenario, initial: &[Kinematics]) -> io::Result<Self> {
        write_resolved_scenario(dir, scenario, initial)?;
        let mut trajectories = Hashing {
            inner: File::create(dir.join("trajectories.csv"))?,
            hash: Sha256::new(),
        };
        trajectories.write_all(format!("{TRAJECTORIES_HEADER}\n").as_bytes())?;
        let mut metrics = File::create(dir.join("metrics.csv"))?;
        metrics.write_all(format!("{METRICS_HEADER}\n").as_bytes())?;
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            radius: scenario.agent_params().iter().map(|p| p.r).collect(),
            outcome: OutcomeAcc::new(scenario.steps(), scenario.dt),
            scenario: scenario.clone(),
            trajectories,
            metrics,
            line: String::new(),
            last_step: None,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records step `step`: the live agents in ascending id order.
    pub fn step(&mut self, step: u64, agents: &[AgentFrame]) -> io::Result<StepMetrics> {
        use std::fmt::Write as _;
        let t = step as f64 * self.scenario.dt;
        let line = &mut self.line;
        line.clear();
        for a in agents {
            let _ = writeln!(
                line,
                "{step},{t},{},{},{},{},{},{},{},{},{},{}",
                a.id, a.p.x, a.p.y, a.p.z, a.v.x, a.v.y, a.v.z, a.u.x, a.u.y, a.u.z
            );
        }
        self.trajectories.write_all(line.as_bytes())?;
        let m = step_metrics(agents, &self.radius);
        line.clear();
        let _ = writeln!(
            line,
            "{step},{t},{},{},{},{},{},{},{}",
            m.gamma, m.dmin, m.dmean, m.dmax, m.centroid.x, m.centroid.y, m.centroid.z
        );
        self.metrics.write_all(line.as_bytes())?;
        self.outcome.add(step, &m);
        self.last_step = Some(step);
        Ok(m)
    }

    /// The figures so far.
    pub fn outcome(&self) -> Outcome {
        self.outcome.outcome()
    }

    /// Flushes the CSVs and writes summary.json.
    pub fn finish(
        mut self,
        engine: &str,
        completed: bool,
        extra: serde_json::Map<String, serde_json::Value>,
    ) -> io::Result<Summary> {
        self.trajectories.flush()?;
        self.metrics.flush()?;
        let s = &self.scenario;
        let summary = Summary {
            scenario: s.name.clone(),
            engine: engine.to_string(),
            completed,
            agents: s.agents,
            steps: s.steps(),
            last_step: self.last_step,
            dt: s.dt,
            seed: s.seed,
            outcome: self.outcome.outcome(),
            trajectory_sha256: hex(&self.trajectories.hash.finalize_reset()),
            extra,
        };
        write_summary(&self.dir, &summary)?;
        Ok(summary)
    }
}

/// Writes `summary.json` atomically (write, then rename), so a reader never sees half.
pub fn write_summary(dir: &Path, summary: &Summary) -> io::Result<()> {
    let tmp = dir.join(".summary.json.tmp");
    let mut text = serde_json::to_string_pretty(summary).map_err(io::Error::other)?;
    text.push('\n');
    std::fs::write(&tmp, text)?;
    std::fs::rename(tmp, dir.join("summary.json"))
}

/// Rebuilds summary.json from the run files of a run whose clock died before writing
/// it: every complete step of trajectories.csv and metrics.csv counts, and a torn last
/// line (if any) is cut off first.
pub fn recover_summary(
    dir: &Path,
    scenario: &Scenario,
    engine: &str,
    fault: &str,
) -> io::Result<Summary> {
    let mut outcome = OutcomeAcc::new(scenario.steps(), scenario.dt);
    let mut last_step = None;
    for name in ["trajectories.csv", "metrics.csv"] {
        let path = dir.join(name);
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        if !text.is_empty() && !text.ends_with('\n') {
            let keep = text.rfind('\n').map_or(0, |i| i + 1);
            std::fs::write(&path, &text[..keep])?;
        }
    }
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap_or_default();
    for line in metrics.lines().skip(1) {
        let f: Vec<f64> = line.split(',').filter_map(|x| x.parse().ok()).collect();
        if f.len() == 9 {
            let step = f[0] as u64;
            outcome.add(
                step,
                &StepMetrics {
                    gamma: f[2],
                    dmin: f[3],
                    dmean: f[4],
                    dmax: f[5],
                    centroid: swarmrt_agents::DVec3::new(f[6], f[7], f[8]),
                },
            );
            last_step = Some(step);
        }
    }
    let bytes = std::fs::read(dir.join("trajectories.csv")).unwrap_or_default();
    let mut extra = serde_json::Map::new();
    extra.insert("fault".into(), serde_json::Value::String(fault.to_string()));
    let summary = Summary {
        scenario: scenario.name.clone(),
        engine: engine.to_string(),
        completed: false,
        agents: scenario.agents,
        steps: scenario.steps(),
        last_step,
        dt: scenario.dt,
        seed: scenario.seed,
        outcome: outcome.outcome(),
        trajectory_sha256: hex(&Sha256::digest(&bytes)),
        extra,
    };
    write_summary(dir, &summary)?;
    Ok(summary)
}

/// Reads a run directory's summary.json.
pub fn read_summary(dir: &Path) -> Result<Summary, InputError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|source| InputError::Read {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| InputError::Parse {
        file: path.display().to_string(),
        message: e.to_string(),
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
