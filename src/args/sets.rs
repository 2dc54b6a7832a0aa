//! `--set PATH=VALUE`: one scenario field set on the command line, by the path a sweep
//! names it by (`params.theta`, `noise.scale`, `controller.gain`).

use clap::Args;
use swarmrt_agents::ControllerFactory;
use swarmrt_scenario::{InputError, Scenario};

use crate::sweep::params::Value;

/// `--set` of `run` and `simulate`.
#[derive(Args, Clone, Debug, Default)]
pub struct SetArgs {
    /// Set a scenario field by its sweep path, after the file and the other flags:
    /// `params.theta=0`, `noise.scale=0.5`, `controller.gain=2`. Repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub sets: Vec<String>,
}

impl SetArgs {
    /// `scenario` for `controller`, with every `--set` applied and checked.
    pub fn apply(
        &self,
        scenario: Scenario,
        controller: &ControllerFactory,
    ) -> Result<Scenario, InputError> {
        let scenario = super::with_controller(scenario, controller)?;
        if self.sets.is_empty() {
            return Ok(scenario);
        }
        // The controller's parameters are in the scenario now, so `controller.NAME`
        // names a field; the law checks the values set once more.
        super::with_controller(apply_sets(scenario, &self.sets)?, controller)
    }
}

/// `PATH=VALUE` split, both trimmed.
pub fn parse_set(set: &str) -> Result<(&str, &str), InputError> {
    match set.split_once('=') {
        Some((path, value)) if !path.trim().is_empty() => Ok((path.trim(), value.trim())),
        _ => Err(InputError::Other(format!(
            "--set: `{set}` must be PATH=VALUE, like params.theta=0"
        ))),
    }
}

/// `scenario` with `path` set to `value` (a number, or else a word), validated.
pub fn apply_set(scenario: &Scenario, path: &str, value: &str) -> Result<Scenario, InputError> {
    let v = match value.parse::<f64>() {
        Ok(x) => Value::Num(x),
        Err(_) => Value::Text(value.to_string()),
    };
    crate::sweep::params::apply(scenario, path, &v)
        .map_err(|e| InputError::Other(format!("--set {path}: {e}")))
}

/// A run's scenario with each of `sets` applied in order (`run`, `simulate`). `base`,
/// which swaps the whole scenario, is the scenario argument's job.
pub fn apply_sets(mut scenario: Scenario, sets: &[String]) -> Result<Scenario, InputError> {
    for set in sets {
        let (path, value) = parse_set(set)?;
        if path == "base" {
            return Err(InputError::Other(
                "--set base: name the scenario as the first argument instead".into(),
            ));
        }
        scenario = apply_set(&scenario, path, value)?;
    }
    Ok(scenario)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_changes_its_field_and_a_bad_one_names_it() {
        let s = Scenario::load("perturbed-fda").unwrap();
        let t = apply_sets(s.clone(), &["params.theta=0".into(), "agents=12".into()]).unwrap();
        assert_eq!(t.params.theta, 0.0);
        assert_eq!(t.agents, 12);
        for (bad, says) in [
            ("theta", "must be PATH=VALUE"),
            ("=3", "must be PATH=VALUE"),
            ("base=nominal-fda", "--set base: name the scenario"),
            ("params.nope=1", "--set params.nope"),
            ("agents=1", "--set agents"),
        ] {
            let e = apply_sets(s.clone(), &[bad.into()])
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
