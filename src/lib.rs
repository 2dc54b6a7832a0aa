//! The swarmrt application: what the `swarmrt` command is made of, for it and for any
//! binary that plugs its own controller in (see `examples/custom_controller.rs`).
//!
//! - [`cli`]: the whole command line, for any controller;
//! - [`args`]: the clap arguments of a scenario, and the `clock` and `agent`
//!   subcommands that `run` spawns;
//! - [`compare`]: the table of `swarmrt compare`;
//! - [`margin`]: the critical delay of `swarmrt margin`, from the law's linearisation;
//! - [`progress`]: the progress bar of a multi-process run (a supervisor observer);
//! - [`output`]: the summary, latency table and figures printed at the end of a run;
//! - [`paper`]: the paper study;
//! - [`sweep`]: parameter sweeps as tables and maps;
//! - [`agents`]: the model crate (`Controller`, `ControllerFactory`, `Perception`…),
//!   so that a law in a crate of its own needs this one dependency.

pub use swarmrt_agents as agents;

pub mod args;
pub mod cli;
pub mod compare;
pub mod margin;
pub mod output;
pub mod paper;
pub mod progress;
pub mod sweep;
