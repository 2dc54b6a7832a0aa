//! The law and the model's integration, differentiated at an equilibrium.

use nalgebra::{DMatrix, SMatrix};
use swarmrt_agents::agent::integrate;
use swarmrt_agents::{
    AgentParams, ControllerFactory, ControllerParams, DVec3, Kinematics, Neighbors, Observed,
    OwnState, Perception, Reading,
};

use crate::MarginError;

/// The state a law is linearised at, and what it needs to run.
#[derive(Clone, Copy, Debug)]
pub struct Point<'a> {
    /// Every agent's position and velocity (agent i at index i).
    pub state: &'a [Kinematics],
    pub params: &'a [AgentParams],
    /// Each agent's controller parameters.
    pub values: &'a [ControllerParams],
    /// The controls the samples there carry (ũ_j): the equilibrium's own, from the run
    /// that reached it or from [`steady_controls`]. The law is linearised with these.
    pub controls: &'a [DVec3],
    /// The states the perceived samples carry, when they are not `state`: a steady
    /// state reached with a delay d, whose samples of step k − d sit d·dt·v behind the
    /// moving flock (`None`: the samples are `state`, as without delay).
    pub seen: Option<&'a [Kinematics]>,
    /// The samples' age in steps, as the law is told it ([`Observed::age`]).
    pub age: u32,
    pub reading: Reading,
    pub dt: f64,
    /// The step the law is told it is at (a law that reads the time sees this one).
    pub step: u64,
    /// The most an agent's control may change over one step from there (m/s²) for the
    /// state to count as steady (see [`unsteadiness`]).
    pub settled: f64,
}

/// The deviations' linear system, for x = (δp, δv) of every agent (6n) and u (3n):
/// `u[k] = fc x[k] + fd x[k−d] + g u[k−d−1]`, `x[k+1] = Φ x[k] + Γ u[k]` (Φ and Γ
/// block diagonal, one block per agent).
#[derive(Clone, Debug)]
pub struct Linear {
    pub n: usize,
    pub dt: f64,
    /// 3n × 6n: the terms of the current step's states.
    pub fc: DMatrix<f64>,
    /// 3n × 6n: the terms of the delayed samples' states.
    pub fd: DMatrix<f64>,
    /// 3n × 3n: the terms of the delayed samples' controls.
    pub g: DMatrix<f64>,
    /// Agent i's integration: (δp, δv) to the next step's.
    pub phi: Vec<SMatrix<f64, 6, 6>>,
    /// Agent i's integration: δu to the next step's (δp, δv).
    pub gamma: Vec<SMatrix<f64, 6, 3>>,
    /// Every agent's control at the equilibrium.
    pub control: Vec<DVec3>,
    /// How many times the law's control was called.
    pub evaluations: usize,
    /// The largest gap between a slope's two one-sided estimates, relative to
    /// 1 + |slope| (a kink or a jump makes it large; smoothness, about the step).
    pub roughness: f64,
}

/// The finite-difference step, relative to max(1, |input|).
const STEP: f64 = 1e-5;

/// One-sided slopes that differ by more than this (relative to 1 + |slope|) are a
/// kink or a jump, not curvature.
const KINK: f64 = 1e-3;

/// A base control that changes by more than this (relative to 1 + |u|) between two
/// calls with the same inputs comes from a law with memory.
const SAME: f64 = 1e-12;

/// One input of agent i's law.
#[derive(Clone, Copy, Debug)]
enum Input {
    OwnP,
    OwnV,
    /// Only under `own_state = "delayed"`: under "current" it is the own position.
    OwnPTrue,
    OtherP(usize),
    OtherV(usize),
    OtherU(usize),
    /// Only under `neighbors = "true"`: otherwise it is the sample's position.
    OtherPTrue(usize),
}

/// Where a slope goes in [`Linear`].
#[derive(Clone, Copy)]
enum Column {
    Current(usize),
    Delayed(usize),
    Control(usize),
}

/// What agent i's law is given.
#[derive(Clone)]
struct Inputs {
    p: DVec3,
    v: DVec3,
    p_true: DVec3,
    others: Vec<Observed>,
    /// Agent ids of `others`.
    ids: Vec<usize>,
}

/// Differentiates every agent's law and integration at `at`.
pub fn linearise(law: &ControllerFactory, at: Point<'_>) -> Result<Linear, MarginError> {
    let n = at.state.len();
    let mut lin = Linear {
        n,
        dt: at.dt,
        fc: DMatrix::zeros(3 * n, 6 * n),
        fd: DMatrix::zeros(3 * n, 6 * n),
        g: DMatrix::zeros(3 * n, 3 * n),
        phi: Vec::with_capacity(n),
        gamma: Vec::with_capacity(n),
        control: Vec::with_capacity(n),
        evaluations: 0,
        roughness: 0.0,
    };
    let (worst, change, _) = unsteadiness(law, at, &mut lin.evaluations)?;
    if change > at.settled {
        return Err(MarginError::NotEquilibrium {
            agent: worst,
            change,
            limit: at.settled,
        });
    }
    for i in 0..n {
        let mut c = law.make_with(i as u32, &at.values[i]);
        let base = inputs(&at, i, at.controls);
        let u0 = call(&mut *c, &at, i, &base, &mut lin.evaluations)?;
        for (input, into) in inputs_of(&at, i) {
            for axis in 0..3 {
                let x = read(&base, input)[axis];
                let h = STEP * x.abs().max(1.0);
                let mut eval = |delta: f64| {
                    let mut b = base.clone();
                    nudge(&mut b, input, at.reading, axis, delta);
                    call(&mut *c, &at, i, &b, &mut lin.evaluations)
                };
                let (up, down) = (eval(h)?, eval(-h)?);
                // A law with memory (a filter) answers the same inputs differently
                // once nudged: it has no linearisation of its inputs alone.
                let again = call(&mut *c, &at, i, &base, &mut lin.evaluations)?;
                if (again - u0).length() > SAME * (1.0 + u0.length()) {
                    return Err(MarginError::Stateful {
                        agent: i as u32,
                        before: u0.to_array(),
                        after: again.to_array(),
                    });
                }
                let slope = (up - down) / (2.0 * h);
                let (right, left) = ((up - u0) / h, (u0 - down) / h);
                for r in 0..3 {
                    let rough = (right[r] - left[r]).abs() / (1.0 + slope[r].abs());
                    lin.roughness = lin.roughness.max(rough);
                    if rough > KINK {
                        return Err(MarginError::NotDifferentiable {
                            agent: i as u32,
                            input: describe(input, &base, axis),
                            left: left[r],
                            right: right[r],
                        });
                    }
                }
                let (m, col) = match into {
                    Column::Current(c) => (&mut lin.fc, c),
                    Column::Delayed(c) => (&mut lin.fd, c),
                    Column::Control(c) => (&mut lin.g, c),
                };
                for r in 0..3 {
                    m[(3 * i + r, col + axis)] += slope[r];
                }
            }
        }
        let (phi, gamma) = integration(at.state[i], u0, at.dt, at.params[i].v_max);
        lin.phi.push(phi);
        lin.gamma.push(gamma);
        lin.control.push(u0);
    }
    Ok(lin)
}

/// How far `at` is from a steady state: the agent whose control changes most over one
/// step from there, that change (m/s²), and every agent's control there.
///
/// A steady state moves as a rigid body at one velocity, each agent applying a
/// constant control (the flocking laws settle with a control that balances the
/// velocity bound's smooth saturation, which shrinks every speed a little each step).
pub fn unsteadiness(
    law: &ControllerFactory,
    at: Point<'_>,
    count: &mut usize,
) -> Result<(u32, f64, Vec<DVec3>), MarginError> {
    let n = at.state.len();
    let u0 = controls(law, at, at.controls, count)?;
    let step = |states: &[Kinematics], u: &[DVec3]| -> Vec<Kinematics> {
        (0..n)
            .map(|i| integrate(states[i], u[i], at.dt, at.params[i].v_max))
            .collect()
    };
    let next = step(at.state, &u0);
    // At a steady state every control is constant, so the samples advance with the
    // controls they carry.
    let seen = at.seen.map(|s| step(s, at.controls));
    let after = Point {
        state: &next,
        seen: seen.as_deref(),
        ..at
    };
    let u1 = controls(law, after, &u0, count)?;
    let (worst, change) = (0..n)
        .map(|i| (i as u32, (u1[i] - u0[i]).length()))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    Ok((worst, change, u0))
}

/// The controls of a steady state given without its history: the fixed point
/// u = control(state, ũ = u), from ũ = 0 (`None`: no fixed point in 1,000 rounds).
pub fn steady_controls(
    law: &ControllerFactory,
    at: Point<'_>,
) -> Result<Option<Vec<DVec3>>, MarginError> {
    let mut u = vec![DVec3::ZERO; at.state.len()];
    for _ in 0..1000 {
        let next = controls(law, at, &u, &mut 0)?;
        let change = next
            .iter()
            .zip(&u)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        u = next;
        if change <= 1e-13 * (1.0 + u.iter().map(|x| x.length()).fold(0.0, f64::max)) {
            return Ok(Some(u));
        }
    }
    Ok(None)
}

/// Every agent's control at `at` when the samples carry `carried`.
fn controls(
    law: &ControllerFactory,
    at: Point<'_>,
    carried: &[DVec3],
    count: &mut usize,
) -> Result<Vec<DVec3>, MarginError> {
    (0..at.state.len())
        .map(|i| {
            let mut c = law.make_with(i as u32, &at.values[i]);
            call(&mut *c, &at, i, &inputs(&at, i, carried), count)
        })
        .collect()
}

/// Agent i's inputs at the equilibrium, with `controls` as the others' ũ.
///
/// The samples carry [`Point::seen`]; the own state is the current one or the seen
/// one as the reading says, and `p_true` the current position under
/// `neighbors = "true"`, the sample's otherwise (as the engine fills them).
fn inputs(at: &Point<'_>, i: usize, controls: &[DVec3]) -> Inputs {
    let seen = at.seen.unwrap_or(at.state);
    let own = match at.reading.own_state {
        OwnState::Current => at.state[i],
        OwnState::Delayed => seen[i],
    };
    let ids: Vec<usize> = (0..at.state.len()).filter(|&j| j != i).collect();
    let others = ids
        .iter()
        .map(|&j| Observed {
            id: j as u32,
            p: seen[j].p,
            v: seen[j].v,
            u: controls[j],
            p_true: match at.reading.neighbors {
                Neighbors::True => at.state[j].p,
                Neighbors::Perceived => seen[j].p,
            },
            age: at.age,
        })
        .collect();
    Inputs {
        p: own.p,
        v: own.v,
        p_true: at.state[i].p,
        others,
        ids,
    }
}

/// Every input of one agent's law, and where its slope goes.
fn inputs_of(at: &Point<'_>, i: usize) -> Vec<(Input, Column)> {
    let current = at.reading.own_state == OwnState::Current;
    let own = |c: usize| {
        if current {
            Column::Current(c)
        } else {
            Column::Delayed(c)
        }
    };
    let mut list = vec![(Input::OwnP, own(6 * i)), (Input::OwnV, own(6 * i + 3))];
    if !current {
        list.push((Input::OwnPTrue, Column::Current(6 * i)));
    }
    let others = (0..at.state.len()).filter(|&j| j != i);
    for (k, j) in others.enumerate() {
        list.push((Input::OtherP(k), Column::Delayed(6 * j)));
        list.push((Input::OtherV(k), Column::Delayed(6 * j + 3)));
        list.push((Input::OtherU(k), Column::Control(3 * j)));
        if at.reading.neighbors == Neighbors::True {
            list.push((Input::OtherPTrue(k), Column::Current(6 * j)));
        }
    }
    list
}

fn read(b: &Inputs, input: Input) -> DVec3 {
    match input {
        Input::OwnP => b.p,
        Input::OwnV => b.v,
        Input::OwnPTrue => b.p_true,
        Input::OtherP(k) => b.others[k].p,
        Input::OtherV(k) => b.others[k].v,
        Input::OtherU(k) => b.others[k].u,
        Input::OtherPTrue(k) => b.others[k].p_true,
    }
}

/// Moves one coordinate of one input, and with it what is the same quantity under the
/// reading (the own position and its true position under "current"; a sample's
/// position and its `p_true` under "perceived").
fn nudge(b: &mut Inputs, input: Input, reading: Reading, axis: usize, delta: f64) {
    let add = |v: &mut DVec3| v[axis] += delta;
    match input {
        Input::OwnP => {
            add(&mut b.p);
            if reading.own_state == OwnState::Current {
                add(&mut b.p_true);
            }
        }
        Input::OwnV => add(&mut b.v),
        Input::OwnPTrue => add(&mut b.p_true),
        Input::OtherP(k) => {
            add(&mut b.others[k].p);
            if reading.neighbors == Neighbors::Perceived {
                add(&mut b.others[k].p_true);
            }
        }
        Input::OtherV(k) => add(&mut b.others[k].v),
        Input::OtherU(k) => add(&mut b.others[k].u),
        Input::OtherPTrue(k) => add(&mut b.others[k].p_true),
    }
}

fn describe(input: Input, b: &Inputs, axis: usize) -> String {
    let c = ["x", "y", "z"][axis];
    match input {
        Input::OwnP => format!("its own position {c}"),
        Input::OwnV => format!("its own velocity {c}"),
        Input::OwnPTrue => format!("its own true position {c}"),
        Input::OtherP(k) => format!("agent {}'s perceived position {c}", b.ids[k]),
        Input::OtherV(k) => format!("agent {}'s perceived velocity {c}", b.ids[k]),
        Input::OtherU(k) => format!("agent {}'s perceived control {c}", b.ids[k]),
        Input::OtherPTrue(k) => format!("agent {}'s true position {c}", b.ids[k]),
    }
}

/// Agent i's control for inputs `b`.
fn call(
    c: &mut dyn swarmrt_agents::Controller,
    at: &Point<'_>,
    i: usize,
    b: &Inputs,
    count: &mut usize,
) -> Result<DVec3, MarginError> {
    let perception = Perception {
        step: at.step,
        t: at.step as f64 * at.dt,
        dt: at.dt,
        p: b.p,
        v: b.v,
        p_true: b.p_true,
        neighbors: at.reading.neighbors,
        others: b.others.as_slice().into(),
    };
    *count += 1;
    let u = c.control(&at.params[i], &perception);
    if !u.is_finite() || c.law_error().is_some() {
        return Err(MarginError::NotFinite { agent: i as u32 });
    }
    Ok(u)
}

/// The model's integration step differentiated at (own, u): Φ (6 × 6) and Γ (6 × 3).
fn integration(
    own: Kinematics,
    u: DVec3,
    dt: f64,
    v_max: f64,
) -> (SMatrix<f64, 6, 6>, SMatrix<f64, 6, 3>) {
    let flat = |k: Kinematics| [k.p.x, k.p.y, k.p.z, k.v.x, k.v.y, k.v.z];
    let mut phi = SMatrix::<f64, 6, 6>::zeros();
    let mut gamma = SMatrix::<f64, 6, 3>::zeros();
    for col in 0..9 {
        let at = |delta: f64| {
            let (mut s, mut w) = (own, u);
            match col {
                0..3 => s.p[col] += delta,
                3..6 => s.v[col - 3] += delta,
                _ => w[col - 6] += delta,
            }
            flat(integrate(s, w, dt, v_max))
        };
        let x = match col {
            0..3 => own.p[col],
            3..6 => own.v[col - 3],
            _ => u[col - 6],
        };
        let h = STEP * x.abs().max(1.0);
        let (up, down) = (at(h), at(-h));
        for r in 0..6 {
            let slope = (up[r] - down[r]) / (2.0 * h);
            if col < 6 {
                phi[(r, col)] = slope;
            } else {
                gamma[(r, col - 6)] = slope;
            }
        }
    }
    (phi, gamma)
}
