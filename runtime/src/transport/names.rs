//! What a run's iceoryx2 files and services are called, and the config that puts them
//! there: every name derives from the run name (and the host's number), so two runs
//! never see each other.

use iceoryx2::prelude::*;

use super::{ipc, Sizes, Svc};
use crate::error::{InputError, Result};

/// The longest run name (it goes into file names).
pub const MAX_RUN_NAME: usize = 40;

/// Checks a run name: 1..=40 characters of [A-Za-z0-9_-]. Never a `.`: that ends the
/// run's name in its file prefix.
pub fn check_run_name(run: &str) -> Result<(), InputError> {
    let ok = !run.is_empty()
        && run.len() <= MAX_RUN_NAME
        && run
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(InputError::range(
            "--run",
            format!("{run:?}"),
            format!("must be 1 to {MAX_RUN_NAME} characters of A-Z a-z 0-9 _ -"),
        ))
    }
}

/// The iceoryx2 file prefix of a run's host 0 (the clock's): every file it makes in
/// /dev/shm and in the iceoryx2 root starts with this. It ends in `.`, which no run name has,
/// so no other run's prefix extends it (`a` and `a_x` are `iox2_swarmrt_a.` and
/// `iox2_swarmrt_a_x.`).
pub fn file_prefix(run: &str) -> String {
    file_prefix_in(run, 0)
}

/// The file prefix of a run's host: host 0 is `iox2_swarmrt_<run>.`, host k > 0
/// `iox2_swarmrt<k>_<run>.`. The processes of one host of the run use only its prefix (see
/// `swarmrt-bridge`): its own prefix means its own services, nodes and files, which no
/// other host sees. No prefix extends another: each ends in `.`, and the characters
/// after `iox2_swarmrt` (`_` against a digit) tell host 0 from the others.
pub fn file_prefix_in(run: &str, host: u32) -> String {
    if host == 0 {
        format!("{PREFIX}_{run}.")
    } else {
        format!("{PREFIX}{host}_{run}.")
    }
}

/// What every swarmrt file prefix starts with.
pub(crate) const PREFIX: &str = "iox2_swarmrt";

/// The run and host of a swarmrt iceoryx2 file, from its name.
pub(crate) fn parse_file_name(name: &str) -> Option<(&str, u32)> {
    let rest = name.strip_prefix(PREFIX)?;
    let (host, rest) = match rest.strip_prefix('_') {
        Some(r) => (0, r),
        None => {
            let (d, r) = rest.split_once('_')?;
            let d: u32 = d.parse().ok().filter(|&d| d > 0)?;
            (d, r)
        }
    };
    // Run names have no '.': the first one after the prefix ends the name.
    let (run, _) = rest.split_once('.')?;
    check_run_name(run).ok()?;
    Some((run, host))
}

/// The iceoryx2 config of a run: defaults, with the run's own file prefix, and no
/// search for dead nodes when a node is created or dropped or a service opened.
///
/// That search scans every node of the run, so N processes starting cost O(N²), which
/// dominated the start-up of hundreds of agents. The run reaps its dead
/// itself: a respawned agent cleans as it starts ([`config_cleaning`]), and the last
/// process out removes everything ([`finish_run`]).
pub fn config(run: &str) -> Result<Config> {
    config_in(run, 0)
}

/// [`config`] of one host of the run.
pub fn config_in(run: &str, host: u32) -> Result<Config> {
    let mut config = config_cleaning_in(run, host)?;
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

/// The run's config with iceoryx2's dead-node cleanup on: for a process that takes the
/// place of a dead one (a respawned agent), whose ports would otherwise stay taken.
pub fn config_cleaning(run: &str) -> Result<Config> {
    config_cleaning_in(run, 0)
}

/// [`config_cleaning`] of one host of the run.
pub fn config_cleaning_in(run: &str, host: u32) -> Result<Config> {
    check_run_name(run)?;
    // iceoryx2 warns on stderr that no config file was found; we configure in code.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| set_log_level(LogLevel::Error));
    let mut config = Config::default();
    let prefix = file_prefix_in(run, host);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(ipc("prefix"))?;
    let root = format!("{}/", super::ipc_root()?.display());
    config
        .global
        .set_root_path(&Path::new(root.as_bytes()).map_err(ipc("iceoryx2 root"))?);
    config.global.node.directory =
        Path::new(node_directory(&prefix).as_bytes()).map_err(ipc("node directory"))?;
    Ok(config)
}

/// Sizes an agent process's room for connections to tick publishers that are gone.
///
/// iceoryx2 keeps such a connection while its subscriber still borrows a sample of it,
/// and its default room is for 128 of them, about 3.6 KiB each, allocated and touched
/// when the subscriber is made: 472 KiB of every agent's private memory (`strace -k` of
/// an agent's mmaps). An agent's one subscriber is the ticks', and a gone publisher it
/// still borrows from (the clock, or a bridge that was replaced) is behind one of the at
/// most `held_ticks` ticks it holds, so that many is room enough; iceoryx2 takes no less
/// than a subscriber's borrow limit anyway. The clock keeps the default: its state
/// subscribers may see many agents die at once.
pub fn size_agent_connections(config: &mut Config, sizes: Sizes) {
    config
        .defaults
        .publish_subscribe
        .subscriber_expired_connection_buffer = sizes.held_ticks.max(2);
}

/// The run's (host's) own directory for its nodes under the user's iceoryx2 root
/// ([`super::ipc_root`]), beside iceoryx2's `nodes`: `nodes/iox2_swarmrt_<run>.nodes`.
///
/// iceoryx2 makes a directory per node before the node's files, and a process killed in
/// between (a failed start-up SIGKILLs those already started) leaves it empty: no file
/// names it, and in the shared directory no run could tell it for its own. In the run's
/// own directory, the last process out removes it with the rest ([`finish_host`]).
pub(crate) fn node_directory(prefix: &str) -> String {
    format!("nodes/{prefix}nodes")
}

pub(crate) fn service_name(run: &str, what: &str) -> Result<ServiceName> {
    ServiceName::new(&format!("swarmrt/{run}/{what}")).map_err(ipc("service name"))
}

/// A node of the run, with iceoryx2's own signal handling off (we install ours).
pub fn node(config: &Config, name: &str) -> Result<Node<Svc>> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ipc("node name"))?)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(ipc("create node"))
}

/// iceoryx2 creates its node counter (`<prefix>…global_mgmt`, 16 bytes) 0666, so that
/// any user could write it and make every later node of the run fail to start. Once it
/// exists (after the first node of the run: the supervisor's, a hand-started clock's,
/// or an agent host's bridge's), the run's own user makes it 0600 (only the owner can;
/// a counter of another user's is the squat check's business).
pub fn private_global_mgmt(config: &Config) {
    let prefix = config.global.prefix.to_string();
    let prefix = prefix.as_str();
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    // SAFETY: geteuid cannot fail.
    let me = unsafe { libc::geteuid() };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(prefix) && name.ends_with("global_mgmt")) {
            continue;
        }
        let file = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
            .open(entry.path());
        if let Ok(file) = file {
            let mine = file.metadata().is_ok_and(|m| m.is_file() && m.uid() == me);
            if mine {
                let _ = file.set_permissions(std::fs::Permissions::from_mode(0o600));
            }
        }
    }
}
