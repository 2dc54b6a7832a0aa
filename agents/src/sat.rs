//! Smooth saturation, the paper's eq. (2).

use glam::DVec3;

/// `sat(x, m) = m · tanh(|x| / m) · x / |x|`, with `sat(0, m) = 0`.
///
/// The common path is the literal formula so that it agrees with other
/// implementations of the paper to the last bit where it can. Inputs so large that
/// `|x|` overflows are rescaled first, so a huge command still saturates to `m` in
/// its own direction instead of collapsing to zero.
pub fn sat(x: DVec3, m: f64) -> DVec3 {
    let n = x.length();
    if n == 0.0 {
        return DVec3::ZERO;
    }
    if n.is_finite() {
        return m * (n / m).tanh() * (x / n);
    }
    // |x| overflowed (or x holds an infinity): keep the direction, magnitude m.
    let scale = x.abs().max_element();
    if !scale.is_finite() {
        // Infinite components: the direction is that of the infinite ones.
        let dir = DVec3::new(
            inf_sign(x.x, scale),
            inf_sign(x.y, scale),
            inf_sign(x.z, scale),
        );
        return m * dir.normalize_or_zero();
    }
    let y = x / scale;
    m * (y / y.length())
}

fn inf_sign(c: f64, scale: f64) -> f64 {
    if c.abs() == scale {
        c.signum()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_vector_maps_to_zero() {
        assert_eq!(sat(DVec3::ZERO, 4.0), DVec3::ZERO);
        assert_eq!(sat(DVec3::new(0.0, -0.0, 0.0), 8.0).length(), 0.0);
    }

    #[test]
    fn small_inputs_pass_almost_unchanged() {
        let x = DVec3::new(1e-3, -2e-3, 5e-4);
        let y = sat(x, 4.0);
        assert!((y - x).length() < 1e-9, "{y:?}");
    }

    #[test]
    fn magnitude_is_below_max_and_direction_kept() {
        for &(x, m) in &[
            (DVec3::new(3.0, 4.0, 0.0), 4.0),
            (DVec3::new(-10.0, 2.0, 7.0), 8.0),
            (DVec3::new(0.0, 0.0, -0.5), 1.0),
        ] {
            let y = sat(x, m);
            let expected = m * (x.length() / m).tanh();
            assert!((y.length() - expected).abs() < 1e-12);
            assert!(y.length() < m);
            assert!((y.normalize() - x.normalize()).length() < 1e-12);
        }
    }

    #[test]
    fn huge_inputs_saturate_to_max_in_their_direction() {
        let y = sat(DVec3::new(1e300, -1e300, 0.0), 4.0);
        assert!((y.length() - 4.0).abs() < 1e-12, "{y:?}");
        assert!(y.x > 0.0 && y.y < 0.0 && y.z == 0.0);

        let y = sat(DVec3::new(f64::INFINITY, 1.0, 0.0), 8.0);
        assert_eq!(y, DVec3::new(8.0, 0.0, 0.0));

        let y = sat(DVec3::new(1e200, 0.0, 0.0), 2.0);
        assert_eq!(y, DVec3::new(2.0, 0.0, 0.0));
    }
}
