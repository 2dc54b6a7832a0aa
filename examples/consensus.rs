//! A law with a parameter of its own: velocity consensus, u = gain · (mean perceived
//! velocity of the neighbours within r − own velocity), bounded by u_max.
//!
//! `gain` is declared with its default and range, so the scenario sets it (`[controller]`,
//! or per agent in `[[agent]]`), the command line checks it, a sweep varies it
//! (`controller.gain`), and every run records it. The law reads `params.r` and
//! `params.u_max` and says so: a sweep of `params.theta`, which it ignores, is refused.
//!
//! ```sh
//! cargo run --release --example consensus -- scenario show nominal-fda   # [controller] gain = 1.0
//! cargo run --release --example consensus -- run nominal-fda --out runs/consensus
//! ```

use std::process::ExitCode;

use swarmrt_agents::{
    sat, AgentParams, Controller, ControllerFactory, ControllerParams, DVec3, ParamSpec, Perception,
};

/// The parameters this law takes from the scenario.
const PARAMS: [ParamSpec; 1] = [ParamSpec {
    name: "gain",
    default: 1.0,
    min: 0.0,
    max: 20.0,
    about: "how hard an agent steers towards its neighbours' mean velocity (1/s)",
}];

#[derive(Clone, Debug)]
struct Consensus {
    gain: f64,
}

impl Controller for Consensus {
    fn name(&self) -> &str {
        "consensus"
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let (sum, count) = view
            .others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .fold((DVec3::ZERO, 0usize), |(s, c), o| (s + o.v, c + 1));
        if count == 0 {
            return DVec3::ZERO;
        }
        sat(self.gain * (sum / count as f64 - view.v), params.u_max)
    }
}

fn main() -> ExitCode {
    let law = ControllerFactory::with_params(&PARAMS, |_agent, p: &ControllerParams| {
        Box::new(Consensus { gain: p["gain"] })
    })
    .reads(&["r", "u_max"]);
    swarmrt::cli::main(law)
}
