//! Eigenvalues of a general complex matrix: nalgebra's Hessenberg reduction, then the
//! shifted QR iteration on it.
//!
//! nalgebra's own Schur iteration is the real double-shift one without exceptional
//! shifts. A flock's symmetric graph gives exactly the spectra it stalls on (eigenvalues
//! in ± pairs, many of one modulus, clusters at zero; a cyclic shift of 8 already fails),
//! so the iteration here is the complex single-shift one of the textbooks (Golub and
//! Van Loan, algorithm 7.5.1 in complex arithmetic) with Wilkinson shifts, and an
//! exceptional shift after 10 and 20 steps without a deflation, as LAPACK's zlahqr.

use nalgebra::{Complex, DMatrix};

type C = Complex<f64>;

/// Steps without a deflation before giving up.
const PATIENCE: usize = 60;

/// The eigenvalues of `m` (`None`: one did not converge in [`PATIENCE`] steps).
pub fn eigenvalues(m: &DMatrix<C>) -> Option<Vec<C>> {
    let n = m.nrows();
    if n == 0 {
        return Some(Vec::new());
    }
    let mut h = nalgebra::Hessenberg::new(m.clone()).unpack_h();
    let scale = h
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let tiny = f64::EPSILON * scale * 1e-3;
    let mut out = Vec::with_capacity(n);
    let mut hi = n - 1;
    let mut steps = 0;
    loop {
        if hi == 0 {
            out.push(h[(0, 0)]);
            break;
        }
        // The active window is lo..=hi, below the last negligible subdiagonal entry.
        let mut lo = hi;
        while lo > 0 {
            let sub = h[(lo, lo - 1)].norm();
            let near = h[(lo, lo)].norm() + h[(lo - 1, lo - 1)].norm();
            if sub <= f64::EPSILON * near || sub <= tiny {
                h[(lo, lo - 1)] = C::new(0.0, 0.0);
                break;
            }
            lo -= 1;
        }
        if lo == hi {
            out.push(h[(hi, hi)]);
            hi -= 1;
            steps = 0;
            continue;
        }
        steps += 1;
        if steps > PATIENCE {
            return None;
        }
        let shift = if steps % 10 == 0 {
            h[(hi, hi)] + 0.75 * h[(hi, hi - 1)].re.abs()
        } else {
            wilkinson(
                h[(hi - 1, hi - 1)],
                h[(hi - 1, hi)],
                h[(hi, hi - 1)],
                h[(hi, hi)],
            )
        };
        qr_step(&mut h, lo, hi, shift);
    }
    Some(out)
}

/// The eigenvalue of [[a, b], [c, d]] nearer d.
fn wilkinson(a: C, b: C, c: C, d: C) -> C {
    let half = (a - d) / 2.0;
    let root = (half * half + b * c).sqrt();
    let (x, y) = (d - b * c / (half + root), d - b * c / (half - root));
    let pick = |z: C| if z.is_finite() { z } else { d };
    let (x, y) = (pick(x), pick(y));
    if (x - d).norm() <= (y - d).norm() {
        x
    } else {
        y
    }
}

/// One explicitly shifted QR step on the Hessenberg window lo..=hi:
/// H − sI = QR, H ← RQ + sI, by Givens rotations.
fn qr_step(h: &mut DMatrix<C>, lo: usize, hi: usize, shift: C) {
    for k in lo..=hi {
        h[(k, k)] -= shift;
    }
    let mut rotations = Vec::with_capacity(hi - lo);
    for k in lo..hi {
        let (a, b) = (h[(k, k)], h[(k + 1, k)]);
        let r = (a.norm_sqr() + b.norm_sqr()).sqrt();
        let (c, s) = if r == 0.0 {
            (C::new(1.0, 0.0), C::new(0.0, 0.0))
        } else {
            (a / r, b / r)
        };
        for j in k..=hi {
            let (x, y) = (h[(k, j)], h[(k + 1, j)]);
            h[(k, j)] = c.conj() * x + s.conj() * y;
            h[(k + 1, j)] = -s * x + c * y;
        }
        rotations.push((c, s));
    }
    for (k, (c, s)) in (lo..hi).zip(rotations) {
        for i in lo..=(k + 2).min(hi) {
            let (x, y) = (h[(i, k)], h[(i, k + 1)]);
            h[(i, k)] = x * c + y * s;
            h[(i, k + 1)] = -x * s.conj() + y * c.conj();
        }
    }
    for k in lo..=hi {
        h[(k, k)] += shift;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn real(m: DMatrix<f64>) -> DMatrix<C> {
        m.map(|x| C::new(x, 0.0))
    }

    #[test]
    fn a_cyclic_shift_which_stalls_nalgebras_schur_is_solved() {
        let n = 16;
        let m = DMatrix::<f64>::from_fn(n, n, |r, c| match (r, c) {
            (0, c) if c == n - 1 => 0.5,
            (r, c) if r == c + 1 => 1.0,
            _ => 0.0,
        });
        assert!(nalgebra::Schur::try_new(m.clone(), f64::EPSILON, 100 * n).is_none());
        let e = eigenvalues(&real(m)).expect("converged");
        assert_eq!(e.len(), n);
        for z in e {
            assert!((z.powi(n as i32) - C::new(0.5, 0.0)).norm() < 1e-12, "{z}");
        }
    }

    #[test]
    fn a_cluster_of_zero_eigenvalues_deflates() {
        // Rank one: one eigenvalue 1 + 2 + … + 12 = 78, the rest exactly zero.
        let n = 12;
        let m = DMatrix::<f64>::from_fn(n, n, |_, c| (c + 1) as f64);
        let mut e: Vec<f64> = eigenvalues(&real(m))
            .expect("converged")
            .iter()
            .map(|z| z.norm())
            .collect();
        e.sort_by(f64::total_cmp);
        assert!((e[n - 1] - 78.0).abs() < 1e-10, "{e:?}");
        assert!(e[..n - 1].iter().all(|z| *z < 1e-6), "{e:?}");
    }

    #[test]
    fn a_complex_triangular_matrix_gives_its_diagonal() {
        let d = [
            C::new(1.0, 2.0),
            C::new(-0.5, 0.1),
            C::new(0.0, -3.0),
            C::new(2.0, 0.0),
        ];
        let m = DMatrix::<C>::from_fn(4, 4, |r, c| match r.cmp(&c) {
            std::cmp::Ordering::Equal => d[r],
            std::cmp::Ordering::Less => C::new((r + c) as f64, 1.0),
            std::cmp::Ordering::Greater => C::new(0.0, 0.0),
        });
        let mut e = eigenvalues(&m).expect("converged");
        for want in d {
            let k = (0..e.len())
                .min_by(|&a, &b| (e[a] - want).norm().total_cmp(&(e[b] - want).norm()))
                .expect("some");
            assert!((e[k] - want).norm() < 1e-12, "{e:?}");
            e.remove(k);
        }
    }
}
