//! The rules of a run over several hosts, as pure code: what crosses between hosts and
//! how it is sealed, which host has which agents, and what each side's bridge decides.
//! The bridge binary (`swarmrt-bridge`, the only crate with Zenoh) is the shell that
//! moves the bytes.
//!
//! - [`frame`]: the bytes on the wire, the protocol's fixed-size messages;
//! - [`seal`]: the run's host key, a claim's tag and a frame's seal;
//! - [`claims`]: which host has which agents, from the bridges' liveliness tokens;
//! - [`offset`]: the hosts' clock offset, from the fastest round trip;
//! - [`upstream`]: the clock host's side (whose states pass, partitions);
//! - [`clock_watch`]: the clock host's bridge watching its clock (a run absent, a clock gone);
//! - [`downstream`]: an agent host's side (ticks, the stop, a lost clock);
//! - [`linger`]: either bridge after the stop, waiting for the other bridges or its agents.

pub mod claims;
pub mod clock_watch;
pub mod downstream;
pub mod frame;
pub mod linger;
pub mod offset;
pub mod seal;
pub mod upstream;
