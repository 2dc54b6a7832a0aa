//! journal.txt: the run's journal ([`swarmrt_protocol::journal`]), written by the
//! recorder thread as the clock finds its records, and read back for a replay.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use swarmrt_protocol::journal::{Header, Journal, JournalError, Record, FORMAT};
use swarmrt_scenario::Scenario;

/// The file's name in a run directory.
pub const FILE: &str = "journal.txt";

/// The digest a journal names its scenario by: [`Scenario::hash`] of the run
/// directory's scenario.toml, its initial-state file taken by name only (the run
/// directory may have moved since).
pub fn scenario_digest(scenario: &Scenario) -> u64 {
    let mut s = scenario.clone();
    if let Some(f) = &s.init.file {
        s.init.file = f.file_name().map(PathBuf::from);
    }
    s.hash()
}

/// The header of `scenario`'s journal.
pub fn header(scenario: &Scenario) -> Header {
    Header {
        format: FORMAT,
        scenario_hash: scenario_digest(scenario),
        seed: scenario.seed,
        agents: scenario.agents as u32,
        steps: scenario.steps(),
    }
}

/// Writes journal.txt line by line.
pub struct JournalWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl JournalWriter {
    /// Creates `dir/journal.txt` with its header line.
    pub fn create(dir: &Path, header: &Header) -> io::Result<Self> {
        let path = dir.join(FILE);
        let file = crate::safe::create(&path)?;
        let mut w = JournalWriter {
            out: BufWriter::new(file),
            path,
        };
        w.line(&header.line())?;
        Ok(w)
    }

    fn line(&mut self, text: &str) -> io::Result<()> {
        writeln!(self.out, "{text}").map_err(|e| named(&self.path, e))
    }

    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        self.line(&r.to_string())?;
        // The end is the last line: it must be on disk before the summary says the
        // run is over.
        if matches!(r, Record::End { .. }) {
            self.out.flush().map_err(|e| named(&self.path, e))?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush().map_err(|e| named(&self.path, e))
    }
}

/// Why a run directory's journal cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: io::Error },
    #[error("{}: {source}", path.display())]
    Journal { path: PathBuf, source: JournalError },
}

/// Reads `dir/journal.txt`.
pub fn read(dir: &Path) -> Result<Journal, ReadError> {
    let path = dir.join(FILE);
    let text = crate::safe::read_to_string(&path, crate::safe::LARGE_FILE).map_err(|source| {
        ReadError::Io {
            path: path.clone(),
            source,
        }
    })?;
    Journal::parse(&text).map_err(|source| ReadError::Journal { path, source })
}

fn named(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}
