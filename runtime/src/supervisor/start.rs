//! Starting the processes of a run: the clock, the bridges, the zygote that forks the
//! agents when there is one, and every agent; and starting one again.

use swarmrt_protocol::supervise::{Child, Order};

use super::hosts::read_endpoint;
use super::{Hosts, Supervision};
use crate::error::Result;
use crate::process::spawn;
use crate::wire::now;

impl Supervision<'_> {
    /// Starts (or restarts) `child`, and tells the core.
    pub(super) fn start_child(&mut self, child: Child, rejoin: bool) -> Result<u32> {
        let launch = match child {
            Child::Clock => self.clock_launch(),
            Child::Agent(id) => self.agent_launch(id, rejoin),
            Child::Bridge(host) => self.bridge_launch(host, rejoin),
        };
        let exe = match (child, &self.bridge_exe) {
            (Child::Bridge(_), Some(bridge)) => bridge,
            _ => &self.opts.exe,
        };
        let pid = match (&mut self.zygote, child) {
            (Some(zygote), Child::Agent(_)) => zygote.spawn(&launch, Some(self.token))?,
            _ => spawn(exe, &launch, Some(self.token))?,
        };
        self.core.started(child, pid, now());
        self.pids.clock = self.core.clock_pid().unwrap_or(0);
        self.pids.agents = self.core.agent_pids().clone();
        self.pids.bridges = self.core.bridge_pids().clone();
        Ok(pid)
    }

    /// Starts the clock, the bridges and every agent. If any fails to start, the ones
    /// started are killed before the error returns.
    pub(super) fn start(&mut self) -> Result<()> {
        let started = self.start_all();
        if started.is_err() {
            self.core.start_failed();
            for order in self.core.take_orders() {
                if let Order::Signal { pid, sig } = order {
                    crate::process::send(pid, sig);
                }
            }
        }
        started
    }

    fn start_all(&mut self) -> Result<()> {
        self.start_child(Child::Clock, false)?;
        match &self.opts.hosts {
            Hosts::One => {}
            Hosts::Local { k } => {
                let bridge = self.start_child(Child::Bridge(0), false)?;
                self.listen =
                    read_endpoint(&self.opts.out, bridge, self.opts.timeouts.bridge_listen)?;
                for host in 1..*k as u32 {
                    self.start_child(Child::Bridge(host), false)?;
                }
            }
            Hosts::Remote { listen, .. } => {
                self.listen = listen.clone();
                self.start_child(Child::Bridge(0), false)?;
            }
        }
        if self.opts.zygote {
            crate::zygote::adopt_orphans()?;
            let zygote = crate::zygote::Zygote::start(&self.opts.exe, &self.pids.run)?;
            self.pids.zygote = Some(zygote.pid());
            self.zygote = Some(zygote);
        }
        let local: Vec<usize> = self.blocks.iter().flat_map(|b| b.clone()).collect();
        for id in local {
            self.start_child(Child::Agent(id), false)?;
        }
        Ok(())
    }
}
