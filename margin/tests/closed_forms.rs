//! The margin against the closed forms of consensus with delay.
//!
//! Each test law is linear in what it perceives, linearised at rest (v = 0, where the
//! model's velocity bound has slope 1), so the discrete system is exactly the one the
//! closed forms discretise. The stated tolerances are the discretisation's: the
//! semi-implicit Euler step with a delay of d whole steps puts the discrete first-order
//! margin dt/2 below the continuous one.

use std::f64::consts::PI;

use swarmrt_agents::{
    AgentParams, Controller, ControllerFactory, ControllerParams, DVec3, Kinematics, Neighbors,
    OwnState, Perception, Reading,
};
use swarmrt_margin::lifted::{dominant, lifted};
use swarmrt_margin::{critical_delay, linearise, Linear, Point, Search};

/// Velocity consensus over the neighbours within r, unnormalised:
/// u_i = −g Σ_j (v_i − ṽ_j), so the coupling is g times the graph's Laplacian.
#[derive(Clone)]
struct FirstOrder {
    gain: f64,
    /// Divide by the neighbours' number (examples/consensus.rs's mean) or not.
    mean: bool,
}

impl Controller for FirstOrder {
    fn name(&self) -> &str {
        "first-order"
    }
    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let near: Vec<_> = view
            .others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .collect();
        let sum: DVec3 = near.iter().map(|o| o.v - view.v).sum();
        let scale = if self.mean && !near.is_empty() {
            1.0 / near.len() as f64
        } else {
            1.0
        };
        self.gain * scale * sum
    }
}

/// Double-integrator consensus with position and velocity coupling (Yu, Chen and Cao,
/// Automatica 2010), about a formation of fixed offsets:
/// u_i = Σ_j [(p̃_j − c_j) − (p_i − c_i) + β (ṽ_j − v_i)].
#[derive(Clone)]
struct SecondOrder {
    beta: f64,
    offsets: Vec<DVec3>,
}

impl Controller for SecondOrder {
    fn name(&self) -> &str {
        "second-order"
    }
    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let me = view
            .others
            .iter()
            .map(|o| o.id)
            .fold(0, |m, id| if id == m { m + 1 } else { m });
        let ci = self.offsets[me as usize];
        view.others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .map(|o| {
                (o.p - self.offsets[o.id as usize]) - (view.p - ci) + self.beta * (o.v - view.v)
            })
            .sum()
    }
}

fn params(n: usize, r: f64) -> Vec<AgentParams> {
    vec![
        AgentParams {
            r,
            tau: 0.0,
            v_max: 1e3,
            u_max: 1e3,
            ..AgentParams::PAPER_FDA
        };
        n
    ]
}

/// n agents on a circle of radius 10 m at rest.
fn ring(n: usize) -> Vec<Kinematics> {
    (0..n)
        .map(|i| {
            let a = 2.0 * PI * i as f64 / n as f64;
            Kinematics {
                p: DVec3::new(10.0 * a.cos(), 10.0 * a.sin(), 0.0),
                v: DVec3::ZERO,
            }
        })
        .collect()
}

fn lin(law: ControllerFactory, state: &[Kinematics], r: f64, dt: f64, own: OwnState) -> Linear {
    let n = state.len();
    let params = params(n, r);
    let values = vec![ControllerParams::new(); n];
    let rest = vec![DVec3::ZERO; n];
    let at = Point {
        state,
        params: &params,
        values: &values,
        controls: &rest,
        seen: None,
        age: 0,
        reading: Reading {
            neighbors: Neighbors::Perceived,
            own_state: own,
        },
        dt,
        step: 0,
        settled: 1e-9,
    };
    linearise(&law, at).expect("linearised")
}

fn tau_c(lin: &Linear) -> f64 {
    let m = critical_delay(lin, Search::default()).expect("searched");
    m.critical.expect("a critical delay").delay_steps * lin.dt
}

/// The discrete first-order margin for a Laplacian eigenvalue λ: the root of
/// z^d (z − 1) = −dt λ on the unit circle, at ω = 2 asin(dt λ / 2), d = π/(2ω) − 1/2.
fn discrete_first_order(lambda: f64, dt: f64) -> f64 {
    let omega = 2.0 * (dt * lambda / 2.0).asin();
    (PI / (2.0 * omega) - 0.5) * dt
}

#[test]
fn first_order_consensus_on_a_ring_breaks_at_pi_over_two_lambda_max() {
    // A ring of 6 agents 10 m apart sees its two neighbours (r = 12 m): the cycle's
    // Laplacian, λ_max = 4.
    let (gain, dt) = (1.0, 0.02);
    let law = ControllerFactory::of(FirstOrder { gain, mean: false });
    let l = lin(law, &ring(6), 12.0, dt, OwnState::Delayed);
    let found = tau_c(&l);
    let lambda_max = 4.0 * gain;
    let discrete = discrete_first_order(lambda_max, dt);
    assert!(
        (found - discrete).abs() < 1e-6,
        "found {found}, discrete {discrete}"
    );
    let continuous = PI / (2.0 * lambda_max);
    assert!(
        (continuous - found - dt / 2.0).abs() < 1e-3 * continuous,
        "found {found}, continuous {continuous}"
    );
}

#[test]
fn first_order_margin_converges_to_the_continuous_one_as_dt_shrinks() {
    let continuous = PI / 8.0;
    let mut gaps = Vec::new();
    for dt in [0.02, 0.01, 0.005] {
        let law = ControllerFactory::of(FirstOrder {
            gain: 1.0,
            mean: false,
        });
        let found = tau_c(&lin(law, &ring(6), 12.0, dt, OwnState::Delayed));
        gaps.push(continuous - found);
    }
    // The gap is dt/2 to first order: it halves with dt.
    assert!((gaps[0] / gaps[1] - 2.0).abs() < 0.05, "{gaps:?}");
    assert!((gaps[1] / gaps[2] - 2.0).abs() < 0.05, "{gaps:?}");
}

#[test]
fn examples_consensus_all_to_all_breaks_at_pi_n_minus_1_over_2_g_n() {
    // examples/consensus.rs's law (the neighbours' mean), every agent within r of
    // every other: λ_max = g N/(N − 1), so τ_c = π(N − 1)/(2 g N), 1.414 s at N = 10.
    let (n, gain, dt) = (10, 1.0, 0.02);
    let law = ControllerFactory::of(FirstOrder { gain, mean: true });
    let l = lin(law, &ring(n), 100.0, dt, OwnState::Delayed);
    let found = tau_c(&l);
    let lambda = gain * n as f64 / (n as f64 - 1.0);
    assert!(
        (found - discrete_first_order(lambda, dt)).abs() < 1e-6,
        "{found}"
    );
    let continuous = PI * (n as f64 - 1.0) / (2.0 * gain * n as f64);
    assert!((continuous - 1.4137).abs() < 1e-4);
    assert!(
        (continuous - found - dt / 2.0).abs() < 2e-3,
        "found {found}"
    );
}

#[test]
fn under_the_current_reading_velocity_consensus_has_no_critical_delay() {
    // Atay (2013): comparing one's current state with the neighbours' delayed ones,
    // consensus holds for any delay.
    let law = ControllerFactory::of(FirstOrder {
        gain: 1.0,
        mean: true,
    });
    let l = lin(law, &ring(6), 12.0, 0.02, OwnState::Current);
    let m = critical_delay(&l, Search::default()).expect("searched");
    assert_eq!(m.critical, None, "{:?}", m.crossings);
    assert!(m.radius_without_delay < 1.0);
}

/// Yu, Chen and Cao's critical delay for the double integrator with coupling
/// (1, β) through a Laplacian eigenvalue μ: ω² = (μ²β² + √(μ⁴β⁴ + 4μ²))/2,
/// τ = atan(βω)/ω, the smallest over the eigenvalues.
fn second_order(mu: f64, beta: f64) -> f64 {
    let w2 = (mu * mu * beta * beta + (mu.powi(4) * beta.powi(4) + 4.0 * mu * mu).sqrt()) / 2.0;
    let w = w2.sqrt();
    (beta * w).atan() / w
}

#[test]
fn second_order_consensus_matches_its_closed_form_within_the_step() {
    let state = ring(6);
    let beta = 1.0;
    let law = |offsets: Vec<DVec3>| ControllerFactory::of(SecondOrder { beta, offsets });
    let offsets: Vec<DVec3> = state.iter().map(|k| k.p).collect();
    // The cycle's eigenvalues 0, 1, 3, 4 (1 and 3 twice): 4 gives the smallest delay.
    let expected = [1.0, 3.0, 4.0]
        .map(|mu| second_order(mu, beta))
        .into_iter()
        .fold(f64::MAX, f64::min);
    assert!((expected - second_order(4.0, beta)).abs() < 1e-12);
    let mut gaps = Vec::new();
    for dt in [0.02, 0.01, 0.005] {
        let found = tau_c(&lin(
            law(offsets.clone()),
            &state,
            12.0,
            dt,
            OwnState::Delayed,
        ));
        gaps.push((expected - found).abs());
    }
    // Within 4 % at dt = 0.02 s, and the gap shrinks with dt (first order).
    assert!(gaps[0] < 0.04 * expected, "{gaps:?}, expected {expected}");
    assert!(
        gaps[1] < 0.6 * gaps[0] && gaps[2] < 0.6 * gaps[1],
        "{gaps:?}"
    );
}

#[test]
fn the_lifted_system_is_stable_below_d_c_and_unstable_above() {
    // A short delay (a strong gain) keeps the lifted matrix small: 9n(d+1) square.
    let law = ControllerFactory::of(FirstOrder {
        gain: 5.0,
        mean: false,
    });
    let l = lin(law, &ring(4), 15.0, 0.02, OwnState::Delayed);
    let d_c = tau_c(&l) / l.dt;
    assert!(d_c > 1.0 && d_c < 20.0, "{d_c}");
    let below = dominant(lifted(&l, d_c.floor() as usize))
        .expect("modes")
        .norm();
    let above = dominant(lifted(&l, d_c.ceil() as usize))
        .expect("modes")
        .norm();
    assert!(
        below < 1.0 && above > 1.0,
        "d_c {d_c}: |z| {below} then {above}"
    );
}
