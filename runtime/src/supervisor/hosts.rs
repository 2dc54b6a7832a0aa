//! How a run's agents are split over hosts, and where the clock host's bridge listens.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{Error, InputError, Result};

/// How a run's agents are split over hosts, each host with its own iceoryx2 files, joined to the
/// others only by its bridge (`swarmrt bridge`, over Zenoh).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Hosts {
    /// Every process in one host: no bridge.
    #[default]
    One,
    /// `k` hosts on this machine, the agents split in k contiguous blocks, host 0
    /// (with the clock) first; the bridges meet over loopback. The test and demo form.
    Local { k: usize },
    /// Agents `remote` run on other machines, started there by hand with
    /// `swarmrt bridge` and `swarmrt agent --ids`; this host's bridge listens at
    /// `listen`.
    Remote {
        listen: String,
        remote: std::ops::Range<usize>,
    },
}

impl Hosts {
    /// The agent ids of each host spawned here, host 0 first.
    pub fn blocks(&self, agents: usize) -> Vec<std::ops::Range<usize>> {
        match self {
            Hosts::One => std::iter::once(0..agents).collect(),
            Hosts::Local { k } => (0..*k)
                .map(|h| h * agents / k..(h + 1) * agents / k)
                .collect(),
            Hosts::Remote { remote, .. } => std::iter::once(0..remote.start).collect(),
        }
    }

    /// The agents not on the clock's host (host 0).
    pub fn remote_agents(&self, agents: usize) -> std::ops::Range<usize> {
        match self {
            Hosts::One => agents..agents,
            Hosts::Local { .. } => self.blocks(agents)[0].end..agents,
            Hosts::Remote { remote, .. } => remote.clone(),
        }
    }

    /// Checks the split against the agent count.
    pub fn check(&self, agents: usize) -> Result<(), InputError> {
        match self {
            Hosts::One => Ok(()),
            Hosts::Local { k } if *k < 1 || *k > agents.min(16) => Err(InputError::range(
                "--hosts",
                k,
                format!(
                    "must be in 1..={} (at most the agents, and 16)",
                    agents.min(16)
                ),
            )),
            Hosts::Local { .. } => Ok(()),
            Hosts::Remote { remote, .. } => {
                if remote.start < 1 || remote.start >= remote.end || remote.end != agents {
                    Err(InputError::range(
                        "--remote",
                        format!("{}..{}", remote.start, remote.end),
                        format!("must be A..{agents} with 1 <= A < {agents}: the last agents, on other hosts"),
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }
}

/// The run's host key, which every bridge of a run over hosts must hold: written once
/// per run into its directory, mode 0600, for the supervised bridges to read and for
/// the user to copy to the run's other machines.
pub fn key_file(out: &Path) -> PathBuf {
    out.join("host-key")
}

/// Makes the run's host key (32 random bytes, in hex) in [`key_file`].
pub(super) fn write_host_key(out: &Path) -> Result<PathBuf> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut key = [0u8; 32];
    // SAFETY: getrandom fills the buffer we own.
    let n = unsafe { libc::getrandom(key.as_mut_ptr().cast(), key.len(), 0) };
    if n != key.len() as isize {
        return Err(Error::Fault(
            "no entropy for the run's host key (getrandom failed)".into(),
        ));
    }
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let path = key_file(out);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&path)
        .and_then(|mut f| f.write_all(format!("{hex}\n").as_bytes()))
        .map_err(|e| Error::Fault(format!("{}: {e}", path.display())))?;
    Ok(path)
}

/// Where the clock host's bridge of a `Hosts::Local` run writes the endpoint it
/// listens on: it binds port 0 and the kernel picks, so two runs never race for a port.
pub(super) fn endpoint_file(out: &Path) -> PathBuf {
    out.join(".bridge-endpoint")
}

/// How often the supervisor looks for the endpoint file while the bridge starts: a
/// file's appearance wakes nobody.
const ENDPOINT_LOOK_EVERY: Duration = Duration::from_millis(5);

/// Waits for the endpoint the clock host's bridge listens on.
pub(super) fn read_endpoint(out: &Path, bridge: u32, patience: Duration) -> Result<String> {
    let until = Instant::now() + patience;
    loop {
        if let Ok(text) = std::fs::read_to_string(endpoint_file(out)) {
            if text.ends_with('\n') {
                let _ = std::fs::remove_file(endpoint_file(out));
                return Ok(text.trim().to_string());
            }
        }
        if crate::process::pid_gone(bridge) {
            return Err(Error::Fault(
                "the clock host's bridge exited before it listened".into(),
            ));
        }
        if Instant::now() > until {
            return Err(Error::Fault(format!(
                "the clock host's bridge did not listen within {patience:?}"
            )));
        }
        std::thread::sleep(ENDPOINT_LOOK_EVERY);
    }
}
