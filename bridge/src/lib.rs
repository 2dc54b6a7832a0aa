//! One swarm across machines: iceoryx2 inside a host, Zenoh between hosts.
//!
//! Every host of a run has its own iceoryx2 files (its own file prefix, see
//! `swarmrt_runtime::transport::file_prefix_in`): its agents talk zero-copy shared
//! memory exactly as on one machine. One bridge process per host carries the run's
//! traffic between hosts over Zenoh:
//! - on the clock's host (host 0), [`clock_side`] takes every tick in from iceoryx2 and
//!   sends it down to the other hosts; it republishes their agents' states on the
//!   clock's state service, stamped with the network time of each way; it tells the
//!   clock when a host is cut off (its bridge's liveliness token ends);
//! - on every other host, [`agent_side`] republishes the ticks on its host's tick
//!   service and wakes its agents; it sends their states up; it carries out the
//!   clock's kills, freezes and thaws of its agents, and reports the ones that die.
//!
//! The bytes on the wire are the protocol's fixed-size `#[repr(C)]` messages
//! ([`frame`]), sealed with the run's host key ([`auth`]); the rules of each piece are
//! pure and tested ([`frame`], [`auth`], [`offset`], [`claims`], [`upstream`],
//! [`downstream`]); the two sides are thin shells around them.

pub mod agent_side;
pub mod auth;
pub mod claims;
pub mod clock_side;
pub mod ends;
pub mod link;

// The rules of each side are the protocol's: pure, and tested without Zenoh.
pub use swarmrt_protocol::bridge::{downstream, frame, offset, upstream};

pub use link::Endpoint;
pub use swarmrt_runtime::launch::BridgeOptions;
use swarmrt_runtime::Result;
use swarmrt_scenario::Scenario;

/// Runs the bridge of `opts.host` until the run ends (Ok), it is stopped (Ok), or the
/// other side is lost for good (Err).
pub fn run_bridge(scenario: &Scenario, opts: &BridgeOptions) -> Result<()> {
    swarmrt_runtime::transport::check_run_name(&opts.run)?;
    if swarmrt_runtime::process::token().is_none() {
        // Started by hand. A supervised bridge's run was checked once at its start; a
        // successor must not fail on a stray file another user made since (the files it
        // opens are checked one by one, as every process of the run checks them).
        swarmrt_runtime::transport::check_no_foreign_files(&opts.run)?;
    }
    let n = scenario.agents;
    if opts.ids.start >= opts.ids.end || opts.ids.end > n {
        return Err(swarmrt_runtime::InputError::range(
            "--ids",
            format!("{}..{}", opts.ids.start, opts.ids.end),
            format!("must be a non-empty range A..B within 0..{n}"),
        )
        .into());
    }
    let key = auth::load(opts.key_file.as_deref())
        .map_err(|e| swarmrt_runtime::InputError::Other(e.to_string()))?;
    if opts.host == 0 {
        clock_side::run(scenario, opts, key)
    } else {
        agent_side::run(scenario, opts, key)
    }
}
