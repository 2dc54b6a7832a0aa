//! What is the same for every agent at one step: its number, dt, the reading, the
//! noise schedule and the roster.

use crate::noise::NoiseSchedule;
use crate::params::Reading;

/// What is the same for every agent at one step.
#[derive(Clone, Copy, Debug)]
pub struct StepContext<'a> {
    pub step: u64,
    pub dt: f64,
    pub reading: Reading,
    pub noise: Option<&'a NoiseSchedule>,
    /// The live agents, in ascending id order.
    pub roster: &'a [u32],
}

impl StepContext<'_> {
    /// t = step · dt.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }
}
