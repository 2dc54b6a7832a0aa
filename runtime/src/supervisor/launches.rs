//! What each process of a run is started with: one [`Launch`] per clock, agent and
//! bridge, built from the run's options.

use crate::agent::AgentOptions;
use crate::clock::ClockOptions;
use crate::launch::{AgentLaunch, BridgeLaunch, BridgeOptions, ClockLaunch, Endpoint, Launch};

use super::hosts::endpoint_file;
use super::{Hosts, Supervision};

impl Supervision<'_> {
    /// What agent `id`'s process is to do; `rejoin`: it replaces a dead one.
    pub(super) fn agent_launch(&self, id: usize, rejoin: bool) -> Launch {
        let mut options = AgentOptions::new(&self.pids.run, id as u32);
        options.timeouts = self.opts.timeouts;
        options.rejoin = rejoin;
        options.host = self.host_of(id);
        options.rt = self.opts.agent_rt.clone();
        options.out = Some(self.opts.out.clone());
        Launch::Agent(AgentLaunch {
            scenario: self.scenario_file.clone(),
            options,
        })
    }

    /// The host agent `id` runs on.
    pub(super) fn host_of(&self, id: usize) -> u32 {
        self.blocks
            .iter()
            .position(|b| b.contains(&id))
            .unwrap_or(0) as u32
    }

    /// What the bridge of host `host` is to do; `rejoin`: it replaces a dead one.
    pub(super) fn bridge_launch(&self, host: u32, rejoin: bool) -> Launch {
        let ids = match &self.opts.hosts {
            Hosts::Remote { remote, .. } if host == 0 => 0..remote.start,
            _ => self.blocks[host as usize].clone(),
        };
        // The first clock-host bridge of a local run listens on any free port, and
        // tells which.
        let (at, endpoint_file) = if self.listen.is_empty() {
            (
                "tcp/127.0.0.1:0".to_string(),
                Some(endpoint_file(&self.opts.out)),
            )
        } else {
            (self.listen.clone(), None)
        };
        let endpoint = if host == 0 {
            Endpoint::Listen(at)
        } else {
            Endpoint::Connect(at)
        };
        let mut options = BridgeOptions::new(&self.pids.run, host, ids, endpoint);
        options.rejoin = rejoin;
        options.endpoint_file = endpoint_file;
        options.key_file = Some(super::hosts::key_file(&self.opts.out));
        options.timeouts = self.opts.timeouts;
        Launch::Bridge(BridgeLaunch {
            scenario: self.scenario_file.clone(),
            options,
        })
    }

    /// What the clock's process is to do.
    pub(super) fn clock_launch(&self) -> Launch {
        let opts = self.opts;
        let options = ClockOptions {
            controller: opts.controller.clone(),
            respawn: opts.respawn.is_some(),
            agent_rt: opts.agent_rt.clone(),
            live_fd: opts.live_fd,
            settings: opts.clock.clone(),
            timeouts: opts.timeouts,
            ..ClockOptions::new(&self.pids.run, opts.mode, &opts.out)
        };
        Launch::Clock(ClockLaunch {
            scenario: self.scenario_file.clone(),
            options,
            supervised: true,
        })
    }
}
