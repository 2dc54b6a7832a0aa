//! The agent side of swarmrt: everything one agent does in one step, as pure code.
//!
//! An agent step is *perceive → control → integrate*:
//! - [`delay`] keeps the timestamped samples an agent received and answers
//!   "what was the newest sample of agent j at or before step s";
//! - [`noise`] corrupts what is perceived, from a per-agent generator, in a fixed draw
//!   order, and holds the run's other random streams;
//! - [`observations`] holds what is perceived of the others ([`Others`], over records
//!   or columns), and the perception the engine shares among noise-free perceivers;
//! - [`controller`] turns a [`controller::Perception`] into an acceleration
//!   ([`controller::Flocking`] is the paper's reactive / FDA law);
//! - [`agent`] glues them and integrates with semi-implicit Euler.
//!
//! Nothing here does IPC, files or clocks, so the in-process engine and the agent
//! processes run the very same code, and their results are bit-identical.
//! The exact semantics are those of `docs/model.md`.

pub mod agent;
pub mod context;
pub mod controller;
pub mod delay;
pub mod noise;
pub mod observations;
pub mod params;
pub mod sample;
pub mod sat;

pub use agent::{Agent, Kinematics};
pub use context::StepContext;
pub use controller::{
    Controller, ControllerFactory, ControllerParams, Flocking, ParamError, ParamSpec, Perception,
    FLOCKING_READS, MODEL_PARAMS,
};
pub use delay::{DelayQueue, DelayQueues, SnapshotQueue, SnapshotRow, StepView, SwarmQueues};
pub use glam::DVec3;
pub use noise::{NoiseSchedule, NoiseStream, SeedStream, Sine};
pub use observations::{
    distances, within, Observations, Observed, Others, SharedPerception, Vec3Column,
};
pub use params::{AgentParams, Neighbors, OwnState, Reading};
pub use sample::Sample;
pub use sat::sat;
