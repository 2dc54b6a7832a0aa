//! `swarmrt agent --ids A..B`: the agents of one host of a run over several machines,
//! started together by hand beside that host's bridge. Still one OS process per agent:
//! this process only starts them, forwards Ctrl-C, waits for them all, and, as the
//! last of the host's processes, removes the host's files.

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::Ordering;
use std::time::Duration;

use swarmrt_scenario::Scenario;

use crate::agent::AgentEnd;
use crate::error::{Error, InputError, Result};
use crate::launch::{AgentLaunch, Launch};
use crate::process::{spawn, spawn_reaper, stop_flag};
use crate::transport;
use swarmrt_protocol::cleanup::{cleanup, Leaving};

/// The agents of one host.
#[derive(Clone, Debug)]
pub struct HostAgents {
    pub ids: Range<usize>,
    /// What every agent process is to do (run, host, ...); each gets its own id.
    pub agent: AgentLaunch,
    /// Fork them from one zygote of this binary ([`crate::zygote`]), as `run` does for
    /// a binary that asks for it.
    pub zygote: bool,
}

/// Starts every agent of `h` and waits for them. Ok when each ended cleanly.
pub fn run_agents(scenario: &Scenario, h: &HostAgents) -> Result<AgentEnd> {
    if h.ids.end > scenario.agents {
        return Err(InputError::range(
            "--ids",
            format!("{}..{}", h.ids.start, h.ids.end),
            format!("must be within 0..{}", scenario.agents),
        )
        .into());
    }
    crate::transport::check_no_foreign_files(&h.agent.options.run)?;
    let exe = std::env::current_exe()?;
    let stop = stop_flag();
    let mut zygote = if h.zygote {
        crate::zygote::adopt_orphans()?;
        Some(crate::zygote::Zygote::start(&exe, &h.agent.options.run)?)
    } else {
        None
    };
    let mut children = BTreeMap::new();
    for id in h.ids.clone() {
        let mut agent = h.agent.clone();
        agent.options.id = id as u32;
        let launch = Launch::Agent(agent);
        let started = match zygote.as_mut() {
            Some(z) => z.spawn(&launch, None),
            None => spawn(&exe, &launch, None),
        };
        match started {
            Ok(pid) => {
                children.insert(pid, id);
            }
            Err(e) => {
                for pid in children.keys() {
                    // SAFETY: plain syscall on our own child.
                    unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
                }
                return Err(e);
            }
        }
    }
    let reaper = spawn_reaper();
    let mut failed = Vec::new();
    let mut forwarded = false;
    let mut left = children.len();
    while left > 0 {
        if stop.load(Ordering::SeqCst) && !forwarded {
            forwarded = true;
            for pid in children.keys() {
                // SAFETY: as above.
                unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
            }
        }
        if let Ok((pid, code, _)) = reaper.recv_timeout(Duration::from_millis(50)) {
            if let Some(id) = children.get(&pid) {
                left -= 1;
                if code != 0 && code != 130 {
                    failed.push((*id, code));
                }
            }
        }
    }
    let (run, host) = (&h.agent.options.run, h.agent.options.host);
    let rule = cleanup(Leaving::HostProcess { host });
    let _ = transport::leave(rule, run, h.agent.options.timeouts.cleanup);
    if forwarded {
        return Ok(AgentEnd::Interrupted);
    }
    if failed.is_empty() {
        Ok(AgentEnd::Stopped)
    } else {
        let list: Vec<String> = failed
            .iter()
            .map(|(id, c)| format!("{id} (exit {c})"))
            .collect();
        Err(Error::Fault(format!(
            "agents {} of host {} failed; each said why above",
            list.join(", "),
            host
        )))
    }
}
