//! swarmrt's runtime: how a run is executed, in one process or as one process per agent.
//!
//! - [`engine`]: the whole swarm in one process (`swarmrt simulate`), the reference;
//! - [`wire`], [`transport`]: the protocol's messages as iceoryx2 payloads, and the
//!   services, limits and cleanup of one run;
//! - [`clock`], [`agent`], [`supervisor`]: the three kinds of process, each a thin
//!   shell around the pure rules of `swarmrt-protocol`;
//! - [`host`]: `agent --ids`, the agents of one host of a run over several machines;
//! - [`replay`]: a run recomputed from its journal, or a what-if under its timing;
//! - [`probe`]: the machine-stall probe (as cyclictest), beside a realtime run's clock;
//! - [`process`]: spawning, reaping, signals.
//!
//! The library prints nothing and parses no command line: the application does (a
//! [`supervisor::Observer`] shows a run as it goes).

pub mod agent;
pub mod clock;
pub mod engine;
pub mod error;
pub mod host;
pub mod launch;
pub mod law_error;
pub mod live;
pub mod options;
pub mod os;
pub mod probe;
pub mod process;
pub mod replay;
pub mod rt;
pub mod supervisor;
pub mod transport;
pub mod wire;
pub mod zygote;

pub use error::{Error, InputError, Result};
