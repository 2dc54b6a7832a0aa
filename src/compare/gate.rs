//! What lets `compare` gate a change: whether two runs are alike enough to compare, and
//! `--fail-if` thresholds on a run against the first (the reference).
//!
//! A threshold is `METRIC OP VALUE`: `step.p99 > 1.10x` (more than 1.10 times the
//! reference's), `misses > 0` (an absolute bound). Pure code: the CLI reads the runs and
//! exits 1 if any threshold is broken.

use super::Row;
use swarmrt_record::misses::Cause;

/// The figures a threshold can name, with their unit.
pub const METRICS: [(&str, &str); 11] = [
    ("step.p50", "µs"),
    ("step.p99", "µs"),
    ("step.p999", "µs"),
    ("tick_jitter.p99", "µs"),
    ("misses", ""),
    ("stale", ""),
    ("deaths", ""),
    ("rows_lost", ""),
    ("path_length", "m"),
    ("final_gamma", ""),
    ("wall", "s"),
];

/// A comparison of a threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    Gt,
    Ge,
    Lt,
    Le,
}

impl Op {
    fn holds(self, a: f64, b: f64) -> bool {
        match self {
            Op::Gt => a > b,
            Op::Ge => a >= b,
            Op::Lt => a < b,
            Op::Le => a <= b,
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Op::Gt => ">",
            Op::Ge => ">=",
            Op::Lt => "<",
            Op::Le => "<=",
        }
    }
}

/// `--fail-if METRIC OP VALUE`: the run fails the gate when the comparison holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Threshold {
    pub metric: String,
    pub op: Op,
    pub value: f64,
    /// `VALUEx`: a multiple of the reference's figure.
    pub ratio: bool,
}

impl std::fmt::Display for Threshold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = if self.ratio { "x" } else { "" };
        write!(f, "{} {} {}{x}", self.metric, self.op.symbol(), self.value)
    }
}

/// The late states of one cause, `misses.<cause>`, and those the machine does not
/// explain, `misses.not_machine`: every cause but `machine_stall`.
pub const NOT_MACHINE: &str = "misses.not_machine";

/// Whether `metric` is one a threshold can name.
fn is_metric(metric: &str) -> bool {
    METRICS.iter().any(|(m, _)| *m == metric)
        || metric == NOT_MACHINE
        || metric
            .strip_prefix("misses.")
            .is_some_and(|c| Cause::ALL.iter().any(|k| k.name() == c))
}

/// Parses `METRIC OP VALUE[x]`, e.g. `step.p99 > 1.10x`; the message names what is wrong.
pub fn parse_threshold(s: &str) -> Result<Threshold, String> {
    let names: Vec<&str> = METRICS.iter().map(|(m, _)| *m).collect();
    let causes: Vec<&str> = Cause::ALL.iter().map(|c| c.name()).collect();
    let form = || {
        format!(
            "`{s}`: expected METRIC OP VALUE with spaces between them, e.g. 'step.p99 > 1.10x' or 'misses > 0', with METRIC one of {}, misses.CAUSE (CAUSE one of {}), {NOT_MACHINE}, and OP one of > >= < <=",
            names.join(", "),
            causes.join(", ")
        )
    };
    let parts: Vec<&str> = s.split_whitespace().collect();
    let [metric, op, value] = parts[..] else {
        return Err(form());
    };
    if !is_metric(metric) {
        return Err(form());
    }
    let op = match op {
        ">" => Op::Gt,
        ">=" => Op::Ge,
        "<" => Op::Lt,
        "<=" => Op::Le,
        _ => return Err(form()),
    };
    let (number, ratio) = match value.strip_suffix('x') {
        Some(n) => (n, true),
        None => (value, false),
    };
    let value: f64 = number
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(form)?;
    Ok(Threshold {
        metric: metric.to_string(),
        op,
        value,
        ratio,
    })
}

/// Row `r`'s figure `metric`, if it has one (a `simulate` run has no latency).
pub fn figure(r: &Row, metric: &str) -> Option<f64> {
    match metric {
        "step.p50" => r.step_p50_us,
        "step.p99" => r.step_p99_us,
        "step.p999" => r.step_p999_us,
        "tick_jitter.p99" => r.tick_jitter_p99_us,
        "misses" => r.misses.map(|m| m as f64),
        "stale" => r.stale.map(|m| m as f64),
        "deaths" => r.deaths.map(|m| m as f64),
        "rows_lost" => r.rows_lost.map(|m| m as f64),
        "path_length" => Some(r.path_length),
        "final_gamma" => r.final_gamma,
        "wall" => r.wall_s,
        NOT_MACHINE => r.misses.map(|m| {
            let machine = r.misses_by_cause.get("machine_stall").copied().unwrap_or(0);
            m.saturating_sub(machine) as f64
        }),
        m => {
            let cause = m.strip_prefix("misses.")?;
            r.misses
                .map(|_| r.misses_by_cause.get(cause).copied().unwrap_or(0) as f64)
        }
    }
}

/// `factor` times `reference`, read as a change of its size: 0.9x is 10 % below the
/// reference and 1.25x 25 % above it, whatever the reference's sign (a plain product
/// would put 0.9x of −0.02 above it, and a run at 0.99x below).
fn scaled(reference: f64, factor: f64) -> f64 {
    reference + (factor - 1.0) * reference.abs()
}

/// One broken threshold: which run, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Broken {
    pub run: String,
    pub threshold: String,
    pub why: String,
}

/// Every run after the first against every threshold.
pub fn check(rows: &[Row], thresholds: &[Threshold]) -> Vec<Broken> {
    let Some((first, rest)) = rows.split_first() else {
        return Vec::new();
    };
    rest.iter()
        .flat_map(|r| thresholds.iter().filter_map(|t| judge(r, Some(first), t)))
        .collect()
}

/// One run against absolute thresholds (`run --fail-if`): a ratio has no reference and
/// is refused when parsed ([`parse_absolute`]).
pub fn check_alone(r: &Row, thresholds: &[Threshold]) -> Vec<Broken> {
    thresholds
        .iter()
        .filter_map(|t| judge(r, None, t))
        .collect()
}

/// [`parse_threshold`] of a threshold with no reference run: `VALUEx` is refused.
pub fn parse_absolute(s: &str) -> Result<Threshold, String> {
    let t = parse_threshold(s)?;
    if t.ratio {
        return Err(format!(
            "`{s}`: a ratio needs a reference run: gate it with `swarmrt compare BASELINE RUN --fail-if '{s}'`, or give a bound ('step.p99 > 5000')"
        ));
    }
    Ok(t)
}

/// Whether run `r` breaks `t` (a ratio against `reference`), and why.
fn judge(r: &Row, reference: Option<&Row>, t: &Threshold) -> Option<Broken> {
    let broken = |why: String| Broken {
        run: r.label.clone(),
        threshold: t.to_string(),
        why,
    };
    let Some(v) = figure(r, &t.metric) else {
        return Some(broken(format!(
            "it has no {} (a run of `simulate`?)",
            t.metric
        )));
    };
    let (bound, against) = if t.ratio {
        match reference.and_then(|f| figure(f, &t.metric)) {
            Some(reference) => (
                scaled(reference, t.value),
                format!(" ({:.2}x the reference's {reference})", v / reference),
            ),
            None => return Some(broken(format!("the reference has no {}", t.metric))),
        }
    } else {
        (t.value, String::new())
    };
    t.op.holds(v, bound)
        .then(|| broken(format!("{} = {v}{against}", t.metric)))
}

/// The first way run `r` is not like `first`: another scenario, swarm size, length,
/// step, engine or budget. Such runs compare only under `--force`. A replay is like any
/// run of its scenario: it has the timing of the run it replays, and no latency.
/// Whether `r` ran on another machine than `first` (another CPU model or CPU count):
/// its latency figures then compare the machines as much as the builds.
pub fn other_machine(first: &Row, r: &Row) -> Option<String> {
    let known = !first.machine_cpu.is_empty() && !r.machine_cpu.is_empty();
    (known && (first.machine_cpu != r.machine_cpu || first.machine_cores != r.machine_cores)).then(|| {
        format!(
            "{} ran on another machine than {}: {} with {} CPUs against {} with {} CPUs; its latency compares the machines as much as the runs",
            r.label, first.label, r.machine_cpu, r.machine_cores, first.machine_cpu, first.machine_cores
        )
    })
}

pub fn unlike(first: &Row, r: &Row) -> Option<String> {
    let replay = first.engine == "replay" || r.engine == "replay";
    let pairs = [
        ("scenario", first.scenario.clone(), r.scenario.clone()),
        ("agents", first.agents.to_string(), r.agents.to_string()),
        (
            "duration (s)",
            first.duration_s.to_string(),
            r.duration_s.to_string(),
        ),
        ("dt (s)", first.dt.to_string(), r.dt.to_string()),
        ("engine", first.engine.clone(), r.engine.clone()),
        (
            "budget (µs)",
            first.budget_us.map_or("-".into(), |b| b.to_string()),
            r.budget_us.map_or("-".into(), |b| b.to_string()),
        ),
    ];
    pairs
        .into_iter()
        .filter(|(what, _, _)| !(replay && matches!(*what, "engine" | "budget (µs)")))
        .find(|(_, a, b)| a != b)
        .map(|(what, a, b)| {
            format!(
                "{} differs in {what} from {}: {b} against {a}",
                r.label, first.label
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(label: &str, p99: f64, misses: u64) -> Row {
        Row {
            label: label.into(),
            scenario: "nominal-fda".into(),
            engine: "run realtime".into(),
            agents: 10,
            duration_s: 2.0,
            dt: 0.02,
            budget_us: Some(20_000.0),
            step_p99_us: Some(p99),
            misses: Some(misses),
            ..Row::default()
        }
    }

    #[test]
    fn thresholds_parse_or_say_the_form() {
        let t = parse_threshold("step.p99 > 1.10x").unwrap();
        assert_eq!(
            (t.metric.as_str(), t.op, t.value, t.ratio),
            ("step.p99", Op::Gt, 1.1, true)
        );
        assert_eq!(t.to_string(), "step.p99 > 1.1x");
        let t = parse_threshold("misses.compute_overrun > 0").unwrap();
        let mut r = row("b", 1.0, 5);
        r.misses_by_cause.insert("compute_overrun".into(), 4);
        r.misses_by_cause.insert("machine_stall".into(), 1);
        assert_eq!(figure(&r, &t.metric), Some(4.0));
        assert_eq!(figure(&r, NOT_MACHINE), Some(4.0));
        assert_eq!(figure(&r, "misses.frozen"), Some(0.0));
        assert!(parse_threshold("misses.lazy > 0").is_err());
        let t = parse_threshold("misses >= 3").unwrap();
        assert_eq!((t.op, t.value, t.ratio), (Op::Ge, 3.0, false));
        for bad in [
            "step.p99 >",
            "p99 > 1",
            "misses => 1",
            "misses > abc",
            "misses > infx",
        ] {
            let e = parse_threshold(bad).unwrap_err();
            assert!(e.contains("expected METRIC OP VALUE"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_run_breaks_a_ratio_or_a_bound_and_the_reference_is_never_judged() {
        let rows = [
            row("clean", 1000.0, 0),
            row("same", 1050.0, 0),
            row("slow", 31_000.0, 49),
        ];
        let gate = [
            parse_threshold("step.p99 > 1.10x").unwrap(),
            parse_threshold("misses > 0").unwrap(),
        ];
        let broken = check(&rows, &gate);
        assert_eq!(broken.len(), 2, "{broken:?}");
        assert!(broken.iter().all(|b| b.run == "slow"));
        assert!(
            broken[0].why.contains("31.00x the reference's 1000"),
            "{}",
            broken[0].why
        );
        assert!(check(&rows[..2], &gate).is_empty());
    }

    #[test]
    fn runs_of_another_length_or_engine_are_unlike() {
        let a = row("a", 1.0, 0);
        assert_eq!(unlike(&a, &row("b", 2.0, 3)), None);
        let b = Row {
            duration_s: 12.0,
            ..row("b", 1.0, 0)
        };
        let why = unlike(&a, &b).unwrap();
        assert!(
            why.contains("b differs in duration (s) from a: 12 against 2"),
            "{why}"
        );
        let c = Row {
            engine: "simulate".into(),
            ..row("c", 1.0, 0)
        };
        assert!(unlike(&a, &c).unwrap().contains("engine"));
    }

    #[test]
    fn a_ratio_of_a_negative_reference_keeps_its_direction() {
        assert_eq!(scaled(2.0, 1.25), 2.5);
        assert_eq!(scaled(2.0, 0.9), 1.8);
        // gamma −0.0218: 0.9x is 10 % lower, not 10 % nearer 0.
        let bound = scaled(-0.0218, 0.9);
        assert!((bound - -0.02398).abs() < 1e-12, "{bound}");
        let op = parse_threshold("final_gamma < 0.9x").unwrap().op;
        assert!(
            !op.holds(-0.0218 * 0.99, bound),
            "a run at 0.99x of the reference passes"
        );
        assert!(op.holds(-0.03, bound));
    }

    #[test]
    fn a_bad_threshold_says_spaces_are_needed_and_lists_the_causes() {
        let e = parse_threshold("misses>0").unwrap_err();
        assert!(e.contains("with spaces between them"), "{e}");
        let e = parse_threshold("misses.compute > 0").unwrap_err();
        assert!(
            e.contains("compute_overrun") && e.contains("late_wake"),
            "{e}"
        );
    }
}
