//! The delayed linear system for one integer delay d, as one matrix over the state
//! (x[k], …, x[k−d], u[k−1], …, u[k−d−1]).

use nalgebra::{Complex, DMatrix};

use crate::Linear;

/// Eigenvalues within this distance of z = 1 are the flock's own modes (its
/// translation, its common velocity), there at every delay.
pub const FLOCK: f64 = 1e-4;

/// The one-step matrix of the deviations at delay `d` steps: 9n(d + 1) square.
pub fn lifted(lin: &Linear, d: usize) -> DMatrix<f64> {
    let n = lin.n;
    let (nx, nu) = (6 * n, 3 * n);
    let size = (nx + nu) * (d + 1);
    let x = |m: usize| m * nx; // offset of x[k − m]
    let u = |m: usize| nx * (d + 1) + (m - 1) * nu; // offset of u[k − m], m ≥ 1
    let (phi, gamma) = blocks(lin);
    let mut big = DMatrix::zeros(size, size);
    // u[k] = fc x[k] + fd x[k−d] + g u[k−d−1], written into the rows of u[k − 1]'
    // (the next state's newest control) and used by x[k + 1].
    let mut row_u = DMatrix::zeros(nu, size);
    row_u.view_mut((0, x(0)), (nu, nx)).copy_from(&lin.fc);
    let mut fd = row_u.view_mut((0, x(d)), (nu, nx)).clone_owned();
    fd += &lin.fd;
    row_u.view_mut((0, x(d)), (nu, nx)).copy_from(&fd);
    row_u.view_mut((0, u(d + 1)), (nu, nu)).copy_from(&lin.g);
    let row_x = &gamma * &row_u;
    big.view_mut((x(0), 0), (nx, size)).copy_from(&row_x);
    let mut top = big.view((x(0), x(0)), (nx, nx)).clone_owned();
    top += &phi;
    big.view_mut((x(0), x(0)), (nx, nx)).copy_from(&top);
    for m in 1..=d {
        big.view_mut((x(m), x(m - 1)), (nx, nx))
            .fill_with_identity();
    }
    big.view_mut((u(1), 0), (nu, size)).copy_from(&row_u);
    for m in 2..=d + 1 {
        big.view_mut((u(m), u(m - 1)), (nu, nu))
            .fill_with_identity();
    }
    big
}

/// Φ and Γ of the whole swarm (block diagonal).
pub(crate) fn blocks(lin: &Linear) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = lin.n;
    let mut phi = DMatrix::zeros(6 * n, 6 * n);
    let mut gamma = DMatrix::zeros(6 * n, 3 * n);
    for i in 0..n {
        phi.view_mut((6 * i, 6 * i), (6, 6)).copy_from(&lin.phi[i]);
        gamma
            .view_mut((6 * i, 3 * i), (6, 3))
            .copy_from(&lin.gamma[i]);
    }
    (phi, gamma)
}

/// The eigenvalue of largest modulus of `m`, the flock's own modes at z = 1 left out
/// (`None`: there are only those).
pub fn dominant(m: DMatrix<f64>) -> Option<Complex<f64>> {
    crate::eig::eigenvalues(&m.map(|x| Complex::new(x, 0.0)))?
        .iter()
        .copied()
        .filter(|z| (z - Complex::new(1.0, 0.0)).norm() > FLOCK)
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
}
