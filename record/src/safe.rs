//! Files of a run directory, opened so that no other user can redirect them.
//!
//! The threat is another local user who can write somewhere on the way to a run
//! directory: a shared `--out` (`mkdir -m 777 /tmp/r`) where they plant a symlink named
//! like a file the run writes late (`summary.json`'s temporary, `latency/`), or a
//! directory of theirs on the path that they can rename under the run. So:
//!
//! - [`check_dir`]: a directory a run writes into is the user's own, writable by nobody
//!   else, and every directory above it is the user's or root's and, where others may
//!   write to it, sticky (as /tmp is: nobody can rename another's entry there); a
//!   symlink on the way is the user's or root's. Then nobody else can change what a
//!   name inside it means.
//! - [`create`], [`create_dir`], [`write_whole`]: every file is created without
//!   following a symlink at its own name, as a second line of defence.
//! - [`read`]: a file read from a run directory (which may be someone else's) is a
//!   regular file, opened without following a symlink and without blocking on a FIFO,
//!   and at most a stated size: a `journal.txt` that is /dev/zero is refused, not read.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Component, Path, PathBuf};

/// The most a run's JSON or TOML file (summary.json, scenario.toml, pids.json) may hold.
pub const SMALL_FILE: u64 = 64 << 20;
/// The most a run's CSV, journal or event file may hold.
pub const LARGE_FILE: u64 = 8 << 30;

fn euid() -> u32 {
    // SAFETY: geteuid cannot fail.
    unsafe { libc::geteuid() }
}

fn refused(path: &Path, why: String) -> io::Error {
    io::Error::new(
        io::ErrorKind::PermissionDenied,
        format!("{}: {why}", path.display()),
    )
}

/// The name of user `uid` and its number (`alice (uid 1000)`), or the number alone.
pub fn user_name(uid: u32) -> String {
    match login_name(uid) {
        Some(name) => format!("{name} (uid {uid})"),
        None => format!("uid {uid}"),
    }
}

/// The login name of user `uid`, if the user database has one.
fn login_name(uid: u32) -> Option<String> {
    let mut buf = vec![0u8; 4096];
    // SAFETY: a plain C struct; zero is a valid value for every field.
    let mut pwd: libc::passwd = unsafe { std::mem::zeroed() };
    let mut found: *mut libc::passwd = std::ptr::null_mut();
    // SAFETY: getpwuid_r writes into buffers we own, sized as passed.
    let rc = unsafe {
        libc::getpwuid_r(
            uid,
            &mut pwd,
            buf.as_mut_ptr().cast(),
            buf.len(),
            &mut found,
        )
    };
    (rc == 0 && !found.is_null()).then(|| {
        // SAFETY: on success pw_name points at a NUL-terminated name inside `buf`.
        let name = unsafe { std::ffi::CStr::from_ptr(pwd.pw_name) };
        name.to_string_lossy().into_owned()
    })
}

/// Checks that nobody but this user (and root) can change what names inside `dir`
/// mean: `dir` is a directory of this user's, writable by nobody else, and every
/// directory above it is this user's or root's, and sticky where others may write to
/// it. A symlink on the way must be this user's or root's.
pub fn check_dir(dir: &Path) -> io::Result<()> {
    let me = euid();
    // The symlinks on the way, as given (canonicalising would hide them).
    let mut walked = PathBuf::new();
    for part in dir.components() {
        walked.push(part);
        if matches!(part, Component::Normal(_)) {
            let meta = std::fs::symlink_metadata(&walked)?;
            if meta.file_type().is_symlink() && meta.uid() != me && meta.uid() != 0 {
                return Err(refused(
                    &walked,
                    format!(
                        "a symlink of {}, on the way to the run directory (use the path it points to, or another --out)",
                        user_name(meta.uid())
                    ),
                ));
            }
        }
    }
    let real = dir.canonicalize()?;
    let meta = std::fs::metadata(&real)?;
    if !meta.is_dir() {
        return Err(refused(&real, "not a directory".into()));
    }
    if meta.uid() != me {
        return Err(refused(
            &real,
            format!(
                "belongs to {}, not to you: choose an --out of your own",
                user_name(meta.uid())
            ),
        ));
    }
    if meta.permissions().mode() & 0o022 != 0 && !private_group(&meta) {
        return Err(refused(
            &real,
            format!(
                "other users may write to it (mode {:o}): another user could replace the run's files; use a directory only you can write to",
                meta.permissions().mode() & 0o7777
            ),
        ));
    }
    match real.parent() {
        Some(parent) => check_parents(parent),
        None => Ok(()),
    }
}

/// Checks that `dir` and every directory above it are this user's or root's, and
/// sticky where others may write to them: nobody else can rename an entry there. For a
/// directory that does not exist yet, the nearest one above it that does is checked.
pub fn check_parents(dir: &Path) -> io::Result<()> {
    let mut existing = dir;
    while std::fs::symlink_metadata(existing).is_err() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p,
            _ => {
                existing = Path::new(".");
                break;
            }
        }
    }
    let me = euid();
    let real = existing.canonicalize()?;
    for above in real.ancestors() {
        let meta = std::fs::metadata(above)?;
        let mode = meta.permissions().mode();
        let stranger = meta.uid() != me && meta.uid() != 0;
        let shared = mode & 0o022 != 0 && mode & 0o1000 == 0 && !private_group(&meta);
        if stranger || shared {
            let who = if stranger {
                format!("belongs to {}, who", user_name(meta.uid()))
            } else {
                format!(
                    "other users may write to it (mode {:o}, not sticky), and",
                    mode & 0o7777
                )
            };
            return Err(refused(
                above,
                format!(
                    "{who} could rename the run directory under the run: choose an --out whose parents are yours or root's"
                ),
            ));
        }
    }
    Ok(())
}

/// Whether group write on `meta` lets nobody else in: the group is this user's own
/// private group (Debian's and Ubuntu's user-private groups, with umask 002), with no
/// other members.
fn private_group(meta: &std::fs::Metadata) -> bool {
    if meta.mode() & 0o002 != 0 {
        return false;
    }
    // SAFETY: getegid cannot fail.
    let gid = unsafe { libc::getegid() };
    if meta.gid() != gid {
        return false;
    }
    let Some(me) = login_name(euid()) else {
        return false;
    };
    std::fs::read_to_string("/etc/group").is_ok_and(|text| {
        text.lines().any(|l| {
            let f: Vec<&str> = l.split(':').collect();
            f.len() == 4
                && f[2].parse::<u32>().ok() == Some(gid)
                && f[3].split(',').all(|m| m.is_empty() || m == me)
        })
    })
}

fn options() -> OpenOptions {
    let mut o = OpenOptions::new();
    o.custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC);
    o
}

/// Creates (or truncates) the file `path` for writing, without following a symlink
/// there; the error names the file.
pub fn create(path: &Path) -> io::Result<File> {
    let file = options()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o644)
        .open(path)
        .map_err(|e| named(path, e))?;
    if !file.metadata()?.is_file() {
        return Err(refused(path, "not a regular file".into()));
    }
    Ok(file)
}

/// Creates the directory `path` (its parent must exist), or accepts it if it is a
/// directory of this user's already: never a symlink.
pub fn create_dir(path: &Path) -> io::Result<()> {
    match std::fs::DirBuilder::new().mode(0o755).create(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
            let meta = std::fs::symlink_metadata(path)?;
            if meta.is_dir() && meta.uid() == euid() {
                Ok(())
            } else {
                Err(refused(
                    path,
                    "exists and is not a directory of yours (a symlink?)".into(),
                ))
            }
        }
        Err(e) => Err(named(path, e)),
    }
}

/// Replaces `path` by a file holding `bytes`, in one rename, so that a reader sees the
/// old file or the new one, never a torn one. The temporary is made with O_EXCL under
/// a random name, and the rename replaces a symlink at `path` rather than following it.
pub fn write_whole(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut file = tempfile::NamedTempFile::new_in(dir).map_err(|e| named(path, e))?;
    file.write_all(bytes).map_err(|e| named(path, e))?;
    file.persist(path).map_err(|e| named(path, e.error))?;
    Ok(())
}

/// Opens `path` for reading: a regular file of at most `cap` bytes, not a symlink,
/// and never a FIFO that would block. The error does not name the file: the callers,
/// which read files of several kinds, do.
pub fn open(path: &Path, cap: u64) -> io::Result<File> {
    let no = |why: String| io::Error::new(io::ErrorKind::InvalidInput, why);
    let file = options()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(libc::ELOOP) {
                no("a symlink: a run's files are read only as they are".into())
            } else {
                e
            }
        })?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(no("not a regular file".into()));
    }
    if meta.len() > cap {
        return Err(no(format!(
            "{} bytes: more than the {cap} a run's file may hold",
            meta.len()
        )));
    }
    Ok(file)
}

/// The bytes of `path`, as [`open`] allows.
pub fn read(path: &Path, cap: u64) -> io::Result<Vec<u8>> {
    let file = open(path, cap)?;
    let mut bytes = Vec::new();
    // A file that grows while it is read stops at the cap.
    file.take(cap + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("more than the {cap} bytes a run's file may hold"),
        ));
    }
    Ok(bytes)
}

/// The text of `path`, as [`open`] allows.
pub fn read_to_string(path: &Path, cap: u64) -> io::Result<String> {
    String::from_utf8(read(path, cap)?)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "not UTF-8 text"))
}

/// An I/O error that names its file.
pub fn named(path: &Path, e: io::Error) -> io::Error {
    if e.to_string().starts_with(&path.display().to_string()) {
        return e;
    }
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// A run directory held open: [`RunDirHandle::vanished`] says whether the path still
/// names the directory the run created, so that a run whose directory was removed or
/// renamed under it says so instead of reporting files that are not there.
#[derive(Debug)]
pub struct RunDirHandle {
    path: PathBuf,
    dir: File,
}

impl RunDirHandle {
    pub fn open(path: &Path) -> io::Result<Self> {
        let dir = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_DIRECTORY | libc::O_NOFOLLOW | libc::O_CLOEXEC)
            .open(path)
            .map_err(|e| named(path, e))?;
        Ok(RunDirHandle {
            path: path.to_path_buf(),
            dir,
        })
    }

    /// `None` while the path still names the directory held; otherwise what became of it.
    pub fn vanished(&self) -> Option<String> {
        let held = self.dir.metadata().ok()?;
        match std::fs::symlink_metadata(&self.path) {
            Err(_) => Some(format!(
                "the run directory {} was removed during the run",
                self.path.display()
            )),
            Ok(now) if (now.dev(), now.ino()) != (held.dev(), held.ino()) => Some(format!(
                "the run directory {} was renamed or replaced during the run",
                self.path.display()
            )),
            Ok(_) if held.nlink() == 0 => Some(format!(
                "the run directory {} was removed during the run",
                self.path.display()
            )),
            Ok(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::symlink;

    #[test]
    fn a_symlink_is_never_written_through_nor_read() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim");
        std::fs::write(&victim, "keep").unwrap();
        let link = dir.path().join("summary.json");
        symlink(&victim, &link).unwrap();
        assert!(create(&link).is_err());
        assert!(read(&link, SMALL_FILE).is_err());
        // write_whole replaces the link itself.
        write_whole(&link, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        assert_eq!(std::fs::read_to_string(&link).unwrap(), "new");
        assert!(!std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        // A symlinked directory is not taken for a directory of the run.
        let elsewhere = dir.path().join("elsewhere");
        std::fs::create_dir(&elsewhere).unwrap();
        symlink(&elsewhere, dir.path().join("latency")).unwrap();
        assert!(create_dir(&dir.path().join("latency")).is_err());
    }

    #[test]
    fn reads_take_regular_files_within_their_cap_only() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("journal.txt");
        std::fs::write(&f, vec![b'x'; 100]).unwrap();
        assert_eq!(read(&f, 100).unwrap().len(), 100);
        let e = read(&f, 99).unwrap_err().to_string();
        assert!(e.contains("more than the 99"), "{e}");
        let e = read(Path::new("/dev/zero"), 10).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        // A FIFO is refused at once, not waited on.
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid C string.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read(&fifo, 10).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }

    #[test]
    fn a_directory_others_may_write_to_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        check_dir(&out).unwrap();
        std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_dir(&out).unwrap_err().to_string();
        assert!(e.contains("other users may write to it (mode 777)"), "{e}");
        // Below a directory anyone may write to but that is not sticky.
        let inner = out.join("run");
        std::fs::create_dir(&inner).unwrap();
        let e = check_dir(&inner).unwrap_err().to_string();
        assert!(e.contains("could rename the run directory"), "{e}");
        assert!(e.contains("not sticky"), "{e}");
        // Sticky, as /tmp: fine.
        std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o1777)).unwrap();
        check_dir(&inner).unwrap();
    }

    #[test]
    fn a_removed_or_renamed_run_directory_is_noticed() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let h = RunDirHandle::open(&out).unwrap();
        assert_eq!(h.vanished(), None);
        std::fs::rename(&out, dir.path().join("moved")).unwrap();
        std::fs::create_dir(&out).unwrap();
        assert!(h.vanished().unwrap().contains("renamed or replaced"));
        let h = RunDirHandle::open(&out).unwrap();
        std::fs::remove_dir(&out).unwrap();
        assert!(h.vanished().unwrap().contains("removed"));
    }
}
