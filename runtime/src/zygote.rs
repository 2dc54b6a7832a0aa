//! Agents forked from one process that is ready, instead of each starting the binary.
//!
//! An agent whose law runs in an interpreter would pay for that interpreter's start-up
//! (and its imports) once per process, and hold a private copy of all of it. A zygote,
//! as Android's and Python's forkserver are, starts once, makes itself ready (the
//! binary's `main` did that before it got here: the interpreter up, the law and its
//! imports loaded), and then forks one agent per request; the agents share its pages
//! copy-on-write.
//!
//! Each agent is forked twice (the zygote forks a go-between that forks the agent and
//! exits), so that the agent is orphaned at once and adopted by the supervisor, which
//! marks itself a child subreaper first ([`adopt_orphans`]): the supervisor reaps it,
//! signals it and sees its exit code as it does a process it started itself.
//!
//! The zygote speaks one line of JSON per request on its stdin ([`Request`]) and
//! answers one line on its stdout: the agent's pid, or `error: …`.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{ChildStdin, ChildStdout, Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::launch::{Launch, ZygoteLaunch, LAUNCH_VAR};
use crate::process::TOKEN_VAR;

/// Forks this process as its runtime needs (an embedded interpreter must be told of a
/// fork): the child's pid to the parent, 0 to the child.
pub type Fork = fn() -> std::io::Result<libc::pid_t>;

/// One request: start the process `launch`, with the run's secret.
#[derive(Debug, Serialize, Deserialize)]
struct Request {
    launch: Launch,
    token: Option<u64>,
    /// The iceoryx2 root of the run (see [`crate::transport::IPC_DIR_VAR`]).
    ipc_dir: Option<String>,
}

/// The supervisor's end of a zygote.
pub struct Zygote {
    pid: u32,
    /// Closed on drop: the zygote ends at the end of its input.
    requests: Option<ChildStdin>,
    replies: BufReader<ChildStdout>,
}

/// Makes this process the reaper of its orphaned descendants: the agents a zygote forks
/// become its children (Linux's `PR_SET_CHILD_SUBREAPER`).
pub fn adopt_orphans() -> Result<()> {
    // SAFETY: plain prctl on this process.
    if unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(Error::Fault(format!(
            "cannot adopt the agents a zygote forks: {e}"
        )));
    }
    Ok(())
}

impl Zygote {
    /// Starts `<exe> launched zygote <run>`: the binary makes itself ready, then serves.
    pub fn start(exe: &Path, run: &str) -> Result<Zygote> {
        let launch = Launch::Zygote(ZygoteLaunch {
            run: run.to_string(),
        });
        let mut cmd = Command::new(exe);
        cmd.env(LAUNCH_VAR, launch.to_json())
            .env_remove(TOKEN_VAR)
            .args(["launched", &launch.label(), run])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .process_group(0);
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || die_with(parent));
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| Error::Fault(format!("cannot start {}: {e}", exe.display())))?;
        let (Some(requests), Some(replies)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(Error::Fault("the zygote's pipes were not made".into()));
        };
        // The reaper thread collects it; never wait() on the Child.
        Ok(Zygote {
            pid: child.id(),
            requests: Some(requests),
            replies: BufReader::new(replies),
        })
    }

    pub fn pid(&self) -> u32 {
        self.pid
    }

    /// Forks the process `launch` with the run's secret `token`; its pid. It is this
    /// process's child once its go-between has exited (see [`adopt_orphans`]).
    pub fn spawn(&mut self, launch: &Launch, token: Option<u64>) -> Result<u32> {
        let request = Request {
            launch: launch.clone(),
            token,
            ipc_dir: crate::transport::ipc_root()
                .ok()
                .map(|p| p.display().to_string()),
        };
        let gone = |e: std::io::Error| {
            Error::Fault(format!(
                "the zygote (pid {}) that forks the agents is gone: {e}",
                self.pid
            ))
        };
        let line = serde_json::to_string(&request).unwrap_or_default();
        let Some(requests) = self.requests.as_mut() else {
            return Err(gone(std::io::ErrorKind::BrokenPipe.into()));
        };
        writeln!(requests, "{line}").map_err(gone)?;
        requests.flush().map_err(gone)?;
        if self.replies.buffer().is_empty() && !readable(&self.replies, ANSWER_WITHIN) {
            return Err(Error::Fault(format!(
                "the zygote (pid {}) did not answer within {} s: it is stuck, or too busy to fork {}",
                self.pid,
                ANSWER_WITHIN.as_secs(),
                launch.label()
            )));
        }
        let mut reply = String::new();
        let read = self.replies.read_line(&mut reply).map_err(gone)?;
        if read == 0 {
            return Err(gone(std::io::ErrorKind::UnexpectedEof.into()));
        }
        let reply = reply.trim();
        reply.parse::<u32>().map_err(|_| {
            let why = reply.strip_prefix("error: ").unwrap_or(reply);
            Error::Fault(format!(
                "the zygote could not start {}: {why}",
                launch.label()
            ))
        })
    }
}

/// How long the zygote may take to answer one request: a fork takes milliseconds, so a
/// zygote this late is stuck, and the run must not wait on it for ever.
const ANSWER_WITHIN: std::time::Duration = std::time::Duration::from_secs(10);

/// Whether `pipe` has something to read (or is closed) within `within`.
fn readable(pipe: &BufReader<ChildStdout>, within: std::time::Duration) -> bool {
    use std::os::fd::AsRawFd;
    let mut fds = libc::pollfd {
        fd: pipe.get_ref().as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = libc::c_int::try_from(within.as_millis()).unwrap_or(libc::c_int::MAX);
    loop {
        // SAFETY: one pollfd we own, for our own pipe.
        match unsafe { libc::poll(&mut fds, 1, ms) } {
            -1 if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) => continue,
            n => return n > 0,
        }
    }
}

impl Drop for Zygote {
    /// Ends the zygote (its input closes) and reaps it, unless the reaper thread did.
    fn drop(&mut self) {
        drop(self.requests.take());
        let mut status = 0;
        // SAFETY: waits for our own child; ECHILD if the reaper took it first.
        unsafe { libc::waitpid(self.pid as libc::pid_t, &mut status, 0) };
    }
}

/// A fork of a process with nothing to tell of it (a Rust law).
pub fn plain_fork() -> std::io::Result<libc::pid_t> {
    // SAFETY: the zygote forks with one thread (see [`serve`]).
    match unsafe { libc::fork() } {
        -1 => Err(std::io::Error::last_os_error()),
        pid => Ok(pid),
    }
}

/// The zygote's loop: one forked process per request on stdin, until stdin closes.
/// `become_child` runs in each forked process, its environment set as a spawned
/// process's is; its return is the process's exit code.
pub fn serve(fork: Fork, become_child: &mut dyn FnMut() -> i32) -> Result<()> {
    // SAFETY: getppid cannot fail. The supervisor that started this zygote.
    let supervisor = unsafe { libc::getppid() };
    let stdin = std::io::stdin();
    for line in stdin.lock().lines() {
        let Ok(line) = line else { break };
        let request: Request = serde_json::from_str(&line)
            .map_err(|e| Error::Fault(format!("a zygote request of another build: {e}")))?;
        let threads = threads();
        if threads > 1 {
            // A fork copies only the forking thread: a lock another thread held stays
            // held for ever in the child.
            reply(&format!(
                "error: the zygote has {threads} threads, and forks only with one"
            ));
            continue;
        }
        match fork() {
            Ok(0) => go_between(fork, &request, supervisor, become_child),
            Ok(mid) => {
                let mut status = 0;
                // SAFETY: reaps our own child, the go-between, which exits at once.
                unsafe { libc::waitpid(mid, &mut status, 0) };
            }
            Err(e) => reply(&format!("error: fork: {e}")),
        }
    }
    Ok(())
}

/// In the go-between: forks the process, tells the supervisor its pid, and exits so
/// that it is orphaned (and adopted). Never returns.
fn go_between(
    fork: Fork,
    request: &Request,
    supervisor: libc::pid_t,
    become_child: &mut dyn FnMut() -> i32,
) -> ! {
    match fork() {
        Ok(0) => {
            let code = match adopted(request, supervisor) {
                Ok(()) => become_child(),
                Err(e) => {
                    eprintln!("swarmrt: {}: {e}", request.launch.label());
                    1
                }
            };
            std::process::exit(code)
        }
        Ok(pid) => reply(&pid.to_string()),
        Err(e) => reply(&format!("error: fork: {e}")),
    }
    // SAFETY: ends the go-between at once, running nothing of the zygote's.
    unsafe { libc::_exit(0) }
}

/// How long a forked agent waits for the supervisor (a child subreaper) to adopt it
/// once its go-between has exited.
const ADOPT_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

/// In the forked process: waits to be the supervisor's child, then becomes what a
/// spawned process is (own process group, SIGTERM when the supervisor dies, no stdin
/// or stdout, the launch and the secret in its environment).
fn adopted(request: &Request, supervisor: libc::pid_t) -> std::io::Result<()> {
    // SAFETY: plain syscalls on this process.
    unsafe {
        libc::setpgid(0, 0);
        let started = std::time::Instant::now();
        while libc::getppid() != supervisor {
            if started.elapsed() > ADOPT_WAIT {
                return Err(std::io::Error::other(
                    "its supervisor did not adopt it (is it a child subreaper?)",
                ));
            }
            std::thread::sleep(std::time::Duration::from_micros(50));
        }
        die_with(supervisor)?;
        let null = libc::open(c"/dev/null".as_ptr(), libc::O_RDWR);
        if null >= 0 {
            libc::dup2(null, 0);
            libc::dup2(null, 1);
            libc::close(null);
        }
        let name = request.launch.label();
        let mut comm = [0u8; 16];
        for (c, b) in comm.iter_mut().zip(name.bytes().take(15)) {
            *c = b;
        }
        libc::prctl(libc::PR_SET_NAME, comm.as_ptr());
    }
    // One thread, before anything of the child's starts: setting the environment is safe.
    std::env::set_var(LAUNCH_VAR, request.launch.to_json());
    match request.token {
        Some(t) => std::env::set_var(TOKEN_VAR, t.to_string()),
        None => std::env::remove_var(TOKEN_VAR),
    }
    if let Some(dir) = &request.ipc_dir {
        std::env::set_var(crate::transport::IPC_DIR_VAR, dir);
    }
    Ok(())
}

/// SIGTERM to this process when `parent` dies, as every process of a run gets; exits
/// if `parent` is already gone.
fn die_with(parent: libc::pid_t) -> std::io::Result<()> {
    // SAFETY: plain prctl and getppid, async-signal-safe.
    unsafe {
        if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::getppid() != parent {
            libc::_exit(1);
        }
    }
    Ok(())
}

/// One line to the supervisor.
fn reply(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// This process's threads.
fn threads() -> usize {
    std::fs::read_dir("/proc/self/task").map_or(1, |d| d.count())
}
