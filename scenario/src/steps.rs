//! Sim time and steps: the time of a step as the files write it, and the step of a
//! time (a kill's, a fault's, the first one a time reaches).

/// The time of step k, k·dt rounded to dt's decimals (0.82, not 0.8200000000000001),
/// so the CSVs and events read as the steps were meant.
pub fn step_time(step: u64, dt: f64) -> f64 {
    let t = step as f64 * dt;
    let decimals = format!("{dt}")
        .split_once('.')
        .map_or(0, |(_, frac)| frac.len().min(12)) as i32;
    let scale = 10f64.powi(decimals);
    let rounded = (t * scale).round() / scale;
    if rounded.is_finite() {
        rounded
    } else {
        t
    }
}

/// The step at which a kill scheduled at sim time `at` takes effect.
pub fn kill_step(at: f64, dt: f64) -> u64 {
    (at / dt).round() as u64
}

/// The first step whose sim time reaches `t` (`u64::MAX` for a time no step reaches).
pub fn first_step_at(t: f64, dt: f64) -> u64 {
    let mut k = (t / dt).floor().max(0.0) as u64;
    k = k.saturating_sub(1);
    // A step count near u64::MAX is never reached: no loop up to it.
    while (k as f64) * dt < t {
        match k.checked_add(1) {
            Some(next) if next < u64::MAX / 2 => k = next,
            _ => return u64::MAX,
        }
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_step_at_a_time_never_loops_or_overflows() {
        assert_eq!(first_step_at(0.0, 0.02), 0);
        assert_eq!(first_step_at(1.0, 0.02), 50);
        assert_eq!(first_step_at(1.01, 0.02), 51);
        assert_eq!(first_step_at(1e18, 0.02), u64::MAX);
        assert_eq!(first_step_at(f64::MAX, 0.02), u64::MAX);
    }
}
