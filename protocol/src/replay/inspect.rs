//! One replayed step laid open (`swarmrt replay --until`): each agent's state and the
//! samples it perceives the others by.

use swarmrt_agents::Sample;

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
                }
            })
            .collect()
    }
}
