//! The page's data besides the swarm itself: [`Meta`], one JSON object in the page, and
//! its parts (the timeline's intervals, late states, markers; each agent's figures).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::pack::Scale;
use crate::status::Status;

/// What the page shows besides the swarm itself: one JSON object in the page.
#[derive(Clone, Debug, Serialize)]
pub struct Meta {
    pub name: String,
    pub engine: String,
    pub controller: String,
    pub agents: usize,
    /// Recorded steps (frames), 0..steps.
    pub steps: usize,
    pub dt: f64,
    /// The interaction radius r (m): whom the page calls a neighbour.
    pub r: f64,
    pub budget_ms: f64,
    pub scale: Scale,
    /// The printed summary, line by line.
    pub summary: Vec<String>,
    /// scenario.toml as the run resolved it.
    pub scenario: String,
    /// γ per step (null where it has no value).
    pub gamma: Vec<Option<f64>>,
    /// S so far per step: the centroid path length up to that step (docs/model.md).
    pub path: Vec<f64>,
    /// Agents with a row per step.
    pub rows: Vec<u32>,
    /// The step latency per interval of latency/step.hlog.
    pub latency: Vec<Interval>,
    /// Late states per second of sim time, by cause.
    pub late: Vec<LateBin>,
    pub markers: Vec<Marker>,
    /// Every late state: where a click on the timeline can jump.
    pub misses: Vec<MissMark>,
    pub agent_stats: Vec<AgentStat>,
    /// Status code → its name, for the legend.
    pub statuses: Vec<(u8, &'static str)>,
    pub live: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Interval {
    /// Start (s, from the run's start) and length (s).
    pub t: f64,
    pub len: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl From<&swarmrt_record::hlog::IntervalStats> for Interval {
    fn from(i: &swarmrt_record::hlog::IntervalStats) -> Self {
        Interval {
            t: i.start_s,
            len: i.length_s,
            p99_ms: i.p99_ns as f64 / 1e6,
            max_ms: i.max_ns as f64 / 1e6,
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct LateBin {
    /// The second [t, t + 1) of sim time.
    pub t: u64,
    pub causes: BTreeMap<&'static str, u32>,
}

/// A fault or a change of the roster, at its step.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Marker {
    pub step: u64,
    /// kill, death, respawn, rejoin, freeze, thaw, slow, stall, law_error, break, faulty.
    pub kind: &'static str,
    pub agent: Option<usize>,
    pub text: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct MissMark {
    pub step: u64,
    pub agent: usize,
    pub cause: &'static str,
    pub late_ms: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct AgentStat {
    pub id: usize,
    pub response_p99_ms: Option<f64>,
    pub misses: u64,
}

/// The marker of an event, if the timeline shows it.
pub fn marker(event: &swarmrt_record::Event) -> Option<Marker> {
    if let swarmrt_record::Event::Break { rule, step, why } = event {
        return Some(Marker {
            step: *step,
            kind: "break",
            agent: None,
            text: format!("break on {rule}: {why}"),
        });
    }
    let (step, kind, agent, text) = agent_marker(event)?;
    Some(Marker {
        step,
        kind,
        agent: Some(agent),
        text,
    })
}

/// An event of one agent that the timeline shows: its step, kind, agent and text.
fn agent_marker(event: &swarmrt_record::Event) -> Option<(u64, &'static str, usize, String)> {
    use swarmrt_record::Event as E;
    Some(match event {
        E::Kill { agent, step, .. } => (*step, "kill", *agent, format!("agent {agent} killed")),
        E::DeathDetected {
            agent,
            step,
            detected_by,
            ..
        } => {
            let by = serde_json::to_value(detected_by)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default();
            (
                *step,
                "death",
                *agent,
                format!("agent {agent} left the roster ({by})"),
            )
        }
        E::Respawn { agent, step, pid } => (
            *step,
            "respawn",
            *agent,
            format!("agent {agent} respawned (pid {pid})"),
        ),
        E::Rejoin { agent, step, .. } => {
            (*step, "rejoin", *agent, format!("agent {agent} rejoined"))
        }
        E::Freeze {
            agent,
            step,
            duration_ms,
        } => (
            *step,
            "freeze",
            *agent,
            format!("agent {agent} frozen for {duration_ms} ms"),
        ),
        E::Thaw { agent, step } => (*step, "thaw", *agent, format!("agent {agent} thawed")),
        E::Slow {
            agent,
            step,
            steps,
            extra_ms,
        } => (
            *step,
            "slow",
            *agent,
            format!("agent {agent} slow: +{extra_ms} ms for {steps} steps"),
        ),
        E::Stall {
            agent,
            step,
            waited_ms,
        } => (
            *step,
            "stall",
            *agent,
            format!("agent {agent} stalled ({waited_ms} ms silent)"),
        ),
        E::LawError { agent, step, .. } => (
            *step,
            "law_error",
            *agent,
            format!("agent {agent}: its law failed"),
        ),
        E::Faulty { agent, step, .. } => (
            *step,
            "faulty",
            *agent,
            format!("agent {agent}: a non-finite state"),
        ),
        _ => return None,
    })
}

/// What a live run knows of itself before its first step.
pub struct LiveRun<'a> {
    pub name: &'a str,
    pub engine: &'a str,
    pub controller: &'a str,
    pub agents: usize,
    /// Steps planned (K + 1 frames).
    pub steps: usize,
    pub dt: f64,
    pub r: f64,
    pub budget_ms: f64,
    pub scenario: String,
}

impl Meta {
    /// The page's data before a live run's first step: the rest comes from `/feed`.
    pub fn live(run: LiveRun) -> Meta {
        Meta {
            name: run.name.to_string(),
            engine: run.engine.to_string(),
            controller: run.controller.to_string(),
            agents: run.agents,
            steps: run.steps,
            dt: run.dt,
            r: run.r,
            budget_ms: run.budget_ms,
            scale: Scale {
                min: [0.0; 3],
                step: [1.0; 3],
                speed_step: 1.0,
            },
            summary: vec![format!(
                "a live run: its summary is printed, and its page is written by `swarmrt view`, when it ends"
            )],
            scenario: run.scenario,
            gamma: Vec::new(),
            path: Vec::new(),
            rows: Vec::new(),
            latency: Vec::new(),
            late: Vec::new(),
            markers: Vec::new(),
            misses: Vec::new(),
            agent_stats: Vec::new(),
            statuses: Status::ALL.iter().map(|s| (*s as u8, s.name())).collect(),
            live: true,
        }
    }
}
