//! A sweep's parameters as paths into the scenario (`params.tau`, `noise.sigma_p.mean`),
//! and the special ones (`base`, `reading`, `noise.scale`): what a path names, and a
//! scenario with one of them set.

use swarmrt_agents::{NoiseSchedule, Sine};
use swarmrt_scenario::Scenario;

use crate::paper::READINGS;

/// Parameters that are not a plain scenario field.
pub(super) const SPECIAL: [&str; 3] = ["base", "reading", "noise.scale"];

/// An axis value: a number or a word.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Num(f64),
    Text(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Num(x) => write!(f, "{x}"),
            Value::Text(t) => f.write_str(t),
        }
    }
}

impl Value {
    pub(super) fn of(v: &toml::Value) -> Option<Value> {
        match v {
            toml::Value::Float(x) => Some(Value::Num(*x)),
            toml::Value::Integer(i) => Some(Value::Num(*i as f64)),
            toml::Value::String(s) => Some(Value::Text(s.clone())),
            toml::Value::Boolean(b) => Some(Value::Text(b.to_string())),
            _ => None,
        }
    }

    pub fn num(&self) -> Option<f64> {
        match self {
            Value::Num(x) => Some(*x),
            Value::Text(_) => None,
        }
    }
}

/// The scenario as a TOML tree.
pub(super) fn tree(s: &Scenario) -> toml::Value {
    toml::Value::try_from(s).unwrap_or(toml::Value::Table(Default::default()))
}

/// The value at a dotted path of the scenario, if it is a plain (non-table) field.
pub(crate) fn leaf(s: &Scenario, path: &str) -> Option<toml::Value> {
    let mut v = tree(s);
    for key in path.split('.') {
        v = v.get(key)?.clone();
    }
    (!v.is_table() && !v.is_array()).then_some(v)
}

/// Every plain field of the scenario, and the special parameters.
pub(super) fn known_params(s: &Scenario) -> Vec<String> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        if let toml::Value::Table(t) = v {
            for (k, v) in t {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(&path, v, out);
            }
        } else if !v.is_array() && prefix != "name" && prefix != "seed" {
            out.push(prefix.to_string());
        }
    }
    let mut out = Vec::new();
    walk("", &tree(s), &mut out);
    out.extend(SPECIAL.iter().map(|s| s.to_string()));
    out
}

/// `s` with `param` set to `v`, validated; the message says what is wrong.
pub fn apply(s: &Scenario, param: &str, v: &Value) -> Result<Scenario, String> {
    let mut out = match (param, v) {
        ("base", Value::Text(name)) => {
            let mut b = Scenario::load(name).map_err(|e| e.to_string())?;
            b.seed = s.seed;
            // The controller's parameters are the sweep's, not the base's.
            if b.controller.is_empty() {
                b.controller = s.controller.clone();
            }
            b
        }
        ("reading", Value::Text(name)) => {
            let reading = READINGS
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, r)| *r)
                .ok_or_else(|| {
                    let names: Vec<&str> = READINGS.iter().map(|(n, _)| *n).collect();
                    format!("must be one of {}", names.join(", "))
                })?;
            Scenario {
                reading,
                ..s.clone()
            }
        }
        ("noise.scale", Value::Num(k)) => scale_noise(s, *k)?,
        ("base" | "reading", Value::Num(_)) => return Err("must be a word".into()),
        ("noise.scale", Value::Text(_)) => return Err("must be a number".into()),
        _ => set_leaf(s, param, v)?,
    };
    out.validate().map_err(|e| e.to_string())?;
    out.name = s.name.clone();
    Ok(out)
}

/// The base noise schedule (the paper's when the base has none) times `k`.
pub(super) fn scale_noise(s: &Scenario, k: f64) -> Result<Scenario, String> {
    if !(k.is_finite() && k >= 0.0) {
        return Err("must be a finite factor >= 0".into());
    }
    let n = s.noise.unwrap_or(NoiseSchedule::PAPER);
    let scale = |x: Sine| Sine {
        mean: x.mean * k,
        amp: x.amp * k,
        ..x
    };
    let noise = NoiseSchedule {
        sigma_p: scale(n.sigma_p),
        sigma_v: scale(n.sigma_v),
        sigma_u: scale(n.sigma_u),
    };
    Ok(Scenario {
        noise: (k > 0.0).then_some(noise),
        ..s.clone()
    })
}

/// Sets a plain field by its dotted path, keeping its type.
pub(super) fn set_leaf(s: &Scenario, path: &str, v: &Value) -> Result<Scenario, String> {
    let old = leaf(s, path).ok_or_else(|| format!("`{path}` is not a scenario parameter"))?;
    let new = match (&old, v) {
        (toml::Value::Integer(_), Value::Num(x)) if x.fract() == 0.0 && x.abs() < 9e15 => {
            toml::Value::Integer(*x as i64)
        }
        (toml::Value::Integer(_), _) => return Err("must be a whole number".into()),
        (toml::Value::Float(_), Value::Num(x)) => toml::Value::Float(*x),
        (toml::Value::Float(_), Value::Text(_)) => return Err("must be a number".into()),
        (toml::Value::String(_), Value::Text(t)) => toml::Value::String(t.clone()),
        (toml::Value::Boolean(_), Value::Text(t)) if t == "true" || t == "false" => {
            toml::Value::Boolean(t == "true")
        }
        _ => return Err(format!("must be like `{old}`")),
    };
    let mut root = tree(s);
    let mut slot = &mut root;
    for key in path.split('.') {
        slot = slot
            .get_mut(key)
            .ok_or_else(|| format!("`{path}` is not a scenario parameter"))?;
    }
    *slot = new;
    root.try_into::<Scenario>().map_err(|e| e.to_string())
}
