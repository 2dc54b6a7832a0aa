//! Errors a user can cause (bad input) versus faults of the run itself.
//!
//! The CLI maps [`InputError`] to exit code 2 and everything else to 1, so scripts can
//! tell "fix your scenario" from "the run failed".

use std::path::PathBuf;

/// A bad scenario, flag, initial-state file or output path. Always one line, naming the
/// field (or file and line) and what is accepted.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{field} = {value}: {expected}")]
    OutOfRange {
        field: String,
        value: String,
        expected: String,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file} line {line}: {message}")]
    Line {
        file: String,
        line: usize,
        message: String,
    },
    #[error(
        "unknown scenario `{0}`: not a file, and not a built-in (see `swarmrt scenario list`)"
    )]
    UnknownScenario(String),
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write the output directory {}: {source}", path.display())]
    OutputDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Other(String),
}

impl InputError {
    pub fn range(
        field: impl Into<String>,
        value: impl ToString,
        expected: impl Into<String>,
    ) -> Self {
        InputError::OutOfRange {
            field: field.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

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
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
