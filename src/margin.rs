//! `swarmrt margin`: a scenario's critical delay, predicted from its law's linearisation
//! at an equilibrium (the pure method is the `swarmrt-margin` crate).
//!
//! The equilibrium is the end of the scenario's *nominal* run, made here on the
//! in-process engine: the same law, agents, parameters, reading and initial state, with
//! no delay, no noise and no faults ([`predict_nominal`]). A user may give the
//! equilibrium instead, as an initial-state CSV file ([`from_file`]).

use std::collections::VecDeque;
use std::path::Path;

use serde::Serialize;
use swarmrt_agents::{ControllerFactory, DVec3, Kinematics};
use swarmrt_margin::{
    critical_delay, linearise, steady_controls, unsteadiness, Margin, MarginError, Point, Search,
};
use swarmrt_record::metrics::step_metrics;
use swarmrt_record::{AgentRow, MarginReport, Summary};
use swarmrt_runtime::engine::Engine;
use swarmrt_scenario::{init, InputError, Scenario};

/// The fastest an agent's control may change at an equilibrium, per second, as a
/// fraction of u_max.
pub const SETTLED: f64 = 0.02;

/// How many times T the nominal run may go on to settle.
pub const EXTEND: u64 = 4;

/// Where the equilibrium came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Source {
    /// The end of the run with delay `tau` (0: the nominal run), at `t` seconds.
    Nominal { t: f64, tau: f64 },
    /// An initial-state file.
    File { path: String },
}

/// The state a law is linearised at.
#[derive(Clone, Debug)]
pub struct Equilibrium {
    pub state: Vec<Kinematics>,
    /// The states its perceived samples carry, when a delay makes them older.
    pub seen: Option<Vec<Kinematics>>,
    /// The samples' age (steps).
    pub age: u32,
    /// The controls its samples carry (ũ): each agent's last.
    pub controls: Vec<DVec3>,
    /// The step the law is told it is at.
    pub step: u64,
    pub source: Source,
}

/// What `swarmrt margin` found, for the printed report and `margin.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub scenario: String,
    pub controller: String,
    pub agents: usize,
    pub dt: f64,
    pub reading: swarmrt_agents::Reading,
    pub equilibrium: Source,
    /// γ of the equilibrium (its alignment).
    pub gamma: f64,
    /// The mean speed there (m/s).
    pub speed: f64,
    /// The largest control there (m/s²).
    pub largest_control: f64,
    /// Calls of the law's control to linearise it.
    pub evaluations: usize,
    /// The largest gap between the two one-sided slopes, relative (smoothness check).
    pub roughness: f64,
    /// τ_c in seconds; `None`: no crossing below the searched range.
    pub tau_c: Option<f64>,
    /// The searched range of delays (s).
    pub max_delay: f64,
    pub margin: Margin,
}

impl Prediction {
    /// The delay's ratio to the critical delay (0 when stable for every delay searched).
    pub fn ratio(&self, tau: f64) -> Option<f64> {
        self.tau_c.map(|c| tau / c)
    }
}

/// The scenario's run for an equilibrium: every agent's delay `tau`, no noise, no faults.
fn steady_scenario(scenario: &Scenario, tau: f64) -> Scenario {
    let mut s = scenario.clone();
    s.params.tau = tau;
    for o in &mut s.overrides {
        o.tau = None;
    }
    s.noise = None;
    s.kills.clear();
    s.faults.clear();
    s
}

/// The critical delay of `scenario`'s law at the end of its nominal run (no delay,
/// noise or faults), searched up to `max_delay` s.
pub fn predict_nominal(
    scenario: &Scenario,
    law: &ControllerFactory,
    max_delay: f64,
) -> Result<Prediction, InputError> {
    predict_steady(scenario, law, 0.0, max_delay)
}

/// The critical delay of `scenario`'s law at the steady state its run reaches with
/// every agent's delay `tau` (0: the nominal run), without noise or faults.
///
/// From T on, the first step that is steady (no agent's control changing by more than
/// [`SETTLED`] of u_max per second) is the equilibrium. If the law is not
/// differentiable there (a neighbour at the edge of its radius: the flock's neighbour
/// sets still switch now and then), the run goes on to the next steady step, up to
/// [`EXTEND`] times T. With a delay d the samples perceived there are those of step
/// k − d, which sit d·dt·v behind the moving flock: the law is linearised at them.
pub fn predict_steady(
    scenario: &Scenario,
    law: &ControllerFactory,
    tau: f64,
    max_delay: f64,
) -> Result<Prediction, InputError> {
    check_range(scenario, max_delay)?;
    let s = steady_scenario(scenario, tau);
    let d = s.params.delay_steps(s.dt) as usize;
    let initial = init::initial_state(&s)?;
    let mut engine = Engine::new(&s, initial.clone(), law).threads(1);
    let params = s.agent_params();
    let values: Vec<_> = (0..s.agents).map(|i| s.controller_values(i)).collect();
    let steps = s.steps();
    let limit = settled(&s);
    let mut history = History::new(d, initial);
    let mut last: Option<String> = None;
    for k in 0..=steps * EXTEND {
        engine.step(k);
        let controls: Vec<DVec3> = engine.advance(k).iter().map(|f| f.u).collect();
        if controls.len() != s.agents {
            return Err(InputError::Other(format!(
                "margin: agent {} left the run at step {k} (a law error)",
                engine.take_law_errors().first().map_or(0, |f| f.agent)
            )));
        }
        history.push(engine.state().to_vec(), controls);
        if k < steps {
            continue;
        }
        let (seen, carried) = history.perceived();
        let at = Point {
            state: engine.state(),
            params: &params,
            values: &values,
            controls: carried,
            seen: Some(seen),
            age: d as u32,
            reading: s.reading,
            dt: s.dt,
            step: k + 1,
            settled: limit,
        };
        let (agent, change, _) = unsteadiness(law, at, &mut 0).map_err(input)?;
        if change > limit {
            last = Some(format!(
                "agent {agent}'s control still changes by {change:.3e} m/s² in a step (a steady state: at most {limit:.1e}, {SETTLED} of u_max per second)"
            ));
            continue;
        }
        let eq = Equilibrium {
            state: engine.state().to_vec(),
            seen: Some(seen.to_vec()),
            age: d as u32,
            controls: carried.to_vec(),
            step: k + 1,
            source: Source::Nominal {
                t: (k + 1) as f64 * s.dt,
                tau,
            },
        };
        match predict(scenario, law, &eq, max_delay) {
            Err(e @ MarginError::NotDifferentiable { .. }) => last = Some(e.to_string()),
            other => return other.map_err(input),
        }
    }
    let with = if tau > 0.0 {
        format!("delay {tau} s")
    } else {
        "no delay".into()
    };
    Err(InputError::Other(format!(
        "margin: no equilibrium: the run with {with} (and no noise or faults) has no steady, smooth step from {} s to {:.0} s: {}; give one with --equilibrium FILE",
        scenario.duration,
        (steps * EXTEND + 1) as f64 * s.dt,
        last.unwrap_or_default(),
    )))
}

/// The states x[m] and controls u[m] of a run's last d + 2 steps: what a delay of d
/// steps has its agents perceive.
struct History {
    d: usize,
    states: VecDeque<Vec<Kinematics>>,
    applied: VecDeque<Vec<DVec3>>,
}

impl History {
    fn new(d: usize, initial: Vec<Kinematics>) -> Self {
        History {
            d,
            states: VecDeque::from([initial]),
            applied: VecDeque::new(),
        }
    }

    /// x[k + 1] and u[k], after step k.
    fn push(&mut self, state: Vec<Kinematics>, controls: Vec<DVec3>) {
        self.states.push_back(state);
        self.applied.push_back(controls);
        while self.states.len() > self.d + 2 {
            self.states.pop_front();
            self.applied.pop_front();
        }
    }

    /// Step k + 1's perception: the samples of step k + 1 − d, carrying u[k − d].
    fn perceived(&self) -> (&[Kinematics], &[DVec3]) {
        (
            &self.states[self.states.len() - 1 - self.d],
            &self.applied[self.applied.len() - 1 - self.d],
        )
    }
}

/// `max_delay` as a number of steps the search can take.
pub fn check_range(scenario: &Scenario, max_delay: f64) -> Result<(), InputError> {
    let steps = max_delay / scenario.dt;
    let limit = swarmrt_margin::search::MAX_DELAY_STEPS;
    if steps > 0.0 && steps <= limit as f64 {
        return Ok(());
    }
    Err(input(MarginError::DelayRange {
        max_delay,
        steps,
        limit,
    }))
}

/// The most an agent's control may change in one step at an equilibrium (m/s²).
fn settled(s: &Scenario) -> f64 {
    let u_max = s
        .agent_params()
        .iter()
        .map(|p| p.u_max)
        .fold(f64::INFINITY, f64::min);
    SETTLED * u_max * s.dt
}

/// The equilibrium in an initial-state CSV file, with the steady controls there.
pub fn from_file(
    scenario: &Scenario,
    law: &ControllerFactory,
    path: &Path,
) -> Result<Equilibrium, InputError> {
    let state = init::read_csv(path, scenario.agents)?;
    let params = scenario.agent_params();
    let values: Vec<_> = (0..scenario.agents)
        .map(|i| scenario.controller_values(i))
        .collect();
    let zero = vec![DVec3::ZERO; state.len()];
    let at = Point {
        state: &state,
        params: &params,
        values: &values,
        controls: &zero,
        seen: None,
        age: 0,
        reading: scenario.reading,
        dt: scenario.dt,
        step: 0,
        settled: settled(scenario),
    };
    let controls = steady_controls(law, at).map_err(input)?.ok_or_else(|| {
        InputError::Other(format!(
            "margin: --equilibrium {}: not an equilibrium: the controls there have no fixed point (each agent's control as the others' last)",
            path.display()
        ))
    })?;
    Ok(Equilibrium {
        state,
        seen: None,
        age: 0,
        controls,
        step: 0,
        source: Source::File {
            path: path.display().to_string(),
        },
    })
}

/// The critical delay of `scenario`'s law at `eq`, searched up to `max_delay` s (which
/// [`check_range`] has checked).
pub fn predict(
    scenario: &Scenario,
    law: &ControllerFactory,
    eq: &Equilibrium,
    max_delay: f64,
) -> Result<Prediction, MarginError> {
    let steps = max_delay / scenario.dt;
    let params = scenario.agent_params();
    let values: Vec<_> = (0..scenario.agents)
        .map(|i| scenario.controller_values(i))
        .collect();
    let settled = settled(scenario);
    let at = Point {
        state: &eq.state,
        params: &params,
        values: &values,
        controls: &eq.controls,
        seen: eq.seen.as_deref(),
        age: eq.age,
        reading: scenario.reading,
        dt: scenario.dt,
        step: eq.step,
        settled,
    };
    let lin = linearise(law, at)?;
    let search = Search {
        max_delay_steps: steps,
        ..Search::default()
    };
    let margin = critical_delay(&lin, search)?;
    let frames: Vec<AgentRow> = eq
        .state
        .iter()
        .enumerate()
        .map(|(i, k)| AgentRow {
            id: i as u32,
            p: k.p,
            v: k.v,
            u: DVec3::ZERO,
        })
        .collect();
    let radius: Vec<f64> = params.iter().map(|p| p.r).collect();
    let n = eq.state.len().max(1) as f64;
    Ok(Prediction {
        scenario: scenario.name.clone(),
        controller: law.name().to_string(),
        agents: scenario.agents,
        dt: scenario.dt,
        reading: scenario.reading,
        equilibrium: eq.source.clone(),
        gamma: step_metrics(&frames, &radius).gamma,
        speed: eq.state.iter().map(|k| k.v.length()).sum::<f64>() / n,
        largest_control: lin.control.iter().map(|u| u.length()).fold(0.0, f64::max),
        evaluations: lin.evaluations,
        roughness: lin.roughness,
        tau_c: margin
            .critical
            .as_ref()
            .map(|c| c.delay_steps * scenario.dt),
        max_delay,
        margin,
    })
}

pub(crate) fn input(e: MarginError) -> InputError {
    InputError::Other(format!("margin: {e}"))
}

/// The most agents whose run gets its margin computed at its end: the search's cost
/// grows with the cube of the agents (docs/performance.md).
pub const AUTO_AGENTS: usize = 30;

/// Delays searched for a run's summary (s).
pub const RUN_MAX_DELAY: f64 = 10.0;

/// A run's margin for its summary: `None` for a run without delay.
pub fn report(scenario: &Scenario, law: &ControllerFactory) -> Option<MarginReport> {
    let tau = scenario
        .agent_params()
        .iter()
        .map(|p| p.tau)
        .fold(0.0, f64::max);
    if tau <= 0.0 {
        return None;
    }
    let mut r = MarginReport {
        tau,
        tau_c: None,
        ratio: None,
        max_delay: RUN_MAX_DELAY,
        unknown: None,
    };
    if scenario.agents > AUTO_AGENTS {
        r.unknown = Some(format!(
            "not predicted for more than {AUTO_AGENTS} agents (`swarmrt margin` computes it)"
        ));
        return Some(r);
    }
    match predict_nominal(scenario, law, RUN_MAX_DELAY) {
        Ok(p) => {
            r.tau_c = p.tau_c;
            r.ratio = p.ratio(tau);
        }
        Err(e) => r.unknown = Some(e.to_string().trim_start_matches("margin: ").to_string()),
    }
    Some(r)
}

/// `report` into `summary` and its directory's summary.json.
pub fn annotate(
    summary: &mut Summary,
    dir: &Path,
    scenario: &Scenario,
    law: &ControllerFactory,
) -> std::io::Result<()> {
    summary.margin = report(scenario, law);
    if summary.margin.is_some() {
        swarmrt_record::write_summary(dir, summary)?;
    }
    Ok(())
}

/// The printed summary's line of a run's margin.
pub fn summary_line(m: &MarginReport) -> String {
    match (m.tau_c, m.ratio, &m.unknown) {
        (Some(c), Some(r), _) => format!(
            "tau = {} s is {r:.2} of the predicted critical delay tau_c = {c:.3} s{}",
            m.tau,
            if r >= 1.0 { " (beyond it)" } else { "" }
        ),
        (_, _, Some(why)) => format!("tau = {} s; tau_c unknown: {why}", m.tau),
        _ => format!(
            "tau = {} s; no critical delay up to {} s (stable at every delay searched)",
            m.tau, m.max_delay
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(tau_c: Option<f64>, unknown: Option<&str>) -> MarginReport {
        MarginReport {
            tau: 0.4,
            tau_c,
            ratio: tau_c.map(|c| 0.4 / c),
            max_delay: 10.0,
            unknown: unknown.map(str::to_string),
        }
    }

    #[test]
    fn the_summary_line_says_how_close_the_delay_ran_to_its_margin() {
        assert_eq!(
            summary_line(&report(Some(0.8), None)),
            "tau = 0.4 s is 0.50 of the predicted critical delay tau_c = 0.800 s"
        );
        assert!(summary_line(&report(Some(0.35), None)).ends_with("(beyond it)"));
        assert_eq!(
            summary_line(&report(None, None)),
            "tau = 0.4 s; no critical delay up to 10 s (stable at every delay searched)"
        );
        assert!(
            summary_line(&report(None, Some("no equilibrium"))).contains("unknown: no equilibrium")
        );
    }

    #[test]
    fn a_run_without_delay_has_no_margin_and_a_large_one_is_not_predicted() {
        let law = swarmrt_runtime::engine::default_controller();
        let s = Scenario::builtin("nominal-fda").expect("built in");
        assert_eq!(super::report(&s, &law), None);
        let mut big = Scenario::builtin("perturbed-fda").expect("built in");
        big.agents = AUTO_AGENTS + 1;
        let r = super::report(&big, &law).expect("a delay");
        assert!(
            r.tau_c.is_none()
                && r.unknown
                    .as_deref()
                    .is_some_and(|u| u.contains("more than 30"))
        );
    }
}
