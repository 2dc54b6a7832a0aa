//! The rehearsal before the run: one step on a made-up tick, forgotten, so that the
//! first real step costs what any other costs.

use swarmrt_agents::{Controller, SnapshotQueue, StepContext};

use super::{AgentCore, Tick};
use crate::message::{flags, StateSample, TickEntry};

impl<T: AsRef<[TickEntry]>> AgentCore<T> {
    /// Rehearses a step on `tick` (a snapshot of the whole swarm, as the shell's ticks
    /// come) with the controller `stand_in`, and forgets it: nothing of the run moves,
    /// neither the generator nor the delay queue nor the agent's own controller. See
    /// [`Agent::rehearse`]: the first step of a run of 500 agent processes, each growing
    /// its buffers and paging in its step code at once, was twice as slow as the
    /// others and missed its deadline.
    pub fn rehearse(&self, tick: T, stand_in: &mut dyn Controller) {
        let s = &self.scenario;
        let params = s.agent_params()[self.cfg.id as usize];
        let mut queues = SnapshotQueue::new(s.agents, params.delay_steps(s.dt), self.cfg.id);
        queues.push_own(self.own_sample);
        queues.push_snapshot(0, Tick(tick));
        let roster: Vec<u32> = (0..s.agents as u32).collect();
        let ctx = StepContext {
            step: 0,
            dt: s.dt,
            reading: s.reading,
            noise: s.noise.as_ref(),
            roster: &roster,
        };
        self.agent.rehearse(stand_in, &ctx, self.own, &queues);
    }

    /// A tick of the whole swarm at this agent's own initial sample, one entry per
    /// agent id, all live: what [`AgentCore::rehearse`] is given when no real tick is
    /// at hand (the agent process, before its first one).
    pub fn rehearsal_entries(&self) -> Vec<TickEntry> {
        (0..self.scenario.agents as u32)
            .map(|j| {
                let mut w = TickEntry::from(&StateSample::new(j, 0, &self.own_sample));
                w.state.flags |= flags::ALIVE;
                w
            })
            .collect()
    }
}
