//! A sweep specification (TOML) and its expansion into validated cells.
//!
//! Every axis value is applied to the base scenario and the result validated before
//! anything runs, so a bad axis is one line naming it and nothing is run.

use std::collections::BTreeMap;

use serde::Deserialize;
use swarmrt_agents::ControllerFactory;
use swarmrt_scenario::{InputError, Scenario};

use super::params::{apply, known_params, leaf, Value, SPECIAL};

/// The outcome metrics a sweep can map (the fields of summary.json's outcome).
pub const METRICS: [&str; 6] = [
    "final_gamma",
    "gamma_last5s_mean",
    "gamma_mean",
    "t_gamma95",
    "path_length",
    "dmin_run",
];

/// The spec as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Names the sweep in titles and files.
    pub name: String,
    /// The scenario every cell starts from: a built-in name or a scenario file.
    pub base: String,
    /// What the cell's runs are called (e.g. "fda").
    #[serde(default = "default_label")]
    pub label: String,
    /// Seeds per cell: 0..seeds.
    #[serde(default = "default_seeds")]
    pub seeds: u64,
    /// The metrics to map: a metric of [`METRICS`], or with a reference `M_ref`,
    /// `M_diff` (cell − reference) or `M_ratio` (cell / reference).
    pub metrics: Vec<String>,
    /// Parameters set in every cell before the axes (e.g. `duration = 10`).
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// One to three axes.
    #[serde(default, rename = "axis")]
    pub axes: Vec<AxisSpec>,
    /// A reference run per cell and seed (same seed, same initial state), e.g. the
    /// reactive controller against FDA.
    #[serde(default)]
    pub reference: Option<ReferenceSpec>,
}

fn default_label() -> String {
    "cell".into()
}

fn default_seeds() -> u64 {
    10
}

/// One axis: a parameter and its values, listed or as an evenly spaced range.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    pub param: String,
    #[serde(default)]
    pub values: Vec<toml::Value>,
    #[serde(default)]
    pub range: Option<RangeSpec>,
}

/// `count` values from `from` to `to`, both included.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeSpec {
    pub from: f64,
    pub to: f64,
    pub count: usize,
}

/// The reference run: its label and what it changes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    pub label: String,
    pub set: BTreeMap<String, toml::Value>,
}

/// A resolved axis.
#[derive(Clone, Debug)]
pub struct Axis {
    pub param: String,
    pub values: Vec<Value>,
}

/// One cell: its value index on each axis, its scenario, and its reference's.
#[derive(Clone, Debug)]
pub struct Cell {
    pub index: Vec<usize>,
    pub scenario: Scenario,
    pub reference: Option<Scenario>,
}

/// A sweep, expanded and validated.
#[derive(Clone, Debug)]
pub struct Sweep {
    pub spec: SweepSpec,
    pub axes: Vec<Axis>,
    /// Every combination of axis values, the last axis fastest.
    pub cells: Vec<Cell>,
    /// A what-if sweep: the run directory whose journal every cell replays.
    pub replay_of: Option<String>,
}

fn err(field: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> InputError {
    InputError::range(field, value, expected)
}

impl Sweep {
    /// Checks the spec against `controller` (an axis of a parameter it neither
    /// declares nor reads is refused) and builds every cell.
    pub fn expand(spec: SweepSpec, controller: &ControllerFactory) -> Result<Sweep, InputError> {
        let base = crate::args::with_controller(Scenario::load(&spec.base)?, controller)?;
        Self::expand_on(spec, controller, base)
    }

    /// [`Sweep::expand`] over `base` instead of the spec's.
    pub(super) fn expand_on(
        spec: SweepSpec,
        controller: &ControllerFactory,
        base: Scenario,
    ) -> Result<Sweep, InputError> {
        if !(1..=3).contains(&spec.axes.len()) {
            return Err(err(
                "axis",
                spec.axes.len(),
                "a sweep has 1 to 3 [[axis]] tables",
            ));
        }
        if !(1..=10_000).contains(&spec.seeds) {
            return Err(err("seeds", spec.seeds, "must be in 1..=10000"));
        }
        check_metrics(&spec)?;
        let axes = spec
            .axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                // A parameter the law does not declare says so before "not in the
                // scenario"; any other axis must exist before it is asked about.
                let declared_first = a.param.starts_with("controller.");
                if declared_first {
                    check_read(i, &a.param, controller)?;
                }
                let axis = resolve_axis(i, a, &base)?;
                if !declared_first {
                    check_read(i, &a.param, controller)?;
                }
                Ok(axis)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut cells = Vec::new();
        for index in combinations(&axes) {
            let c = cell(&spec, &base, &axes, index)?;
            let values = c.scenario.controller.clone();
            controller
                .check(&values, "controller")
                .map_err(|e| InputError::Other(format!("{}: {e}", axis_names(&axes))))?;
            cells.push(c);
        }
        Ok(Sweep {
            spec,
            axes,
            cells,
            replay_of: None,
        })
    }

    /// The axis values of a cell.
    pub fn values(&self, cell: &Cell) -> Vec<&Value> {
        cell.index
            .iter()
            .zip(&self.axes)
            .map(|(&i, a)| &a.values[i])
            .collect()
    }
}

fn check_metrics(spec: &SweepSpec) -> Result<(), InputError> {
    if spec.metrics.is_empty() {
        return Err(err("metrics", "[]", "list at least one metric"));
    }
    for m in &spec.metrics {
        let (base, derived) = split_metric(m);
        let known = METRICS.contains(&base) && (derived.is_none() || spec.reference.is_some());
        if !known {
            return Err(err(
                "metrics",
                format!("`{m}`"),
                format!(
                    "must be one of {}{}",
                    METRICS.join(", "),
                    if spec.reference.is_some() {
                        ", each optionally with _ref, _diff or _ratio"
                    } else {
                        " (_ref, _diff and _ratio need a [reference])"
                    }
                ),
            ));
        }
    }
    Ok(())
}

/// `path_length_ratio` → ("path_length", Some("ratio")).
pub fn split_metric(m: &str) -> (&str, Option<&str>) {
    for suffix in ["ref", "diff", "ratio"] {
        if let Some(base) = m.strip_suffix(&format!("_{suffix}")) {
            if METRICS.contains(&base) {
                return (base, Some(suffix));
            }
        }
    }
    (m, None)
}

/// Every index combination, the last axis fastest.
fn combinations(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                (0..a.values.len()).map(move |i| {
                    let mut p = prefix.clone();
                    p.push(i);
                    p
                })
            })
            .collect();
    }
    out
}

/// "axis 1 (controller.gain)", for the axes of a cell.
fn axis_names(axes: &[Axis]) -> String {
    let names: Vec<String> = axes
        .iter()
        .enumerate()
        .map(|(i, a)| format!("axis {} ({})", i + 1, a.param))
        .collect();
    names.join(", ")
}

/// An axis of `[params]` that the law does not read, or of a controller parameter it
/// does not declare, would vary nothing: refused.
fn check_read(i: usize, param: &str, controller: &ControllerFactory) -> Result<(), InputError> {
    let field = format!("axis {} ({param})", i + 1);
    let name = controller.name();
    if let Some(p) = param.strip_prefix("controller.") {
        if !controller.specs().iter().any(|s| s.name == p) {
            return Err(InputError::Other(format!(
                "{field}: controller `{name}` has no parameter `{p}` ({})",
                controller.declared()
            )));
        }
    }
    if let Some(p) = param.strip_prefix("params.") {
        if !controller.reads_param(p) {
            let reads = controller.declared_reads().unwrap_or_default().join(", ");
            return Err(InputError::Other(format!(
                "{field}: controller `{name}` does not read params.{p} (it reads {reads}, and the model reads tau, v_max and r), so the sweep would vary nothing"
            )));
        }
    }
    Ok(())
}

fn resolve_axis(i: usize, a: &AxisSpec, base: &Scenario) -> Result<Axis, InputError> {
    let field = format!("axis {} ({})", i + 1, a.param);
    if !SPECIAL.contains(&a.param.as_str()) && leaf(base, &a.param).is_none() {
        return Err(err(
            field,
            format!("`{}`", a.param),
            format!(
                "is not a scenario parameter; known: {}",
                known_params(base).join(", ")
            ),
        ));
    }
    let values: Vec<Value> = match (&a.range, a.values.is_empty()) {
        (Some(_), false) => {
            return Err(err(
                field,
                "values and range",
                "give either values or range",
            ))
        }
        (Some(r), true) => {
            if r.count == 0 || !(r.from.is_finite() && r.to.is_finite()) {
                return Err(err(field, "range", "needs finite from, to and count >= 1"));
            }
            (0..r.count)
                .map(|k| {
                    let f = if r.count == 1 {
                        0.0
                    } else {
                        k as f64 / (r.count - 1) as f64
                    };
                    // Ten decimals: 0.1 · 3 is the 0.3 a person wrote, not 0.30000000000000004.
                    Value::Num(((r.from + f * (r.to - r.from)) * 1e10).round() / 1e10)
                })
                .collect()
        }
        (None, _) => a
            .values
            .iter()
            .map(|v| Value::of(v).ok_or_else(|| err(&field, v, "values must be numbers or words")))
            .collect::<Result<_, _>>()?,
    };
    if values.is_empty() {
        return Err(err(field, "[]", "an axis needs at least one value"));
    }
    Ok(Axis {
        param: a.param.clone(),
        values,
    })
}

/// The scenario of one cell (and of its reference), validated.
fn cell(
    spec: &SweepSpec,
    base: &Scenario,
    axes: &[Axis],
    index: Vec<usize>,
) -> Result<Cell, InputError> {
    // The base axis first: every other value applies to the chosen base.
    let mut order: Vec<usize> = (0..axes.len()).collect();
    order.sort_by_key(|&i| axes[i].param != "base");
    let mut s = base.clone();
    for &i in order.iter().take_while(|&&i| axes[i].param == "base") {
        s = apply(&s, "base", &axes[i].values[index[i]]).map_err(|m| {
            err(
                format!("axis {} (base)", i + 1),
                &axes[i].values[index[i]],
                m,
            )
        })?;
    }
    for (param, v) in &spec.set {
        let v = Value::of(v)
            .ok_or_else(|| err(format!("set.{param}"), v, "must be a number or a word"))?;
        s = apply(&s, param, &v).map_err(|m| err(format!("set.{param}"), &v, m))?;
    }
    for &i in order.iter().filter(|&&i| axes[i].param != "base") {
        let v = &axes[i].values[index[i]];
        s = apply(&s, &axes[i].param, v)
            .map_err(|m| err(format!("axis {} ({})", i + 1, axes[i].param), v, m))?;
    }
    let reference = match &spec.reference {
        None => None,
        Some(r) => {
            let mut rs = s.clone();
            for (param, v) in &r.set {
                let v = Value::of(v).ok_or_else(|| {
                    err(
                        format!("reference.set.{param}"),
                        v,
                        "must be a number or a word",
                    )
                })?;
                rs = apply(&rs, param, &v)
                    .map_err(|m| err(format!("reference.set.{param}"), &v, m))?;
            }
            Some(rs)
        }
    };
    Ok(Cell {
        index,
        scenario: s,
        reference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::READINGS;
    use swarmrt_agents::NoiseSchedule;

    fn spec(axes: &str) -> String {
        format!(
            "name = \"t\"\nbase = \"perturbed-fda\"\nseeds = 2\nmetrics = [\"path_length\"]\n{axes}"
        )
    }

    fn law() -> ControllerFactory {
        swarmrt_runtime::engine::default_controller()
    }

    #[test]
    fn axis_values_reach_the_resolved_scenarios() {
        let text = spec(
            "[[axis]]\nparam = \"params.tau\"\nrange = { from = 0.0, to = 0.3, count = 4 }\n\
             [[axis]]\nparam = \"noise.scale\"\nvalues = [0, 2]\n\
             [[axis]]\nparam = \"reading\"\nvalues = [\"default\", \"both\"]\n\
             [set]\nduration = 1.0\nagents = 4\n",
        );
        let s = Sweep::from_toml(&text, "t", &law()).unwrap();
        assert_eq!(s.cells.len(), 4 * 2 * 2);
        let taus: Vec<f64> = s.axes[0].values.iter().filter_map(Value::num).collect();
        assert_eq!(
            taus,
            vec![0.0, 0.1, 0.2, 0.3],
            "ranges round to what a person writes"
        );
        for c in &s.cells {
            let sc = &c.scenario;
            assert_eq!(sc.params.tau, taus[c.index[0]]);
            assert_eq!((sc.agents, sc.duration), (4, 1.0));
            match c.index[1] {
                0 => assert!(sc.noise.is_none()),
                _ => assert_eq!(
                    sc.noise.unwrap().sigma_p.mean,
                    2.0 * NoiseSchedule::PAPER.sigma_p.mean
                ),
            }
            assert_eq!(sc.reading, READINGS[if c.index[2] == 0 { 0 } else { 3 }].1);
        }
        // The last axis varies fastest.
        assert_eq!(s.cells[1].index, vec![0, 0, 1]);
    }

    #[test]
    fn a_reference_and_a_base_axis_apply_in_order() {
        let text = spec(
            "[[axis]]\nparam = \"params.theta\"\nvalues = [0.5]\n\
             [[axis]]\nparam = \"base\"\nvalues = [\"nominal-fda\", \"perturbed-fda\"]\n\
             [reference]\nlabel = \"reactive\"\nset = { \"params.theta\" = 0.0 }\n",
        );
        let s = Sweep::from_toml(&text, "t", &law()).unwrap();
        // The base is chosen first, then theta is applied to it.
        assert_eq!(s.cells[0].scenario.params.theta, 0.5);
        assert!(s.cells[0].scenario.noise.is_none());
        assert!(s.cells[1].scenario.noise.is_some());
        let r = s.cells[1].reference.as_ref().unwrap();
        assert_eq!((r.params.theta, r.params.tau), (0.0, 0.4));
    }

    #[test]
    fn bad_axes_are_one_line_naming_the_axis() {
        let cases = [
            (
                "param = \"params.thta\"\nvalues = [1]",
                "axis 1 (params.thta)",
                "not a scenario parameter",
            ),
            (
                "param = \"params.tau\"\nvalues = [-1.0]",
                "axis 1 (params.tau)",
                "params.tau",
            ),
            (
                "param = \"params.tau\"\nvalues = []",
                "axis 1 (params.tau)",
                "at least one value",
            ),
            (
                "param = \"params.tau\"\nvalues = [\"abc\"]",
                "axis 1 (params.tau)",
                "must be a number",
            ),
            (
                "param = \"agents\"\nvalues = [2.5]",
                "axis 1 (agents)",
                "whole number",
            ),
            (
                "param = \"reading\"\nvalues = [\"literal\"]",
                "axis 1 (reading)",
                "must be one of",
            ),
            (
                "param = \"params.tau\"\nrange = { from = 0.0, to = 1.0, count = 0 }",
                "axis 1 (params.tau)",
                "count >= 1",
            ),
        ];
        for (axis, field, needle) in cases {
            let e = Sweep::from_toml(&spec(&format!("[[axis]]\n{axis}\n")), "t", &law())
                .unwrap_err()
                .to_string();
            assert!(e.contains(field) && e.contains(needle), "{axis}: {e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
        let e = Sweep::from_toml(&spec(""), "t", &law())
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 to 3 [[axis]]"), "{e}");
        let e = Sweep::from_toml(
            &spec("[[axis]]\nparam = \"params.tau\"\nvalues = [0]\n")
                .replace("path_length", "path_length_diff"),
            "t",
            &law(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("need a [reference]"), "{e}");
    }
}
