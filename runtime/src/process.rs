//! Processes: starting and reaping children, signal handling, start-up memory.

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crossbeam::channel::{self, Receiver};

use crate::error::{Error, Result};
use crate::launch::{Launch, LAUNCH_VAR};
use crate::wire::now;
use swarmrt_protocol::Nanos;

/// Installs SIGINT/SIGTERM handling once per process; returns the flag it sets.
pub fn stop_flag() -> Arc<AtomicBool> {
    stop_handler().flag.clone()
}

/// A channel that receives one message per SIGINT/SIGTERM from now on (and the flag
/// of [`stop_flag`] is set): for a shell that waits on channels, so that it hears a
/// stop at once instead of looking at the flag now and then.
pub fn stop_notices() -> Receiver<()> {
    let (tx, rx) = channel::bounded(1);
    if let Ok(mut senders) = stop_handler().notify.lock() {
        senders.push(tx);
    }
    rx
}

struct StopHandler {
    flag: Arc<AtomicBool>,
    notify: Arc<std::sync::Mutex<Vec<channel::Sender<()>>>>,
}

fn stop_handler() -> &'static StopHandler {
    static HANDLER: std::sync::OnceLock<StopHandler> = std::sync::OnceLock::new();
    HANDLER.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let notify = Arc::new(std::sync::Mutex::new(Vec::<channel::Sender<()>>::new()));
        let (f, n) = (flag.clone(), notify.clone());
        // ctrlc runs this on a thread of its own, not in the signal handler: it may lock.
        // If a handler is already installed (a library user's), we just never see the flag.
        let _ = ctrlc::set_handler(move || {
            f.store(true, Ordering::SeqCst);
            if let Ok(mut senders) = n.lock() {
                // A full channel has a notice waiting already; a disconnected one's
                // shell has gone.
                senders.retain(|tx| {
                    !matches!(tx.try_send(()), Err(channel::TrySendError::Disconnected(_)))
                });
            }
        });
        StopHandler { flag, notify }
    })
}

/// Gives back what start-up left resident: freed heap (`malloc_trim`), and the pages
/// of code mapped from files (argument parsing, TOML, service set-up) that the step
/// loop never runs. Read-only private file mappings lose nothing: a page the loop does
/// use is faulted back in from the page cache on first touch. Returns the KiB of RSS
/// released (0 where /proc is not readable).
pub fn trim_startup_memory() -> u64 {
    let rss = || {
        std::fs::read_to_string("/proc/self/statm")
            .ok()
            .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
            .unwrap_or(0)
            * 4
    };
    let before = rss();
    // SAFETY: malloc_trim only returns free heap to the kernel.
    unsafe { libc::malloc_trim(0) };
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap_or_default();
    for line in maps.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        // address perms offset dev inode path: code (r-xp) mapped from a file.
        if f.len() < 6 || f[1] != "r-xp" || !f[5].starts_with('/') {
            continue;
        }
        let Some((a, b)) = f[0].split_once('-') else {
            continue;
        };
        let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16)) else {
            continue;
        };
        // SAFETY: the range is one of our own read-only, private file mappings; dropping
        // its pages only makes the next access re-read them from the page cache.
        unsafe { libc::madvise(a as *mut libc::c_void, b - a, libc::MADV_DONTNEED) };
    }
    before.saturating_sub(rss())
}

/// A child exit seen by the reaper: pid, exit code (or 128 + signal), when.
pub type Exit = (u32, i32, Nanos);

/// A thread that reaps every child and reports (pid, exit code, when).
pub fn spawn_reaper() -> Receiver<Exit> {
    let (tx, rx) = channel::unbounded();
    std::thread::Builder::new()
        .name("reaper".into())
        .spawn(move || loop {
            let mut status = 0;
            // SAFETY: waitpid on our own children; status is ours.
            let pid = unsafe { libc::waitpid(-1, &mut status, 0) };
            if pid < 0 {
                if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                    continue;
                }
                break; // ECHILD: no children left
            }
            let code = if libc::WIFEXITED(status) {
                libc::WEXITSTATUS(status)
            } else if libc::WIFSIGNALED(status) {
                128 + libc::WTERMSIG(status)
            } else {
                continue;
            };
            if tx.send((pid as u32, code, now())).is_err() {
                break;
            }
        })
        .ok();
    rx
}

/// Starts one child in its own process group. If we die it gets SIGTERM, on which it
/// stops cleanly (the clock then tells the agents and removes the run's files). Never
/// `wait()` on it through std: reap it with `waitpid`. It runs `<exe> launched <label>`
/// and finds what to do in `launch`, and the run's secret in `token`, both handed down
/// in the environment ([`LAUNCH_VAR`], [`TOKEN_VAR`]), where `ps` does not show them.
pub fn spawn(exe: &Path, launch: &Launch, token: Option<u64>) -> Result<u32> {
    let mut cmd = Command::new(exe);
    match token {
        Some(t) => cmd.env(TOKEN_VAR, t.to_string()),
        None => cmd.env_remove(TOKEN_VAR),
    };
    cmd.env(LAUNCH_VAR, launch.to_json())
        .args(["launched", &launch.label(), launch.run()]);
    start(cmd, launch.inherited_fd())
}

/// Becomes `<exe> launched <label> <run>` with `launch` in its environment, as [`spawn`]
/// starts it, in this process (exec): how `swarmrt bridge` hands over to the bridge's
/// own binary. Returns only if the exec failed.
pub fn exec(exe: &Path, launch: &Launch) -> Error {
    use std::os::unix::process::CommandExt;
    let e = Command::new(exe)
        .env(LAUNCH_VAR, launch.to_json())
        .args(["launched", &launch.label(), launch.run()])
        .exec();
    Error::Fault(format!("cannot start {}: {e}", exe.display()))
}

/// Starts `<exe> args…` as [`spawn`] starts a process of a run: for the scaling
/// benchmark's bare baseline processes, which are no process of a run.
pub fn spawn_args(exe: &Path, args: &[String]) -> Result<u32> {
    let mut cmd = Command::new(exe);
    cmd.env_remove(TOKEN_VAR).env_remove(LAUNCH_VAR).args(args);
    start(cmd, None)
}

/// Starts `cmd`; `keep`, a descriptor of ours, stays open in the child across its exec.
fn start(mut cmd: Command, keep: Option<i32>) -> Result<u32> {
    let parent = std::process::id() as libc::pid_t;
    // Every process of the run uses the iceoryx2 root this one does (a fallback, when
    // the default one was taken, is found by no other way).
    if let Ok(root) = crate::transport::ipc_root() {
        cmd.env(crate::transport::IPC_DIR_VAR, root);
    }
    let exe = cmd.get_program().to_owned();
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    cmd.process_group(0);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died before prctl took effect.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            if let Some(fd) = keep {
                // Only in the child: the parent's copy stays close-on-exec.
                if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .map_err(|e| Error::Fault(format!("cannot start {}: {e}", exe.to_string_lossy())))?;
    // The reaper thread collects it; never wait() on the Child.
    Ok(child.id())
}

/// Sends the core's signal `sig` to process `pid` (a child of ours).
pub fn send(pid: u32, sig: swarmrt_protocol::supervise::Sig) {
    let signal = match sig {
        swarmrt_protocol::supervise::Sig::Term => libc::SIGTERM,
        swarmrt_protocol::supervise::Sig::Kill => libc::SIGKILL,
    };
    // SAFETY: plain syscall on our own child.
    unsafe { libc::kill(pid as libc::pid_t, signal) };
}

/// Whether process `pid` is stopped (SIGSTOP, or a debugger's).
pub fn stopped(pid: u32) -> bool {
    process_state(pid) == Some('T')
}

/// The state letter of /proc/PID/stat (R, S, D, T, Z, ...).
fn process_state(pid: u32) -> Option<char> {
    // "pid (comm) state ...": the comm may hold spaces and parentheses.
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    rest.trim_start().chars().next()
}

/// Whether process `pid` is gone: it does not exist, or it is a zombie (dead, not yet
/// reaped by its parent).
///
/// Why not ask iceoryx2 whether a node is dead: its node monitors are POSIX record locks,
/// and a process that lists the nodes of its own run opens its own monitor file and, on
/// closing it, releases its own lock, so that every other process then sees it dead.
pub fn pid_gone(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    let exists = unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH);
    if !exists {
        return true;
    }
    // /proc/PID/stat: "pid (comm) state ..."; the comm may hold spaces and parentheses.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, rest)| rest.trim_start().starts_with('Z'))
        })
        .unwrap_or(false)
}

/// The environment variable that hands the run's secret to the processes it starts.
pub const TOKEN_VAR: &str = "SWARMRT_TOKEN";

/// A fresh random run secret (never 0, which means "none").
pub fn new_token() -> u64 {
    crate::os::random_nonzero()
}

/// This process's run secret, if the supervisor started it with one.
pub fn token() -> Option<u64> {
    std::env::var(TOKEN_VAR)
        .ok()?
        .parse()
        .ok()
        .filter(|t| *t != 0)
}

/// Files this process creates from now on are readable and writable by its user only.
pub fn private_files() {
    // SAFETY: umask only changes this process's file-creation mask.
    unsafe { libc::umask(0o077) };
}

/// Checks that this machine's limits allow a run of `agents` agent processes: open
/// files for the clock (raised to the hard limit first) and processes for the user.
pub fn preflight(agents: usize) -> Result<()> {
    let files = crate::os::raise_fd_limit();
    let need = crate::os::files_needed(agents);
    if files < need {
        return Err(swarmrt_scenario::InputError::range(
            "agents",
            agents,
            format!(
                "needs about {need} open files in the clock; the hard limit is {files} (raise it with `ulimit -Hn`, or run fewer agents)"
            ),
        )
        .into());
    }
    let procs = crate::os::raise_to_hard(libc::RLIMIT_NPROC);
    let need = agents as u64 + 8;
    if procs != libc::RLIM_INFINITY && procs < need {
        return Err(swarmrt_scenario::InputError::range(
            "agents",
            agents,
            format!("needs {need} processes; the process limit is {procs} (`ulimit -u`)"),
        )
        .into());
    }
    Ok(())
}

/// Why a process of the run that exited with `code` died, when that was SIGBUS: a
/// write to a shared-memory page the kernel could not back, which is what a full
/// /dev/shm does (another user can fill it). Empty for any other code.
pub fn sigbus_note(code: i32) -> String {
    if code != 128 + libc::SIGBUS {
        return String::new();
    }
    let path = c"/dev/shm";
    // SAFETY: statvfs into a struct we own, on a NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    let now = if unsafe { libc::statvfs(path.as_ptr(), &mut st) } == 0 {
        let free = st.f_bavail as u64 * st.f_frsize as u64;
        let size = st.f_blocks as u64 * st.f_frsize as u64;
        format!("; it has {} KiB free of {} KiB now", free >> 10, size >> 10)
    } else {
        String::new()
    };
    format!(
        " (SIGBUS: a page of the run's shared memory could not be backed, as when /dev/shm is full{now}: free space there, or run fewer agents)"
    )
}
