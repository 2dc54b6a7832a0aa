//! Plugging your own controller into swarmrt: the whole `swarmrt` command line, with
//! every agent running a law of yours.
//!
//! The law here steers towards the perceived centroid of the neighbours within r, and
//! smooths its command with a first-order filter. The filter's memory is per-agent
//! state: [`ControllerFactory::new`] makes one controller per agent, and `control`
//! takes `&mut self`, so each agent's filter is its own, in one process (`simulate`)
//! and in one process per agent (`run`, every mode). See examples/README.md.
//!
//! ```sh
//! cargo run --release --example custom_controller -- simulate nominal-fda --out runs/smooth
//! cargo run --release --example custom_controller -- run nominal-fda --out runs/smooth-mp
//! ```

use std::process::ExitCode;

use swarmrt_agents::{sat, AgentParams, Controller, ControllerFactory, DVec3, Perception};

/// Cohesion towards the perceived neighbours, low-pass filtered: u = a·u_cmd + (1 − a)·u_prev.
#[derive(Debug)]
struct SmoothCohesion {
    /// Weight of the new command, in (0, 1].
    alpha: f64,
    /// This agent's previous command: the state the filter keeps.
    previous: DVec3,
}

impl Controller for SmoothCohesion {
    fn name(&self) -> &str {
        "smooth-cohesion"
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let (sum, count) = view
            .others
            .iter()
            .filter(|o| (o.p - view.p).length() <= params.r)
            .fold((DVec3::ZERO, 0usize), |(s, c), o| (s + o.p, c + 1));
        let command = if count == 0 {
            DVec3::ZERO
        } else {
            sum / count as f64 - view.p
        };
        self.previous = self.alpha * command + (1.0 - self.alpha) * self.previous;
        sat(self.previous, params.u_max)
    }
}

fn main() -> ExitCode {
    swarmrt::cli::main(ControllerFactory::new(|_agent| {
        Box::new(SmoothCohesion {
            alpha: 0.2,
            previous: DVec3::ZERO,
        })
    }))
}
