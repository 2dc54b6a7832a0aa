//! Controllers: what an agent does with what it perceives.
//!
//! [`Controller`] is the plug-in point for users' own control laws; [`Flocking`] is the
//! paper's law (reactive when theta = 0, FDA otherwise). A [`ControllerFactory`] makes
//! one controller per agent, so a law may keep state (a filter, an integrator, a
//! memory of neighbours) that belongs to its agent alone, in one process or in many.

use std::sync::Arc;

use glam::DVec3;

use crate::observations::{within, Others};
use crate::params::{AgentParams, Neighbors};
use crate::sat::sat;

/// Everything a controller may use at one step.
#[derive(Clone, Copy, Debug)]
pub struct Perception<'a> {
    pub step: u64,
    /// t = step · dt, the time of perception.
    pub t: f64,
    /// The step's length (s).
    pub dt: f64,
    /// Own position as the law uses it (current, or delayed under `own_state = "delayed"`).
    pub p: DVec3,
    /// Own velocity as the law uses it.
    pub v: DVec3,
    /// Own true current position.
    pub p_true: DVec3,
    /// Which positions decide the neighbourhood.
    pub neighbors: Neighbors,
    /// The other roster agents in ascending id order.
    pub others: Others<'a>,
}

/// A control law: perception in, acceleration (applied, i.e. already bounded) out.
///
/// Each agent has its own instance (see [`ControllerFactory`]), called once per step in
/// step order, so state kept in `self` is that agent's. For bit-identical results in
/// one process and in many, the output may depend only on the arguments and on that
/// state: no clock, no shared globals, no unseeded randomness.
pub trait Controller: Send {
    /// A short name for logs and run files.
    fn name(&self) -> &str;
    /// The control u_i[k] applied from step k to k + 1.
    fn control(&mut self, params: &AgentParams, perception: &Perception<'_>) -> DVec3;
    /// Why the law failed at its last [`Controller::control`] call, if it did, taken
    /// once: a law that cannot go on (an exception raised in a Python law, a value that
    /// is not a control). Its agent leaves the run with cause `law_error`, as after a
    /// crash; the returned control is not used. A Rust law panics instead, or never fails.
    fn law_error(&mut self) -> Option<String> {
        None
    }
}

/// A number a controller takes from the scenario's `[controller]` table (and each
/// `[[agent]]`'s `controller` table), with its default and accepted range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub default: f64,
    /// The accepted range, both ends included.
    pub min: f64,
    pub max: f64,
    /// What it does, for `scenario show` and errors.
    pub about: &'static str,
}

/// One agent's controller parameters, by name: every declared one, the defaults
/// overlaid with the scenario's values.
pub type ControllerParams = std::collections::BTreeMap<String, f64>;

/// A controller parameter the scenario got wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("controller `{controller}` has no parameter `{name}` ({declared})")]
    Unknown {
        controller: String,
        name: String,
        declared: String,
    },
    #[error("{name} = {value}: must be in [{min}, {max}]")]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
}

type Make = dyn Fn(u32, &ControllerParams) -> Box<dyn Controller> + Send + Sync;

/// Makes the controller of each agent: `make(id)` is called once per agent by the
/// in-process engine, and twice by each agent process: its own controller, and a
/// stand-in for the one rehearsal step before the run, dropped after it.
///
/// A law may declare parameters of its own ([`ControllerFactory::with_params`]): the
/// scenario sets them, the command line checks them, sweeps vary them, and every run
/// records them. It may also declare which of `[params]` it reads
/// ([`ControllerFactory::reads`]), so that a sweep of one it ignores is refused.
#[derive(Clone)]
pub struct ControllerFactory {
    name: String,
    specs: Vec<ParamSpec>,
    reads: Option<Vec<&'static str>>,
    /// The law's calls take turns, whatever the thread (see [`ControllerFactory::serial`]).
    serial: bool,
    make: Arc<Make>,
}

impl ControllerFactory {
    /// A factory from a constructor; the name is that of agent 0's controller.
    pub fn new(make: impl Fn(u32) -> Box<dyn Controller> + Send + Sync + 'static) -> Self {
        Self::with_params(&[], move |id, _| make(id))
    }

    /// A factory of a law with parameters of its own: `make(id, params)` gets agent
    /// `id`'s values of every parameter in `specs`.
    pub fn with_params(
        specs: &[ParamSpec],
        make: impl Fn(u32, &ControllerParams) -> Box<dyn Controller> + Send + Sync + 'static,
    ) -> Self {
        let specs = specs.to_vec();
        let defaults = defaults(&specs);
        let name = make(0, &defaults).name().to_string();
        ControllerFactory {
            name,
            specs,
            reads: None,
            serial: false,
            make: Arc::new(make),
        }
    }

    /// Declares which fields of `[params]` the law reads (by default: every one). The
    /// fields of the model itself (`tau`, `v_max`, `r` for the metrics) are always read.
    pub fn reads(mut self, fields: &[&'static str]) -> Self {
        self.reads = Some(fields.to_vec());
        self
    }

    /// Declares that the law's calls take turns, whatever thread makes them (a law in an
    /// interpreter with one lock, as Python's): the in-process engine, replays and
    /// sweeps then run it on one thread unless told otherwise, since more would only
    /// wait on each other.
    pub fn serial(mut self) -> Self {
        self.serial = true;
        self
    }

    /// Whether the law's calls take turns ([`ControllerFactory::serial`]).
    pub fn is_serial(&self) -> bool {
        self.serial
    }

    /// Every agent gets a copy of `controller` (for a law without state, or whose
    /// initial state is the same for every agent).
    pub fn of<C: Controller + Clone + Sync + 'static>(controller: C) -> Self {
        Self::new(move |_| Box::new(controller.clone()))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The parameters the law declares.
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// Whether the law reads field `field` of `[params]` (true when it did not say).
    pub fn reads_param(&self, field: &str) -> bool {
        MODEL_PARAMS.contains(&field) || self.reads.as_ref().is_none_or(|r| r.contains(&field))
    }

    /// The `[params]` fields the law declared it reads, if it did.
    pub fn declared_reads(&self) -> Option<&[&'static str]> {
        self.reads.as_deref()
    }

    /// Checks a `[controller]` table (its fields named `prefix.NAME` in errors): every
    /// name declared, every value in its range.
    pub fn check(&self, values: &ControllerParams, prefix: &str) -> Result<(), ParamError> {
        for (name, &value) in values {
            let Some(spec) = self.specs.iter().find(|s| s.name == name) else {
                return Err(ParamError::Unknown {
                    controller: self.name.clone(),
                    name: format!("{prefix}.{name}"),
                    declared: self.declared(),
                });
            };
            if !(value.is_finite() && spec.min <= value && value <= spec.max) {
                return Err(ParamError::OutOfRange {
                    name: format!("{prefix}.{name}"),
                    value,
                    min: spec.min,
                    max: spec.max,
                });
            }
        }
        Ok(())
    }

    /// "it declares gain, k" (or "it declares none"), for messages.
    pub fn declared(&self) -> String {
        if self.specs.is_empty() {
            return "it declares none".into();
        }
        let names: Vec<&str> = self.specs.iter().map(|s| s.name).collect();
        format!("it declares {}", names.join(", "))
    }

    /// `values` with every declared parameter it lacks at its default.
    pub fn resolve(&self, values: &ControllerParams) -> ControllerParams {
        let mut all = defaults(&self.specs);
        all.extend(values.iter().map(|(k, v)| (k.clone(), *v)));
        all
    }

    /// Agent `id`'s controller, every parameter at its default.
    pub fn make(&self, id: u32) -> Box<dyn Controller> {
        (self.make)(id, &defaults(&self.specs))
    }

    /// Agent `id`'s controller with its parameters `values` (those it lacks at their
    /// defaults).
    pub fn make_with(&self, id: u32, values: &ControllerParams) -> Box<dyn Controller> {
        (self.make)(id, &self.resolve(values))
    }
}

/// The `[params]` fields the model itself reads, whatever the law: the delay, the
/// velocity bound of the integration, and the radius of the metrics' neighbourhoods.
pub const MODEL_PARAMS: [&str; 3] = ["tau", "v_max", "r"];

/// The built-in law's `[params]` fields.
pub const FLOCKING_READS: [&str; 6] = ["r", "delta", "theta", "t_ph", "v_max", "u_max"];

fn defaults(specs: &[ParamSpec]) -> ControllerParams {
    specs
        .iter()
        .map(|s| (s.name.to_string(), s.default))
        .collect()
}

impl std::fmt::Debug for ControllerFactory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerFactory")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// The paper's flocking law (eq. 5 with eq. 7's perceived states), as fixed by docs/model.md:
///
/// u_cmd = Σ psi_ij (p~_j − p_i) + (1 − θ) phi Σ (v~_j − v_i) + θ phi Σ (v_pred_j − v_i),
/// psi_ij = 1 − δ|N_i| / ‖p~_j − p_i‖, phi = 1/|N_i|, v_pred_j = sat(v~_j + t_ph u~_j, v_max),
/// u = sat(u_cmd, u_max).
#[derive(Clone, Copy, Debug, Default)]
pub struct Flocking;

thread_local! {
    /// Scratch of the agent being controlled on this thread: the squared distance to
    /// every stored entry of its others, then its neighbours' indices. Per thread, so it
    /// stays in cache from one agent to the next.
    static SCRATCH: std::cell::RefCell<Scratch> = const { std::cell::RefCell::new(Scratch::new()) };
}

struct Scratch {
    squared: Vec<f64>,
    neighbors: Vec<u32>,
}

impl Scratch {
    const fn new() -> Self {
        Scratch {
            squared: Vec::new(),
            neighbors: Vec::new(),
        }
    }
}

/// Puts in `out` the indices i, but `skip`, with `squared[i] <= bound`, ascending.
///
/// Without a branch: every index is written and the count moves on only for a pick.
/// The neighbours are few among the entries, in no order a predictor learns.
fn select(squared: &[f64], bound: f64, skip: usize, out: &mut Vec<u32>) {
    out.clear();
    out.resize(squared.len() + 1, 0);
    let slots = &mut out[..];
    let mut found = 0;
    for (i, &sq) in squared.iter().enumerate() {
        slots[found] = i as u32;
        found += usize::from((sq <= bound) & (i != skip));
    }
    out.truncate(found);
}

impl Controller for Flocking {
    fn name(&self) -> &str {
        "flocking"
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let others = view.others;
        let own = others.own_index().unwrap_or(usize::MAX);
        SCRATCH.with_borrow_mut(|s| {
            // Squared distances to every stored entry first, in a loop of their own
            // (over columns it vectorises); then the neighbours, few among them,
            // picked without a branch and without a square root (`within` makes
            // `s ≤ b` the exact `‖·‖ ≤ r`).
            let from = match view.neighbors {
                Neighbors::Perceived => view.p,
                Neighbors::True => view.p_true,
            };
            others.squared_distances(from, view.neighbors, &mut s.squared);
            select(&s.squared, within(params.r), own, &mut s.neighbors);
            if s.neighbors.is_empty() {
                return DVec3::ZERO;
            }
            let size = s.neighbors.len() as f64;
            let phi = 1.0 / size;
            let mut cohesion = DVec3::ZERO;
            let mut alignment = DVec3::ZERO;
            let mut predicted = DVec3::ZERO;
            for &i in &s.neighbors {
                let o = others.entry(i as usize);
                let offset = o.p - view.p;
                let dist = offset.length();
                if dist > 0.0 {
                    let psi = 1.0 - params.delta * size / dist;
                    cohesion += psi * offset;
                }
                alignment += o.v - view.v;
                // With theta = 0 the term is multiplied by zero: skip its tanh. The sum
                // is unchanged but for the sign of an exact zero, which sat() maps to +0.
                if params.theta != 0.0 {
                    let v_pred = sat(o.v + params.t_ph * o.u, params.v_max);
                    predicted += v_pred - view.v;
                }
            }
            let theta = params.theta;
            let cmd = cohesion + (1.0 - theta) * phi * alignment + theta * phi * predicted;
            sat(cmd, params.u_max)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observations::{Observations, Observed};

    fn params(theta: f64) -> AgentParams {
        AgentParams {
            u_max: 1e9, // effectively unsaturated, to read the raw law
            v_max: 1e9,
            theta,
            ..AgentParams::PAPER_FDA
        }
    }

    fn still(id: u32, p: DVec3) -> Observed {
        Observed {
            id,
            p,
            v: DVec3::ZERO,
            u: DVec3::ZERO,
            p_true: p,
            age: 0,
        }
    }

    fn obs(others: &[Observed]) -> Observations {
        others.iter().copied().collect()
    }

    fn view(others: &Observations) -> Perception<'_> {
        Perception {
            step: 0,
            t: 0.0,
            dt: 0.02,
            p: DVec3::ZERO,
            v: DVec3::ZERO,
            p_true: DVec3::ZERO,
            neighbors: Neighbors::Perceived,
            others: others.view(),
        }
    }

    #[test]
    fn psi_changes_sign_at_the_equilibrium_distance() {
        // One neighbour, delta = 1: equilibrium at distance delta·|N| = 1.
        let p = params(0.0);
        let u_at = |x: f64| Flocking.control(&p, &view(&obs(&[still(1, DVec3::new(x, 0.0, 0.0))])));
        assert!(u_at(0.5).x < 0.0, "repulsive inside equilibrium");
        assert!(u_at(2.0).x > 0.0, "attractive outside equilibrium");
        assert_eq!(u_at(1.0), DVec3::ZERO, "zero at equilibrium");
        // psi(0.5) = 1 - 1/0.5 = -1, so u = -1 · 0.5
        assert!((u_at(0.5).x + 0.5).abs() < 1e-6);
        // With two neighbours the equilibrium moves to 2.
        let two = [
            still(1, DVec3::new(2.0, 0.0, 0.0)),
            still(2, DVec3::new(-2.0, 0.0, 0.0)),
        ];
        assert_eq!(Flocking.control(&p, &view(&obs(&two))), DVec3::ZERO);
        let two = [
            still(1, DVec3::new(1.5, 0.0, 0.0)),
            still(2, DVec3::new(0.0, 3.0, 0.0)),
        ];
        let u = Flocking.control(&p, &view(&obs(&two)));
        assert!(u.x < 0.0 && u.y > 0.0);
    }

    #[test]
    fn no_neighbours_and_out_of_range_give_zero() {
        let p = params(0.8);
        assert_eq!(Flocking.control(&p, &view(&obs(&[]))), DVec3::ZERO);
        let far = [still(1, DVec3::new(7.5001, 0.0, 0.0))];
        assert_eq!(Flocking.control(&p, &view(&obs(&far))), DVec3::ZERO);
        let edge = [still(1, DVec3::new(7.5, 0.0, 0.0))];
        assert_ne!(Flocking.control(&p, &view(&obs(&edge))), DVec3::ZERO);
    }

    #[test]
    fn zero_distance_term_contributes_nothing() {
        let p = params(0.0);
        let on_top = [still(1, DVec3::ZERO)];
        assert_eq!(Flocking.control(&p, &view(&obs(&on_top))), DVec3::ZERO);
    }

    #[test]
    fn prediction_extrapolates_velocity_with_the_horizon() {
        // Neighbour at the equilibrium distance, at rest, accelerating along x.
        let mut n = still(1, DVec3::new(0.0, 1.0, 0.0));
        n.u = DVec3::new(1.0, 0.0, 0.0);
        let mut p = params(1.0);
        p.t_ph = 2.0;
        p.v_max = 4.0;
        let u = Flocking.control(&p, &view(&obs(&[n])));
        // theta = 1, phi = 1: u = sat(v + t_ph·u, v_max) = sat((2,0,0), 4)
        let expected = sat(DVec3::new(2.0, 0.0, 0.0), 4.0);
        assert!((u - expected).length() < 1e-12, "{u:?}");
        // Reactive ignores the neighbour's acceleration.
        assert_eq!(
            Flocking.control(&params(0.0), &view(&obs(&[n]))),
            DVec3::ZERO
        );
        // theta blends linearly.
        let half = Flocking.control(&params(0.5), &view(&obs(&[n])));
        let full = Flocking.control(&params(1.0), &view(&obs(&[n])));
        assert!((half - 0.5 * full).length() < 1e-12);
    }

    #[test]
    fn prediction_is_saturated_at_v_max() {
        let mut n = still(1, DVec3::new(0.0, 1.0, 0.0));
        n.u = DVec3::new(100.0, 0.0, 0.0);
        let mut p = params(1.0);
        p.v_max = 4.0;
        let u = Flocking.control(&p, &view(&obs(&[n])));
        assert!(u.x <= 4.0 && u.x > 3.99 && u.y == 0.0, "{u:?}");
    }

    #[test]
    fn control_is_bounded_by_u_max() {
        let p = AgentParams::PAPER_FDA;
        let crowd: Vec<Observed> = (1..6)
            .map(|i| still(i, DVec3::new(0.01 * i as f64, 0.0, 0.0)))
            .collect();
        let u = Flocking.control(&p, &view(&obs(&crowd)));
        assert!(u.length() <= p.u_max);
        assert!(u.length() > 0.9 * p.u_max);
    }

    #[test]
    fn true_neighbourhood_uses_true_positions() {
        let p = params(0.0);
        let mut o = still(1, DVec3::new(20.0, 0.0, 0.0)); // perceived far away
        o.p_true = DVec3::new(2.0, 0.0, 0.0); // but truly close
        let one = obs(&[o]);
        let mut v = view(&one);
        assert_eq!(Flocking.control(&p, &v), DVec3::ZERO);
        v.neighbors = Neighbors::True;
        // Selected by truth, weighted by perception: psi = 1 - 1/20.
        let u = Flocking.control(&p, &v);
        assert!((u.x - (1.0 - 1.0 / 20.0) * 20.0).abs() < 1e-9, "{u:?}");
    }
}
