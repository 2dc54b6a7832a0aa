//! A run directory read for the page: its files turned into [`Meta`] (the page's JSON)
//! and the packed block of positions, speeds and statuses.

use std::collections::BTreeMap;
use std::path::Path;

use swarmrt_protocol::journal::{Journal, Record};
use swarmrt_record::misses::MissKind;
use swarmrt_record::{read_summary, Summary};

pub use crate::meta::*;
use crate::pack::{pack, Frame, Packed, Scale};
use crate::status::{Status, Tracker};
use crate::ViewError;
/// A run, ready to be written as a page.
pub struct RunView {
    pub meta: Meta,
    pub packed: Packed,
}
/// Reads run directory `dir`; `summary_lines` is the summary as `swarmrt` prints it.
pub fn load(dir: &Path, summary_lines: &str) -> Result<RunView, ViewError> {
    if !dir.join("summary.json").is_file() {
        return Err(ViewError::NotARun(dir.to_path_buf()));
    }
    let summary = read_summary(dir)?;
    let trajectories = dir.join("trajectories.csv");
    if !trajectories.is_file() {
        return Err(ViewError::NoTrajectories(dir.to_path_buf()));
    }
    let n = summary.agents;
    let rows = swarmrt_record::schema::read_trajectories(&trajectories)?;
    let frames = frames(&rows, n, &trajectories)?;
    if frames.is_empty() {
        return Err(ViewError::NoTrajectories(dir.to_path_buf()));
    }
    let (tracker, misses) = tracker(dir, &summary)?;
    let status: Vec<Vec<u8>> = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let rows: Vec<bool> = f.iter().map(Option::is_some).collect();
            tracker.row(k as u64, &rows)
        })
        .collect();
    let packed = pack(&frames, &status, n);
    let meta = meta(
        dir,
        &summary,
        summary_lines,
        &frames,
        misses,
        packed.scale.clone(),
    )?;
    Ok(RunView { meta, packed })
}

/// trajectories.csv's rows (of `file`) as one frame per step of `n` agents: each agent's
/// position and speed, `None` where the step has no row of it.
pub fn frames(
    rows: &[swarmrt_record::schema::TrajectoryRow],
    n: usize,
    file: &Path,
) -> Result<Vec<Frame>, ViewError> {
    let mut frames: Vec<Frame> = Vec::new();
    for row in rows {
        let (k, id) = (row.step as usize, row.id as usize);
        if id >= n {
            return Err(ViewError::Data(format!(
                "{}: step {k}: agent {id} is not below the run's {n} agents",
                file.display()
            )));
        }
        if k >= frames.len() {
            frames.resize_with(k + 1, || vec![None; n]);
        }
        let v = (row.vx * row.vx + row.vy * row.vy + row.vz * row.vz).sqrt();
        frames[k][id] = Some(([row.px, row.py, row.pz], v));
    }
    Ok(frames)
}

/// The statuses' tracker, fed events.jsonl, misses.csv and journal.txt; and the late
/// states.
fn tracker(dir: &Path, summary: &Summary) -> Result<(Tracker, Vec<MissMark>), ViewError> {
    let mut tracker = Tracker::new(summary.agents, summary.dt);
    for e in swarmrt_record::event::read_events(&dir.join("events.jsonl"))? {
        tracker.event(&e.event);
    }
    let mut marks = Vec::new();
    let misses = dir.join("misses.csv");
    if misses.is_file() {
        for m in swarmrt_record::misses::read_misses(&misses).map_err(ViewError::Data)? {
            if m.kind == MissKind::State {
                tracker.late(m.step, m.agent);
                marks.push(MissMark {
                    step: m.step,
                    agent: m.agent,
                    cause: m.cause.name(),
                    late_ms: m.late_ms,
                });
            }
        }
    }
    let journal = dir.join("journal.txt");
    if journal.is_file() {
        let text = std::fs::read_to_string(&journal)
            .map_err(|e| ViewError::Data(format!("{}: {e}", journal.display())))?;
        let journal = Journal::parse(&text)
            .map_err(|e| ViewError::Data(format!("{}: {e}", journal.display())))?;
        for r in &journal.records {
            if let Record::Entry { tick, agent, step } = *r {
                if step.is_none_or(|s| s < tick) {
                    tracker.stale(tick, agent as usize);
                }
            }
        }
    }
    Ok((tracker, marks))
}

fn meta(
    dir: &Path,
    summary: &Summary,
    summary_lines: &str,
    frames: &[Frame],
    misses: Vec<MissMark>,
    scale: Scale,
) -> Result<Meta, ViewError> {
    let scenario_text = std::fs::read_to_string(dir.join("scenario.toml")).unwrap_or_default();
    let r = swarmrt_scenario::Scenario::from_file(&dir.join("scenario.toml"))
        .map(|s| s.params.r)
        .unwrap_or(swarmrt_agents::AgentParams::PAPER_FDA.r);
    let metrics = swarmrt_record::schema::read_metrics(&dir.join("metrics.csv"))?;
    let mut gamma = vec![None; frames.len()];
    for m in &metrics {
        if let Some(g) = gamma.get_mut(m.step as usize) {
            *g = m.gamma.is_finite().then_some(m.gamma);
        }
    }
    let budget_ms = summary
        .process
        .as_ref()
        .map_or(summary.dt * 1e3, |p| p.latency.budget_us / 1e3);
    let latency = match swarmrt_record::hlog::read_intervals(&dir.join("latency/step.hlog")) {
        Ok(iv) => iv.iter().map(Interval::from).collect(),
        Err(_) => Vec::new(),
    };
    let mut late: BTreeMap<u64, BTreeMap<&'static str, u32>> = BTreeMap::new();
    for m in &misses {
        let second = (m.step as f64 * summary.dt).floor() as u64;
        *late.entry(second).or_default().entry(m.cause).or_default() += 1;
    }
    let markers = swarmrt_record::event::read_events(&dir.join("events.jsonl"))?
        .iter()
        .filter_map(|e| marker(&e.event))
        .collect();
    Ok(Meta {
        name: dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        engine: summary.engine.clone(),
        controller: summary.controller.clone(),
        agents: summary.agents,
        steps: frames.len(),
        dt: summary.dt,
        r,
        budget_ms,
        scale,
        summary: summary_lines.lines().map(str::to_string).collect(),
        scenario: scenario_text,
        gamma,
        path: path_so_far(frames),
        rows: frames
            .iter()
            .map(|f| f.iter().filter(|a| a.is_some()).count() as u32)
            .collect(),
        latency,
        late: late
            .into_iter()
            .map(|(t, causes)| LateBin { t, causes })
            .collect(),
        markers,
        misses,
        agent_stats: agent_stats(dir, summary.agents),
        statuses: Status::ALL.iter().map(|s| (*s as u8, s.name())).collect(),
        live: false,
    })
}
/// S up to each step: the centroid of the agents with a row at both k and k + 1 moves
/// by ‖c_A[k+1] − c_A[k]‖ (docs/model.md, Metrics).
pub fn path_so_far(frames: &[Frame]) -> Vec<f64> {
    let mut out = Vec::with_capacity(frames.len());
    let mut s = 0.0;
    out.push(0.0);
    for w in frames.windows(2) {
        let (mut a, mut b, mut n) = ([0.0; 3], [0.0; 3], 0.0);
        for (x, y) in w[0].iter().zip(&w[1]) {
            if let (Some((p, _)), Some((q, _))) = (x, y) {
                for i in 0..3 {
                    a[i] += p[i];
                    b[i] += q[i];
                }
                n += 1.0;
            }
        }
        if n > 0.0 {
            let d: f64 = (0..3)
                .map(|i| ((b[i] - a[i]) / n).powi(2))
                .sum::<f64>()
                .sqrt();
            if d.is_finite() {
                s += d;
            }
        }
        out.push(s);
    }
    out.truncate(frames.len());
    out
}

/// latency/agents.csv's response p99 and misses per agent (none for `simulate`).
fn agent_stats(dir: &Path, agents: usize) -> Vec<AgentStat> {
    #[derive(serde::Deserialize)]
    struct Row {
        id: usize,
        response_p99_us: f64,
        misses: u64,
    }
    let mut out: Vec<AgentStat> = (0..agents)
        .map(|id| AgentStat {
            id,
            response_p99_ms: None,
            misses: 0,
        })
        .collect();
    if let Ok(mut r) = csv::Reader::from_path(dir.join("latency/agents.csv")) {
        for row in r.deserialize::<Row>().flatten() {
            if let Some(a) = out.get_mut(row.id) {
                a.response_p99_ms = Some(row.response_p99_us / 1e3);
                a.misses = row.misses;
            }
        }
    }
    out
}
