//! What a run checks before it creates anything: every bad input is one line.

use std::path::PathBuf;

use iceoryx2::config::Config;
use swarmrt_scenario::Scenario;

use super::{Hosts, RunOptions};
use crate::error::{InputError, Result};
use crate::process::preflight;
use crate::transport;

/// Whether the run's name is taken, its hosts, this machine's limits and the real-time settings, before
/// the run directory exists. Returns the bridge binary of a run over hosts.
pub(super) fn check(
    scenario: &Scenario,
    opts: &RunOptions,
    run: &str,
    config: &Config,
) -> Result<Option<PathBuf>> {
    transport::check_no_foreign_files(run)?;
    if transport::any_node_alive(config) {
        return Err(InputError::Other(format!(
            "run `{run}` is already running on this machine (choose another --run)"
        ))
        .into());
    }
    opts.hosts.check(scenario.agents)?;
    let bridge_exe = match opts.hosts {
        Hosts::One => None,
        _ => Some(crate::launch::bridge_exe(&opts.exe)?),
    };
    if let Hosts::Remote { listen, .. } = &opts.hosts {
        check_listen(listen)?;
    }
    preflight(scenario.agents)?;
    opts.clock.rt.check("--priority", "--affinity")?;
    opts.agent_rt
        .check("--agent-priority", "--agent-affinity")?;
    Ok(bridge_exe)
}

/// Whether the clock host's bridge will be able to listen at `endpoint`: a port that
/// another process holds would make every bridge die at its start.
fn check_listen(endpoint: &str) -> Result<(), InputError> {
    let addr = endpoint.strip_prefix("tcp/").unwrap_or(endpoint);
    match std::net::TcpListener::bind(addr) {
        Ok(_) => Ok(()),
        Err(e) => Err(InputError::Other(format!(
            "--listen {endpoint}: cannot listen there ({e}); choose a free port or another address of this machine"
        ))),
    }
}
