//! Times on the command line: how they are written (`10`, `10s`, `2.5s`, `500ms`) and
//! the ranges each kind takes, so that no later arithmetic on one can overflow.

use swarmrt_scenario::{InputError, Scenario};

/// A non-negative duration in seconds: `10`, `10s`, `2.5s` or `500ms`.
pub fn parse_seconds(s: &str) -> Option<f64> {
    let s = s.trim();
    let (num, scale) = if let Some(ms) = s.strip_suffix("ms") {
        (ms, 1e-3)
    } else if let Some(sec) = s.strip_suffix('s') {
        (sec, 1.0)
    } else {
        (s, 1.0)
    };
    let v = num.trim().parse::<f64>().ok()? * scale;
    (v.is_finite() && v >= 0.0).then_some(v)
}

/// clap value parser for [`parse_seconds`].
pub fn seconds_arg(s: &str) -> Result<f64, String> {
    parse_seconds(s).ok_or_else(|| format!("`{s}`: expected a time >= 0, e.g. 0.5s, 500ms or 2"))
}

/// clap value parser: a time > 0 (`2s`, `500ms`).
pub fn positive_seconds_arg(s: &str) -> Result<f64, String> {
    parse_seconds(s)
        .filter(|t| *t > 0.0)
        .ok_or_else(|| format!("`{s}`: expected a time > 0, e.g. 1s or 200ms"))
}

/// The longest timeout a flag takes (s): an hour. Longer is a typo, and would overflow
/// the nanosecond arithmetic of the deadlines.
pub const MAX_TIMEOUT_S: f64 = 3600.0;

/// clap value parser: a timeout in (0, [`MAX_TIMEOUT_S`]] s.
pub fn timeout_arg(s: &str) -> Result<f64, String> {
    parse_seconds(s)
        .filter(|t| *t > 0.0 && *t <= MAX_TIMEOUT_S)
        .ok_or_else(|| {
            format!("`{s}`: expected a time in (0, {MAX_TIMEOUT_S}] s, e.g. 1s or 200ms")
        })
}

/// `--NAME T`: a time of the run, checked to lie in [0, T) of `scenario` (`upto`:
/// [0, T]), so that it can happen, and no step arithmetic on it overflows.
pub fn within_run(name: &str, t: f64, scenario: &Scenario, upto: bool) -> Result<f64, InputError> {
    let end = scenario.duration;
    let inside = if upto { t <= end } else { t < end };
    if t.is_finite() && t >= 0.0 && inside {
        Ok(t)
    } else {
        Err(InputError::range(
            name,
            t,
            format!(
                "must be in [0, {end}{} s (the run's duration is {end} s)",
                if upto { "]" } else { ")" }
            ),
        ))
    }
}
