//! Who removes a run's iceoryx2 files, and when: the last process out of a run (or of
//! one host of it) removes them once no node of it is alive; `swarmrt clean` removes
//! what runs killed outright left; a run that starts removes what a crashed run of the
//! same name left.

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use super::*;

/// Names of the dead nodes of a run, after removing their stale resources.
pub fn reap_dead_nodes(config: &Config) -> Vec<String> {
    let mut dead = Vec::new();
    let _ = Node::<Svc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let name = view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            let _ = view.try_remove_stale_resources();
            dead.push(name);
        }
        CallbackProgression::Continue
    });
    dead
}

/// Every file of the run (any host) still in /dev/shm or under the user's iceoryx2 root,
/// and its node directories: this user's only.
pub fn leftover_files(run: &str) -> Vec<std::path::PathBuf> {
    leftovers(|r, _| r == run)
}

/// Every file of one host of the run still in /dev/shm or under the user's iceoryx2
/// root, and its node directory: this user's only.
pub fn leftover_files_in(run: &str, host: u32) -> Vec<std::path::PathBuf> {
    leftovers(|r, d| r == run && d == host)
}

/// The swarmrt files, and node directories, of this user whose (run, host) `which`
/// picks. Another user's files are never listed, so never removed.
fn leftovers(which: impl Fn(&str, u32) -> bool) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    let root = ipc_root().ok();
    let mut stack: Vec<std::path::PathBuf> = std::iter::once("/dev/shm".into())
        .chain(root.clone())
        .collect();
    // The root may be in /dev/shm itself (it is by default): each directory once.
    let mut walked = std::collections::BTreeSet::new();
    while let Some(dir) = stack.pop() {
        if !walked.insert(dir.clone()) {
            continue;
        }
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            // Directly in /dev/shm iceoryx2 makes files only: a directory named like a
            // run's file (an --out there, say) is nobody's to remove.
            let in_root = root.as_ref().is_some_and(|r| path.starts_with(r));
            let file = e.file_type().is_ok_and(|t| t.is_file());
            let picked = (file || in_root)
                && parse_file_name(&e.file_name().to_string_lossy())
                    .is_some_and(|(r, d)| which(r, d));
            if picked && is_own(&path) {
                // A file of the run, or its node directory (with whatever is in it).
                found.push(path);
            } else if !picked && path.is_dir() && in_root {
                stack.push(path);
            }
        }
    }
    found
}

/// Whether a node named `name` of the run is alive.
pub fn node_alive(config: &Config, name: &str) -> bool {
    let mut alive = false;
    let _ = Node::<Svc>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            if view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
            {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// Whether any node of the run is alive.
pub fn any_node_alive(config: &Config) -> bool {
    let mut alive = false;
    let _ = Node::<Svc>::list(config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    alive
}

/// Ends a run's life on the machine: cleans dead nodes, then, once no node of the run is
/// alive, removes the files iceoryx2 keeps for the prefix (the global management
/// segment outlives its nodes by design). The prefix is the run's own, so no other run
/// can be using them. Waits up to `patience` for live nodes to go. Returns what is left.
pub fn finish_run(run: &str, patience: std::time::Duration) -> Result<Vec<std::path::PathBuf>> {
    let until = std::time::Instant::now() + patience;
    let mut hosts: std::collections::BTreeSet<u32> = leftovers(|r, _| r == run)
        .iter()
        .filter_map(|p| host_of(p))
        .collect();
    hosts.insert(0);
    for host in hosts {
        let left = until.saturating_duration_since(std::time::Instant::now());
        finish_host(run, host, left)?;
    }
    Ok(leftover_files(run))
}

fn host_of(path: &std::path::Path) -> Option<u32> {
    parse_file_name(&path.file_name()?.to_string_lossy()).map(|(_, d)| d)
}

/// [`finish_run`] for one host of the run: what the last process out of a host
/// does. Returns what is left of that host.
pub fn finish_host(
    run: &str,
    host: u32,
    patience: std::time::Duration,
) -> Result<Vec<std::path::PathBuf>> {
    let config = config_in(run, host)?;
    let until = std::time::Instant::now() + patience;
    loop {
        reap_dead_nodes(&config);
        if !any_node_alive(&config) {
            break;
        }
        if std::time::Instant::now() >= until {
            return Ok(leftover_files_in(run, host));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    for path in leftover_files_in(run, host) {
        let _ = if path.is_dir() {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
    }
    Ok(leftover_files_in(run, host))
}

/// What `swarmrt clean` did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Cleaned {
    /// Runs none of whose files is left.
    pub runs: Vec<String>,
    /// Runs with a live process: left alone.
    pub live: Vec<String>,
    /// Files that could not be removed.
    pub stuck: Vec<std::path::PathBuf>,
    /// How many files (and node directories) were removed.
    pub removed: usize,
}

/// Every run of this user that has files in /dev/shm or the iceoryx2 root but no live
/// node: cleans each (see [`finish_run`]) and says what it really removed.
pub fn clean_all() -> Result<Cleaned> {
    let mut hosts = std::collections::BTreeSet::new();
    for path in leftovers(|_, _| true) {
        if let Some((run, host)) = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(parse_file_name)
        {
            hosts.insert((run.to_string(), host));
        }
    }
    let runs: std::collections::BTreeSet<String> = hosts.iter().map(|(r, _)| r.clone()).collect();
    let mut out = Cleaned::default();
    for run in runs {
        let mut of_run = hosts.iter().filter(|(r, _)| *r == run);
        if of_run.any(|(r, d)| config_in(r, *d).is_ok_and(|c| any_node_alive(&c))) {
            out.live.push(run);
            continue;
        }
        let before = leftover_files(&run).len();
        let left = finish_run(&run, std::time::Duration::ZERO)?;
        out.removed += before.saturating_sub(left.len());
        if left.is_empty() {
            out.runs.push(run);
        } else {
            out.stuck.extend(left);
        }
    }
    Ok(out)
}

/// Removes what dead processes of the run left behind; returns the dead nodes' names.
pub fn cleanup_run(run: &str) -> Result<Vec<String>> {
    Ok(reap_dead_nodes(&config(run)?))
}

/// Carries out what [`swarmrt_protocol::cleanup::cleanup`] decided for a process of run
/// `run` as it leaves, waiting up to `wait` for the run's (or host's) nodes to go;
/// returns what is left.
pub fn leave(
    rule: swarmrt_protocol::cleanup::Cleanup,
    run: &str,
    wait: std::time::Duration,
) -> Result<Vec<std::path::PathBuf>> {
    use swarmrt_protocol::cleanup::Cleanup;
    match rule {
        Cleanup::Leave => Ok(Vec::new()),
        Cleanup::Run => finish_run(run, wait),
        Cleanup::Host(host) => finish_host(run, host, wait),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::{file_prefix, ipc_root};

    #[test]
    fn a_run_file_under_a_root_inside_dev_shm_is_listed_once() {
        // The default root is in /dev/shm, which the walk also lists: each directory
        // is walked once, so each file is found once.
        let run = format!("leftover-once-{}", std::process::id());
        let root = ipc_root().unwrap();
        let nodes = root.join("nodes");
        std::fs::create_dir_all(&nodes).unwrap();
        let file = nodes.join(format!("{}node", file_prefix(&run)));
        std::fs::write(&file, b"").unwrap();
        let found = leftover_files(&run);
        std::fs::remove_file(&file).unwrap();
        assert_eq!(found, vec![file], "{root:?}");
    }
}
