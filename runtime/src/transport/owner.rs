//! Whose files a run uses: every file of a run is its user's own.
//!
//! - iceoryx2's root (its node and service files) is a directory of the user's own,
//!   `/dev/shm/swarmrt-<uid>` or `$SWARMRT_IPC_DIR`, made mode 0700 and refused if another
//!   user owns it or may enter it: two users' runs never share a directory, and no
//!   user's directory modes keep another out.
//! - /dev/shm is shared by every user. A file there with a run's prefix that another
//!   user owns (made in advance to squat the name, or another user's run of the same
//!   name) is refused before the run makes anything, naming the file and its owner; the
//!   wake page is checked again once opened ([`check_own_fd`]). Clean-up only ever
//!   looks at, and removes, the user's own files.

use std::os::unix::fs::{DirBuilderExt, MetadataExt};
use std::path::{Path, PathBuf};

use crate::error::{Error, InputError, Result};

/// The environment variable that sets the iceoryx2 root of this user's runs.
pub const IPC_DIR_VAR: &str = "SWARMRT_IPC_DIR";

/// This process's effective user.
pub fn euid() -> u32 {
    // SAFETY: geteuid cannot fail.
    unsafe { libc::geteuid() }
}

pub use swarmrt_record::safe::user_name;

/// The iceoryx2 root of this user's runs: `$SWARMRT_IPC_DIR`, or `/dev/shm/swarmrt-<uid>`.
///
/// In memory (tmpfs), beside the run's shared memory, not on the disk: a run makes and
/// removes about 14 files per process there, and on a disk's file system, after many
/// runs had deleted many files, finding free inodes was most of a run's start-up (ext4's
/// `recently_deleted` and `find_get_block_common` at the top of a `perf record` of it).
/// Made (mode 0700) if missing; refused if it is not a directory of this user's that
/// only this user may enter.
///
/// Anyone may make `/dev/shm/swarmrt-<uid>` for every uid before its user does. A
/// default root that is another user's (or not a directory) is not used: the root is
/// then `$XDG_RUNTIME_DIR/swarmrt` (the user's own tmpfs, where a login session has
/// one), or else a new directory `/dev/shm/swarmrt-<uid>-<random>` that nobody can
/// guess. Every process a run starts is told the root it uses ([`IPC_DIR_VAR`]).
pub fn ipc_root() -> Result<PathBuf> {
    static ROOT: std::sync::OnceLock<std::result::Result<PathBuf, String>> =
        std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        if let Some(dir) = std::env::var_os(IPC_DIR_VAR).map(PathBuf::from) {
            return check_root(&dir).map(|()| dir);
        }
        let default = PathBuf::from(format!("/dev/shm/swarmrt-{}", euid()));
        match check_root(&default) {
            Ok(()) => Ok(default),
            Err(refused) => {
                let dir = fallback_root().ok_or_else(|| refused.clone())?;
                let _ = FALLBACK.set(format!(
                    "{refused}; this run uses {} instead (start a process of it by hand with {IPC_DIR_VAR}={0})",
                    dir.display()
                ));
                Ok(dir)
            }
        }
    })
    .clone()
    .map_err(|e| InputError::Other(e).into())
}

/// Why the root is not the default one, when it is not: for the CLI to say.
static FALLBACK: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Why [`ipc_root`] is a fallback, if it is.
pub fn ipc_root_note() -> Option<&'static str> {
    FALLBACK.get().map(String::as_str)
}

/// Removes a fallback root made for this run (`/dev/shm/swarmrt-<uid>-<random>`) once
/// it holds nothing but iceoryx2's empty directories.
pub fn remove_fallback_root() {
    let Ok(root) = ipc_root() else { return };
    if FALLBACK.get().is_none() || !root.starts_with("/dev/shm") {
        return;
    }
    for sub in ["nodes", "services"] {
        let _ = std::fs::remove_dir(root.join(sub));
    }
    let _ = std::fs::remove_dir(&root);
}

/// The root when the default one is taken: see [`ipc_root`].
fn fallback_root() -> Option<PathBuf> {
    if let Some(xdg) = std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from) {
        let owned = std::fs::symlink_metadata(&xdg)
            .is_ok_and(|m| m.is_dir() && m.uid() == euid() && m.mode() & 0o077 == 0);
        let dir = xdg.join("swarmrt");
        if owned && check_root(&dir).is_ok() {
            return Some(dir);
        }
    }
    for _ in 0..8 {
        let random = crate::os::random_nonzero() & 0xffff_ffff;
        let dir = PathBuf::from(format!("/dev/shm/swarmrt-{}-{random:08x}", euid()));
        // A new directory only: one that exists already is someone else's guess.
        if std::fs::DirBuilder::new().mode(0o700).create(&dir).is_ok() && check_root(&dir).is_ok() {
            return Some(dir);
        }
    }
    None
}

/// The limit on the root's path: iceoryx2's paths under it hold up to about 150 more
/// characters, and a longer one failed inside iceoryx2 with an error of its own.
pub const MAX_ROOT: usize = 64;

/// Makes `dir` (0700) if it is missing, then checks it is this user's own.
fn check_root(dir: &Path) -> std::result::Result<(), String> {
    if !dir.is_absolute() {
        return Err(format!(
            "{IPC_DIR_VAR} = {}: must be an absolute path",
            dir.display()
        ));
    }
    let len = dir.as_os_str().len();
    if len > MAX_ROOT {
        return Err(format!(
            "{IPC_DIR_VAR} = {}: {len} characters, must be at most {MAX_ROOT} (iceoryx2's file paths go below it)",
            dir.display()
        ));
    }
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(format!("cannot make {}: {e}", dir.display())),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let fix = format!("remove it, or set {IPC_DIR_VAR} to a directory of your own");
    if !meta.is_dir() {
        return Err(format!(
            "{} is not a directory (a symbolic link or a file): {fix}",
            dir.display()
        ));
    }
    if meta.uid() != euid() {
        return Err(format!(
            "{} belongs to {}, not to you ({}): {fix}",
            dir.display(),
            user_name(meta.uid()),
            user_name(euid())
        ));
    }
    if meta.mode() & 0o077 != 0 {
        return Err(format!(
            "{} has mode {:o}, which lets other users in: `chmod 700` it, or set {IPC_DIR_VAR}",
            dir.display(),
            meta.mode() & 0o777
        ));
    }
    Ok(())
}

/// The files in /dev/shm named for run `run` (any host) that another user owns.
pub fn foreign_files(run: &str) -> Vec<(PathBuf, u32)> {
    let me = euid();
    std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| {
            super::parse_file_name(&e.file_name().to_string_lossy()).is_some_and(|(r, _)| r == run)
        })
        .filter_map(|e| {
            let uid = std::fs::symlink_metadata(e.path()).ok()?.uid();
            (uid != me).then(|| (e.path(), uid))
        })
        .collect()
}

/// Refuses run `run` if another user owns a file of its name in /dev/shm.
pub fn check_no_foreign_files(run: &str) -> Result<()> {
    let foreign = foreign_files(run);
    match foreign.first() {
        None => Ok(()),
        Some((path, uid)) => Err(InputError::Other(format!(
            "run `{run}`: {} belongs to {}{}: another user holds this run's name (choose another --run)",
            path.display(),
            user_name(*uid),
            if foreign.len() > 1 {
                format!(", and {} more files", foreign.len() - 1)
            } else {
                String::new()
            }
        ))
        .into()),
    }
}

/// Whether `path` is this user's (for clean-up: another user's file is never touched).
pub fn is_own(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.uid() == euid())
}

/// Checks that the open file `fd` (named `name`) is this user's and private to it: a
/// page another user made in advance is refused, never used.
pub fn check_own_fd(fd: libc::c_int, name: &str) -> Result<()> {
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    // SAFETY: fstat on a descriptor we own, into a struct we own.
    if unsafe { libc::fstat(fd, &mut st) } != 0 {
        return Err(Error::Io(std::io::Error::last_os_error()));
    }
    if st.st_uid != euid() || st.st_mode & 0o077 != 0 {
        return Err(InputError::Other(format!(
            "{name} belongs to {} with mode {:o}: another user made it in advance (choose another --run)",
            user_name(st.st_uid),
            st.st_mode & 0o777
        ))
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ipc_root_open_to_others_or_not_a_directory_is_refused() {
        let tmp = std::env::temp_dir().join(format!("swarmrt-owner-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        let dir = tmp.join("root");
        std::fs::create_dir_all(&tmp).unwrap();
        assert_eq!(check_root(&dir), Ok(()));
        let mode = std::fs::metadata(&dir).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o700, "made private");
        std::fs::set_permissions(&dir, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .unwrap();
        let e = check_root(&dir).unwrap_err();
        assert!(e.contains("has mode 755, which lets other users in"), "{e}");
        let file = tmp.join("file");
        std::fs::write(&file, "").unwrap();
        let e = check_root(&file).unwrap_err();
        assert!(e.contains("is not a directory"), "{e}");
        assert!(check_root(Path::new("relative")).is_err());
        std::fs::remove_dir_all(&tmp).unwrap();
    }
}
