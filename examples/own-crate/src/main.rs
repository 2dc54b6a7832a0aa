//! `my-law`: every swarmrt command, mode, file and figure with this crate's law.
//!
//! The law steers each agent towards its neighbours' mean position (cohesion), with a
//! `gain` parameter of its own: `my-law scenario show nominal-fda` lists it,
//! `my-law run nominal-fda --set controller.gain=2` sets it, a sweep varies it.

use std::process::ExitCode;

use swarmrt::agents::{
    sat, AgentParams, Controller, ControllerFactory, ControllerParams, DVec3, ParamSpec, Perception,
};

const PARAMS: [ParamSpec; 1] = [ParamSpec {
    name: "gain",
    default: 1.0,
    min: 0.0,
    max: 10.0,
    about: "how hard an agent steers towards its neighbours' mean position (1/s²)",
}];

struct Cohesion {
    gain: f64,
}

impl Controller for Cohesion {
    fn name(&self) -> &str {
        "cohesion"
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let (sum, count) = view
            .others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .fold((DVec3::ZERO, 0usize), |(s, c), o| (s + o.p, c + 1));
        if count == 0 {
            return DVec3::ZERO;
        }
        sat(self.gain * (sum / count as f64 - view.p) - view.v, params.u_max)
    }
}

fn main() -> ExitCode {
    let law = ControllerFactory::with_params(&PARAMS, |_agent, p: &ControllerParams| {
        Box::new(Cohesion { gain: p["gain"] })
    })
    .reads(&["r", "u_max"]);
    swarmrt::cli::main(law)
}
