//! `swarmrt agent --ids A..B`: the agents of one host of a run over several machines,
//! started together by hand beside that host's bridge. Still one OS process per agent:
//! this process only starts them, forwards Ctrl-C, waits for them all, and, as the
//! last of the host's processes, removes the host's files.

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};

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

/// Starts one process per agent of `h`: pid → agent id. If one cannot start, those
/// started are stopped.
fn spawn_all(
    h: &HostAgents,
    exe: &std::path::Path,
    mut zygote: Option<&mut crate::zygote::Zygote>,
) -> Result<BTreeMap<u32, usize>> {
    let mut children = BTreeMap::new();
    for id in h.ids.clone() {
        let mut agent = h.agent.clone();
        agent.options.id = id as u32;
        let launch = Launch::Agent(agent);
        let started = match zygote.as_deref_mut() {
            Some(z) => z.spawn(&launch, None),
            None => spawn(exe, &launch, None),
        };
        match started {
            Ok(pid) => {
                children.insert(pid, id);
            }
            Err(e) => {
                terminate(&children);
                return Err(e);
            }
        }
    }
    Ok(children)
}

/// Waits for every child to exit, handing a stop signal on to them: the agents that
/// failed (id, exit code), and whether a stop was handed on.
fn wait_all(children: &BTreeMap<u32, usize>, stop: &AtomicBool) -> (Vec<(usize, i32)>, bool) {
    let reaper = spawn_reaper();
    let notices = crate::process::stop_notices();
    let mut failed = Vec::new();
    let mut forwarded = false;
    let mut left = children.len();
    while left > 0 {
        if stop.load(Ordering::SeqCst) && !forwarded {
            forwarded = true;
            terminate(children);
        }
        crossbeam::channel::select! {
            recv(reaper) -> exit => {
                let Ok((pid, code, _)) = exit else { break };
                if let Some(id) = children.get(&pid) {
                    left -= 1;
                    if code != 0 && code != 130 {
                        failed.push((*id, code));
                    }
                }
            }
            recv(notices) -> _ => {}
        }
    }
    (failed, forwarded)
}

/// SIGTERM to each child.
fn terminate(children: &BTreeMap<u32, usize>) {
    for pid in children.keys() {
        // SAFETY: plain syscall on our own child.
        unsafe { libc::kill(*pid as libc::pid_t, libc::SIGTERM) };
    }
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
    let children = spawn_all(h, &exe, zygote.as_mut())?;
    let (failed, forwarded) = wait_all(&children, &stop);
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
