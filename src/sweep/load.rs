//! Where a sweep's spec comes from: a file or a built-in, over its own base scenario or,
//! for a what-if sweep, over a recorded run's.

use std::path::Path;

use swarmrt_agents::ControllerFactory;
use swarmrt_scenario::{InputError, Scenario};

use super::spec::SweepSpec;
use super::Sweep;

/// What a what-if sweep may not change: the journal's timing is of these.
const FIXED: [&str; 4] = ["agents", "duration", "dt", "base"];

impl Sweep {
    /// Reads a spec file, or a built-in spec by name, for a sweep of `controller`.
    pub fn load(spec: &str, controller: &ControllerFactory) -> Result<Sweep, InputError> {
        let text = Self::text(spec)?;
        Self::from_toml(&text, spec, controller)
    }

    /// A what-if sweep: `spec`'s axes over `run`'s scenario (its `base` is not read),
    /// each cell to replay that run's journal. What the journal's timing is of (the
    /// swarm size, the length, the step) stays the run's; its seeds are the run's and,
    /// with `seeds = N`, the N − 1 after it (another initial state and noise under the
    /// same timing).
    pub fn load_replay(
        spec: &str,
        controller: &ControllerFactory,
        run: &Scenario,
    ) -> Result<Sweep, InputError> {
        let text = Self::text(spec)?;
        let parsed = Self::parse(&text, spec)?;
        let kept = |what: String, path: &str| {
            InputError::Other(format!(
                "{what}: a what-if sweep keeps the run's timing, so `{path}` stays the run's"
            ))
        };
        for (i, a) in parsed.axes.iter().enumerate() {
            if FIXED.contains(&a.param.as_str()) {
                return Err(kept(format!("axis {} ({})", i + 1, a.param), &a.param));
            }
        }
        let reference = parsed.reference.iter().flat_map(|r| r.set.keys());
        if let Some(path) = parsed
            .set
            .keys()
            .chain(reference)
            .find(|p| FIXED.contains(&p.as_str()))
        {
            return Err(kept(format!("set {path}"), path));
        }
        let base = crate::args::with_controller(run.clone(), controller)?;
        Self::expand_on(parsed, controller, base)
    }

    /// The text of a spec file, or of a built-in spec by name.
    fn text(spec: &str) -> Result<String, InputError> {
        let text = match super::builtin(spec) {
            Some(text) => text.to_string(),
            None if Path::new(spec).is_file() => {
                std::fs::read_to_string(spec).map_err(|source| InputError::Read {
                    path: spec.into(),
                    source,
                })?
            }
            None => {
                let names: Vec<&str> = super::BUILTINS.iter().map(|(n, _, _)| *n).collect();
                return Err(InputError::Other(format!(
                    "unknown sweep `{spec}`: not a file, and not a built-in ({})",
                    names.join(", ")
                )));
            }
        };
        Ok(text)
    }

    fn parse(text: &str, label: &str) -> Result<SweepSpec, InputError> {
        toml::from_str(text).map_err(|e| InputError::Parse {
            file: label.to_string(),
            message: e.message().to_string(),
        })
    }

    /// Parses and expands a spec; `label` names it in errors.
    pub fn from_toml(
        text: &str,
        label: &str,
        controller: &ControllerFactory,
    ) -> Result<Sweep, InputError> {
        Self::expand(Self::parse(text, label)?, controller)
    }
}
