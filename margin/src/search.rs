//! The critical delay: where a root of the delayed system first reaches the unit circle.

use nalgebra::{Complex, DMatrix, SMatrix};
use serde::Serialize;

use crate::lifted::{dominant, lifted};
use crate::{Linear, MarginError};

type C = Complex<f64>;

/// How the frequencies are searched.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Search {
    /// The lowest frequency searched (rad/step): slower modes are not looked for.
    pub omega_min: f64,
    /// Frequencies on the first pass, spaced evenly in log ω from `omega_min` to π.
    pub points: usize,
    /// Delays beyond this many steps are reported as "beyond", not found.
    pub max_delay_steps: f64,
}

impl Default for Search {
    fn default() -> Self {
        Search {
            omega_min: 1e-4,
            points: 120,
            max_delay_steps: 1e4,
        }
    }
}

/// The most delay steps [`Search::max_delay_steps`] may ask for.
pub const MAX_DELAY_STEPS: u64 = 1_000_000;

/// A root of the characteristic equation on the unit circle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Crossing {
    /// Its frequency (rad/step).
    pub omega: f64,
    /// The smallest delay (steps, real) at which the root is there.
    pub delay_steps: f64,
    /// How much each agent moves in the mode (|δp_i|, the largest 1).
    pub amplitude: Vec<f64>,
}

/// What the search found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Margin {
    /// The first crossing (smallest delay), if one is below `max_delay_steps`.
    pub critical: Option<Crossing>,
    /// The largest |z| without delay, the flock's own modes at z = 1 left out: the
    /// equilibrium's stability margin at d = 0 (below 1).
    pub radius_without_delay: f64,
    /// Every crossing found, by frequency.
    pub crossings: Vec<Crossing>,
    /// How many eigenvalue problems were solved.
    pub solves: usize,
}

/// Finds the smallest common delay at which `lin` turns unstable.
pub fn critical_delay(lin: &Linear, search: Search) -> Result<Margin, MarginError> {
    let radius = match dominant(lifted(lin, 0)) {
        Some(z) if z.norm() >= 1.0 => {
            return Err(MarginError::UnstableWithoutDelay {
                modulus: z.norm(),
                re: z.re,
                im: z.im,
            })
        }
        Some(z) => z.norm(),
        None => 0.0,
    };
    let solves = std::cell::Cell::new(0);
    let count = |omega: f64| -> Result<usize, MarginError> {
        solves.set(solves.get() + 1);
        Ok(spectrum(lin, omega)?
            .iter()
            .filter(|m| m.norm() > 1.0)
            .count())
    };
    let points = search.points.max(2);
    let (lo, hi) = (search.omega_min.ln(), std::f64::consts::PI.ln());
    // The grid's ends are exact, so that the last point is π, not a rounding above it.
    let grid: Vec<f64> = (0..points)
        .map(|k| match k {
            0 => search.omega_min,
            k if k == points - 1 => std::f64::consts::PI,
            k => (lo + (hi - lo) * k as f64 / (points - 1) as f64).exp(),
        })
        .collect();
    let counts = grid
        .iter()
        .map(|&w| count(w))
        .collect::<Result<Vec<_>, _>>()?;
    let mut crossings = Vec::new();
    for k in 1..points {
        if counts[k] == counts[k - 1] {
            continue;
        }
        let (mut a, mut b, ca) = (grid[k - 1], grid[k], counts[k - 1]);
        while b / a - 1.0 > 1e-7 {
            let mid = (a * b).sqrt();
            if count(mid)? == ca {
                a = mid;
            } else {
                b = mid;
            }
        }
        let omega = (a * b).sqrt();
        crossings.push(crossing(lin, omega)?);
    }
    let solves = solves.get() + crossings.len();
    let critical = crossings
        .iter()
        .filter(|c| c.delay_steps <= search.max_delay_steps)
        .min_by(|x, y| x.delay_steps.total_cmp(&y.delay_steps))
        .cloned();
    Ok(Margin {
        critical,
        radius_without_delay: radius,
        crossings,
        solves,
    })
}

/// The crossing at `omega`: the eigenvalue nearest the unit circle, its delay and mode.
fn crossing(lin: &Linear, omega: f64) -> Result<Crossing, MarginError> {
    let (m, r) = characteristic(lin, omega)?;
    let all = eigenvalues(&m).ok_or(MarginError::NoConvergence { omega })?;
    let off = |z: &C| z.norm().ln().abs();
    let nearest = all.iter().map(off).fold(f64::INFINITY, f64::min);
    // The nearest pair (μ, μ̄) of the real form: which of them M has, its eigenvector
    // says (inverse iteration converges to a small residual only there).
    let scale = m.norm().max(1.0);
    let mut best: Option<(f64, DMatrix<C>)> = None;
    for mu in all
        .iter()
        .filter(|z| off(z) <= nearest * (1.0 + 1e-6) + 1e-12)
    {
        let Some((y, residual)) = eigenvector(&m, *mu) else {
            continue;
        };
        if residual > 1e-6 * scale {
            continue;
        }
        let delay = mu.arg().rem_euclid(std::f64::consts::TAU) / omega;
        if best.as_ref().is_none_or(|(d, _)| delay < *d) {
            best = Some((delay, y));
        }
    }
    let (delay_steps, y) = best.ok_or(MarginError::NoEigenvector { omega })?;
    let amplitude: Vec<f64> = (0..lin.n)
        .map(|i| {
            let u = SMatrix::<C, 3, 1>::from_fn(|row, _| y[(3 * i + row, 0)]);
            (r[i] * u).fixed_rows::<3>(0).norm()
        })
        .collect();
    let top = amplitude
        .iter()
        .copied()
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    Ok(Crossing {
        omega,
        delay_steps,
        amplitude: amplitude.iter().map(|a| a / top).collect(),
    })
}

/// An eigenvector of `m` for `mu` by inverse iteration, and its residual ‖(m − μ)y‖.
fn eigenvector(m: &DMatrix<C>, mu: C) -> Option<(DMatrix<C>, f64)> {
    let n = m.nrows();
    let shifted = m - DMatrix::<C>::identity(n, n) * (mu * C::new(1.0 + 1e-10, 0.0));
    let lu = shifted.lu();
    let mut y = DMatrix::<C>::from_element(n, 1, C::new(1.0, 0.0));
    for _ in 0..3 {
        y = lu.solve(&y)?;
        let norm = y.norm();
        if !norm.is_finite() || norm == 0.0 {
            return None;
        }
        y /= C::new(norm, 0.0);
    }
    let residual = (m * &y - &y * mu).norm();
    Some((y, residual))
}

/// The eigenvalues μ (= z^d on a root) at z = e^{iω}.
fn spectrum(lin: &Linear, omega: f64) -> Result<Vec<C>, MarginError> {
    let (m, _) = characteristic(lin, omega)?;
    eigenvalues(&m).ok_or(MarginError::NoConvergence { omega })
}

fn eigenvalues(m: &DMatrix<C>) -> Option<Vec<C>> {
    crate::eig::eigenvalues(m)
}

/// `(I − fc R)⁻¹ (fd R + z⁻¹ g)` at z = e^{iω}, and every agent's R_i = (zI − Φ_i)⁻¹ Γ_i.
fn characteristic(
    lin: &Linear,
    omega: f64,
) -> Result<(DMatrix<C>, Vec<SMatrix<C, 6, 3>>), MarginError> {
    let n = lin.n;
    let z = C::from_polar(1.0, omega);
    let r: Vec<SMatrix<C, 6, 3>> = (0..n)
        .map(|i| {
            let phi = lin.phi[i].map(|x| C::new(x, 0.0));
            let zi = SMatrix::<C, 6, 6>::identity() * z - phi;
            zi.lu()
                .solve(&lin.gamma[i].map(|x| C::new(x, 0.0)))
                .ok_or(MarginError::Singular { omega })
        })
        .collect::<Result<_, _>>()?;
    let times_r = |f: &DMatrix<f64>| {
        let mut out = DMatrix::<C>::zeros(3 * n, 3 * n);
        for (j, rj) in r.iter().enumerate() {
            let block = f.view((0, 6 * j), (3 * n, 6)).map(|x| C::new(x, 0.0));
            out.view_mut((0, 3 * j), (3 * n, 3))
                .copy_from(&(block * rj));
        }
        out
    };
    let a = DMatrix::<C>::identity(3 * n, 3 * n) - times_r(&lin.fc);
    let b = times_r(&lin.fd) + lin.g.map(|x| C::new(x, 0.0)) / z;
    let m = a.lu().solve(&b).ok_or(MarginError::Singular { omega })?;
    Ok((m, r))
}
