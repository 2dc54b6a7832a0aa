//! swarmrt's runtime: scenarios, the in-process engine, run files and (in later
//! modules) the multi-process runtime over iceoryx2.
//!
//! - [`scenario`], [`init`]: what a run is, validated;
//! - [`engine`]: the whole swarm in one process (`swarmrt simulate`);
//! - [`metrics`], [`record`]: what a run writes.

pub mod clock;
pub mod command;
pub mod engine;
pub mod error;
pub mod host;
pub mod init;
pub mod latency;
pub mod metrics;
pub mod paper;
pub mod plot;
pub mod record;
pub mod recorder;
pub mod scenario;
pub mod supervisor;
pub mod transport;
pub mod wire;

pub use error::{Error, InputError, Result};
pub use scenario::Scenario;
