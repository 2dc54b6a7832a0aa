//! The delay margin of a law: how large a common delay τ its agents tolerate before the
//! flock's equilibrium turns unstable, predicted from the law's linearisation.
//!
//! The method is exact for swarmrt's step semantics (docs/model.md), not an analogy
//! with a continuous-time model:
//! - [`linearise`]: at an equilibrium (every agent's control near zero), the law's own
//!   [`Controller::control`](swarmrt_agents::Controller) is differentiated by central
//!   finite differences in each of its inputs, and so is the model's integration. Any
//!   law works, in Rust or in Python, without a hand-written Jacobian. The inputs are
//!   sorted by the step they come from: the current one (own state under
//!   `own_state = "current"`, true positions under `neighbors = "true"`), the delayed
//!   one (the samples of step k − d) and the delayed controls (ũ_j = u_j[k − d − 1]).
//! - [`critical_delay`]: the deviations then obey
//!   `u[k] = F_c x[k] + F_d x[k−d] + G u[k−d−1]`, `x[k+1] = Φ x[k] + Γ u[k]`. A root of
//!   its characteristic equation on the unit circle, z = e^{iω}, needs
//!   `z^d = μ` for an eigenvalue μ of `(I − F_c R(z))⁻¹ (F_d R(z) + z⁻¹ G)` with
//!   `R(z) = (zI − Φ)⁻¹ Γ`, and |μ| = 1. Sweeping ω over (0, π] finds every such
//!   point; each gives the delays d = (arg μ + 2πm)/ω, and the smallest is the
//!   critical delay d_c (in steps, a real number: the integer delays from ⌈d_c⌉ on
//!   are unstable).
//! - [`lifted`]: the same linear system for one integer d as one matrix, whose
//!   spectral radius checks the sweep (in the tests) and the equilibrium's stability
//!   without delay (always).
//!
//! The modes at z = 1 (the flock translating, its common velocity) belong to every
//! delay and are never a loss of stability: they are left out.

mod eig;
pub mod lifted;
pub mod linearise;
pub mod search;

pub use linearise::{linearise, steady_controls, unsteadiness, Linear, Point};
pub use search::{critical_delay, Crossing, Margin, Search};

/// Why a margin cannot be found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MarginError {
    #[error("not an equilibrium: agent {agent}'s control changes by {change:.3e} m/s² in one step from there (a steady state changes it by at most {limit:.1e} m/s²)")]
    NotEquilibrium { agent: u32, change: f64, limit: f64 },
    #[error("the law's control is not differentiable at the equilibrium: agent {agent}'s control jumps in {input} (one-sided slopes {left:.4e} and {right:.4e})")]
    NotDifferentiable {
        agent: u32,
        input: String,
        left: f64,
        right: f64,
    },
    #[error("the law keeps state: agent {agent}'s control at the same inputs was {before:?}, then {after:?} after one nudged call (a law with memory, such as a filter, has no linearisation of its inputs alone)")]
    Stateful {
        agent: u32,
        before: [f64; 3],
        after: [f64; 3],
    },
    #[error("the law's control is not a finite number at the equilibrium (agent {agent})")]
    NotFinite { agent: u32 },
    #[error("the equilibrium is unstable without delay: a mode at |z| = {modulus:.6} (z = {re:.6} {im:+.6}i) grows")]
    UnstableWithoutDelay { modulus: f64, re: f64, im: f64 },
    #[error("--max-delay = {max_delay} s is {steps} steps: must be in (0, {limit}] steps of dt")]
    DelayRange {
        max_delay: f64,
        steps: f64,
        limit: u64,
    },
    #[error("the linear system is singular at ω = {omega:.4e} rad/step")]
    Singular { omega: f64 },
    #[error("the eigenvalues at ω = {omega:.4e} rad/step did not converge")]
    NoConvergence { omega: f64 },
    #[error("no eigenvector for the root on the unit circle at ω = {omega:.4e} rad/step")]
    NoEigenvector { omega: f64 },
}
