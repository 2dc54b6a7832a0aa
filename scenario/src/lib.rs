//! What a run is: a scenario (the editable TOML file), validated field by field, and the
//! initial state it starts from.
//!
//! - [`scenario`]: the run description, the built-ins, the command-line flags that
//!   change it, the kill schedule;
//! - [`fault`]: timing faults (frozen and slow agents) and their schedules;
//! - [`mode`]: how the clock of a multi-process run paces the steps;
//! - [`init`]: the initial state, random from the seed or read from a CSV file;
//! - [`error`]: the one-line input errors every layer reports (exit code 2 at the CLI).

pub mod error;
pub mod fault;
pub mod flags;
pub mod init;
pub mod mode;
pub mod scenario;
pub mod steps;
mod validate;

pub use error::InputError;
pub use fault::{Fault, FreezeAt, SlowWindow};
pub use flags::{ScenarioFlags, ScenarioSource};
pub use mode::Mode;
pub use scenario::{AgentOverride, Init, Kill, Scenario, BUILTINS};
pub use steps::{first_step_at, kill_step, step_time};
