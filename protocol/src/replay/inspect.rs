//! One replayed step laid open (`swarmrt replay --until`): each agent's state, the
//! samples it perceives the others by, and what its law received from them.

use swarmrt_agents::Observed;
use swarmrt_agents::{DVec3, Sample};

use super::Replay;
use crate::message::flags;

/// One agent of a replayed step, as `--until` shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentView {
    pub id: u32,
    /// Its sample of the step (its true state then), if it computed one.
    pub state: Option<Sample>,
    /// Its newest sample: of the next step when it took the step's tick (its `u` is the
    /// control it applied from the step on).
    pub own: Sample,
    /// Each other roster agent as it perceives it at the step (before noise): the
    /// sample its delay queue returns, or `None`.
    pub perceived: Vec<(u32, Option<Sample>)>,
    /// The step it perceives the others at (the step less its delay).
    pub looks_at: u64,
    /// What its law was handed at the step (noise added), when the shell watched the
    /// law's calls: the replay itself does not keep it.
    pub received: Option<Received>,
}

/// What a law was handed at one step: its own position and velocity as it uses them,
/// and the others as it perceived them (delayed and noisy), in roster order.
#[derive(Clone, Debug, PartialEq)]
pub struct Received {
    pub p: DVec3,
    pub v: DVec3,
    pub others: Vec<Observed>,
}

impl Replay<'_> {
    /// Every agent as it stands after the last tick replayed: its own sample and the
    /// samples it perceives the others by at `step` (before noise).
    pub fn inspect(&self, step: u64) -> Vec<AgentView> {
        let params = self.scenario.agent_params();
        self.cores
            .iter()
            .enumerate()
            .filter(|(j, _)| self.entries[*j].is(flags::ALIVE))
            .map(|(j, core)| {
                let looks_at = step.saturating_sub(params[j].delay_steps(self.scenario.dt));
                let perceived = core
                    .roster()
                    .iter()
                    .filter(|&&i| i as usize != j)
                    .map(|&i| (i, core.perceived(i, looks_at)))
                    .collect();
                AgentView {
                    id: j as u32,
                    state: self.sample(j, step),
                    own: core.own(),
                    perceived,
                    looks_at,
                    received: None,
                }
            })
            .collect()
    }
}
