//! Box-Muller in single precision, from two 32-bit words, with its own logarithm, sine
//! and cosine: only IEEE-754 +, −, ×, ÷, √ and integer operations, evaluated as written
//! (Rust never fuses a multiply and an add on its own). So every build, scalar or
//! vector, on every IEEE-754 machine gives the same bits, and docs/model.md can state
//! the numbers exactly. libm's `ln` and `sin_cos` are scalar calls whose last bit may
//! differ between libraries.
//!
//! Accuracy: within 1e-6 of the double-precision Box-Muller of the same words (tested),
//! that is about one part in 10^7 of the noise; the radius is cut at
//! sqrt(64 ln 2) ≈ 6.66, where a normal falls beyond once in 4·10^10 draws.

const SQRT_HALF_BITS: i32 = 0x3F35_04F3;
const LN_2: f32 = std::f32::consts::LN_2;
/// π/2 · 2^-30: one unit of the angle's 32-bit word, a quarter turn being 2^30.
const ANGLE_UNIT: f32 = std::f32::consts::FRAC_PI_2 / 1_073_741_824.0;

/// ln u for u in (0, 1]: u = 2^e · m with m in [√½, √2), and ln m = 2 atanh(s),
/// s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s^11.
#[inline(always)]
pub fn ln(u: f32) -> f32 {
    let bits = u.to_bits() as i32;
    let e = bits.wrapping_sub(SQRT_HALF_BITS) >> 23;
    let m = f32::from_bits(bits.wrapping_sub(e << 23) as u32);
    let s = (m - 1.0) / (m + 1.0);
    let w = s * s;
    let series = 1.0
        + w * (1.0 / 3.0 + w * (1.0 / 5.0 + w * (1.0 / 7.0 + w * (1.0 / 9.0 + w * (1.0 / 11.0)))));
    e as f32 * LN_2 + 2.0 * s * series
}

/// The radius sqrt(−2 ln u) of the uniform u = (⌊a/2⌋ + ½)·2^-31 in (0, 1].
#[inline(always)]
fn radius(a: u32) -> f32 {
    let u = (((a >> 1) as i32) as f32 + 0.5) * (1.0 / 2_147_483_648.0);
    (-2.0 * ln(u)).sqrt()
}

/// (cos θ, sin θ) of θ = 2π·b/2^32: the nearest quarter turn q is taken in integers, and
/// the rest, in [−π/4, π/4], by Taylor series to x^10 and x^9.
#[inline(always)]
fn cos_sin(b: u32) -> (f32, f32) {
    let q = b.wrapping_add(1 << 29) >> 30;
    let x = (b.wrapping_sub(q << 30) as i32) as f32 * ANGLE_UNIT;
    let x2 = x * x;
    let sin = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let cos = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0)))));
    // A quarter turn swaps the two and negates one; signs by bit, so the loop this is
    // inlined into stays free of branches and vectorises.
    let swap = q & 1 != 0;
    let (c, s) = if swap { (sin, cos) } else { (cos, sin) };
    let neg_cos = (q.wrapping_add(1) & 2) << 30;
    let neg_sin = (q & 2) << 30;
    (
        f32::from_bits(c.to_bits() ^ neg_cos),
        f32::from_bits(s.to_bits() ^ neg_sin),
    )
}

/// The two standard normals (r cos θ, r sin θ) of words `a` (radius) and `b` (angle).
#[inline(always)]
pub fn box_muller(a: u32, b: u32) -> (f32, f32) {
    let r = radius(a);
    let (c, s) = cos_sin(b);
    (r * c, r * s)
}

/// The first of them alone, r cos θ.
#[inline(always)]
pub fn box_muller_first(a: u32, b: u32) -> f32 {
    radius(a) * cos_sin(b).0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(a: u32, b: u32) -> (f64, f64) {
        let u = (((a >> 1) as i32) as f32 + 0.5) as f64 / 2_147_483_648.0;
        let r = (-2.0 * u.ln()).sqrt();
        let t = b as f64 * (std::f64::consts::TAU / 4_294_967_296.0);
        (r * t.cos(), r * t.sin())
    }

    #[test]
    fn close_to_double_precision_box_muller() {
        let mut worst = 0.0f64;
        let mut a = 1u32;
        for n in 0..2_000_000u32 {
            // Every quarter turn and its edges, and radii from the extremes inwards.
            a = a.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let b = match n % 4 {
                0 => a.rotate_left(13),
                1 => (n % 4096) << 20,
                2 => u32::MAX - n,
                _ => (1u32 << 29).wrapping_add(n).wrapping_sub(2048),
            };
            let a = if n % 7 == 0 { n } else { a };
            let (z0, z1) = box_muller(a, b);
            let (r0, r1) = reference(a, b);
            worst = worst
                .max((z0 as f64 - r0).abs())
                .max((z1 as f64 - r1).abs());
            assert_eq!(box_muller_first(a, b), z0);
        }
        assert!(worst < 1e-6, "worst error {worst:e}");
    }

    #[test]
    fn extremes() {
        // The smallest uniform, 2^-32, is the largest radius; the largest, 1, is zero.
        assert!((radius(0) as f64 - (64.0 * std::f64::consts::LN_2).sqrt()).abs() < 1e-5);
        assert_eq!(radius(u32::MAX), 0.0);
        assert_eq!(cos_sin(0), (1.0, 0.0));
        assert_eq!(cos_sin(1 << 30), (-0.0, 1.0));
        assert_eq!(cos_sin(2 << 30), (-1.0, -0.0));
        assert_eq!(cos_sin(3 << 30), (0.0, -1.0));
    }

    #[test]
    fn ln_is_close() {
        for k in 0..100_000u32 {
            let u = (k as f32 + 0.5) / 100_000.0;
            let e = (ln(u) as f64 - (u as f64).ln()).abs();
            assert!(
                e <= 2e-7 * (u as f64).ln().abs().max(1e-3),
                "ln({u}) off by {e:e}"
            );
        }
    }
}
