//! The law's first call, before any process of a run starts: a law that cannot give a
//! control is refused in one line, not found out by its agents.

use swarmrt_agents::{AgentParams, ControllerFactory, DVec3, Neighbors, Observed, Perception};

use crate::law::LawError;

/// Calls agent 0's law once, at rest among two others, with every parameter at its
/// default: it must return three finite floats.
pub fn probe(factory: &ControllerFactory, file: &str) -> Result<(), LawError> {
    let mut law = factory.make(0);
    let at = |id: u32, x: f64, age: u32| Observed {
        id,
        p: DVec3::new(x, 0.5 * x, 0.0),
        v: DVec3::new(0.1, 0.0, 0.0),
        u: DVec3::ZERO,
        p_true: DVec3::new(x, 0.5 * x, 0.0),
        age,
    };
    let others = [at(1, 1.0, 3), at(2, -2.0, 3)];
    let view = Perception {
        step: 0,
        t: 0.0,
        dt: 0.02,
        p: DVec3::ZERO,
        v: DVec3::ZERO,
        p_true: DVec3::ZERO,
        neighbors: Neighbors::Perceived,
        others: others[..].into(),
    };
    let _ = law.control(&AgentParams::PAPER_FDA, &view);
    match law.law_error() {
        None => Ok(()),
        Some(e) => {
            let (at, what) = swarmrt_runtime::law_error::origin(&e);
            let at = at.unwrap_or_else(|| file.to_string());
            Err(LawError(format!(
                "{at}: the law's first call (agent 0, at rest beside two others) failed: {what}"
            )))
        }
    }
}
