//! swarmrt's run page: the swarm in 3D over a timeline of its metrics, latency, misses
//! and faults.
//!
//! - [`write_page`] writes one self-contained HTML file of a run directory (`swarmrt
//!   view`, and `simulate`/`replay --view`): no network, no server, opens from `file://`.
//! - [`live`] serves the same page while a run runs (`swarmrt run --live`), fed by the
//!   recorder thread through [`live::Feed`], never from the step path.
//! - [`mcap`] exports a run for Foxglove and ROS 2 tools (`swarmrt export --mcap`).
//!
//! The rules (what colour an agent has at a step, how the block is packed) are pure
//! code with unit tests: [`status`], [`pack`].

use std::path::{Path, PathBuf};

pub mod live;
pub mod mcap;
mod meta;
pub mod pack;
mod page;
pub mod run;
pub mod status;

pub use page::{page_html, PAGE_FILE};

/// Why a page or an export could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("{0}: not a run directory (it has no summary.json)")]
    NotARun(PathBuf),
    #[error("{0}: the run has no trajectories (trajectories.csv is missing or empty)")]
    NoTrajectories(PathBuf),
    #[error(transparent)]
    Input(#[from] swarmrt_scenario::InputError),
    #[error("{0}")]
    Data(String),
    #[error("{path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("--live {addr}: {reason}")]
    Listen { addr: String, reason: String },
}

/// Writes `dir`'s page (view.html), `summary_lines` being its printed summary, and
/// returns its path. The file appears whole or not at all (written beside, then
/// renamed).
pub fn write_page(dir: &Path, summary_lines: &str) -> Result<PathBuf, ViewError> {
    let view = run::load(dir, summary_lines)?;
    let html = page_html(&view.meta, Some(&view.packed));
    let path = dir.join(PAGE_FILE);
    write_whole(&path, html.as_bytes())?;
    Ok(path)
}

/// Writes `bytes` to `path` through a temporary file beside it, so a reader (or an
/// interrupted write) never sees half a file.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), ViewError> {
    let err = |source| ViewError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut tmp = tempfile_in(dir).map_err(err)?;
    use std::io::Write as _;
    tmp.1.write_all(bytes).map_err(err)?;
    tmp.1.sync_all().map_err(err)?;
    std::fs::rename(&tmp.0, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp.0);
        err(e)
    })
}

/// A new file in `dir` that no one else can have opened (O_EXCL, mode 0600).
pub(crate) fn tempfile_in(dir: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    use std::os::unix::fs::OpenOptionsExt;
    for i in 0..100u32 {
        let path = dir.join(format!(".swarmrt-view-{}-{i}.tmp", std::process::id()));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)
        {
            Ok(f) => return Ok((path, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        "no free temporary name",
    ))
}

impl ViewError {
    /// Whether the input was at fault (exit 2), not the machine (a write that failed).
    pub fn is_input(&self) -> bool {
        !matches!(self, ViewError::Write { .. })
    }
}
