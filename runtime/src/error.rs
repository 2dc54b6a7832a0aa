//! Faults of a run, as opposed to bad input.
//!
//! The CLI maps [`InputError`] to exit code 2 and everything else to 1, so scripts can
//! tell "fix your scenario" from "the run failed".

pub use swarmrt_scenario::InputError;

/// Any failure of a run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("{0}")]
    Fault(String),
    /// A journal that does not fit the run it came with.
    #[error(transparent)]
    Replay(#[from] swarmrt_protocol::replay::ReplayError),
    /// The run failed and one of its processes has already said why on stderr; the
    /// CLI adds nothing but the exit code.
    #[error("the run failed")]
    Reported,
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
