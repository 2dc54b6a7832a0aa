//! Errors a user can cause: a bad scenario, flag, file or output path.
//!
//! The CLI maps [`InputError`] to exit code 2, so scripts can tell "fix your input"
//! from "the run failed" (exit 1).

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
