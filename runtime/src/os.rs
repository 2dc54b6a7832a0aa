//! What the runtime asks of the operating system beside processes and IPC: random
//! bits, and resource limits. Kept apart so that the transport and the process code,
//! which both need them, do not import each other.

use crate::wire::monotonic_ns;

/// 64 random bits, never 0 (0 means "none" to the run secret and the file names).
pub fn random_nonzero() -> u64 {
    let mut buf = [0u8; 8];
    // SAFETY: getrandom fills the buffer we own; a short read leaves zeros, handled below.
    let n = unsafe { libc::getrandom(buf.as_mut_ptr().cast(), buf.len(), 0) };
    let t = u64::from_le_bytes(buf);
    if n == 8 && t != 0 {
        t
    } else {
        // No entropy source: a weaker secret from the clock and pid, still unguessable
        // to a process that was not started with it.
        monotonic_ns() ^ ((std::process::id() as u64) << 32) | 1
    }
}

/// Raises the soft limit of `resource` to its hard limit; returns the soft limit now.
/// Children inherit it.
pub fn raise_to_hard(resource: libc::__rlimit_resource_t) -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: get/setrlimit on a struct we own.
    unsafe {
        if libc::getrlimit(resource, &mut lim) == 0 && lim.rlim_cur < lim.rlim_max {
            let want = libc::rlimit {
                rlim_cur: lim.rlim_max,
                rlim_max: lim.rlim_max,
            };
            if libc::setrlimit(resource, &want) == 0 {
                lim = want;
            }
        }
    }
    lim.rlim_cur
}

/// Open files the clock of a run of `agents` agents needs: about five per agent (ports
/// and event sockets), plus the run files and a margin.
pub fn files_needed(agents: usize) -> u64 {
    6 * agents as u64 + 64
}

/// Raises this process's open-file limit to its hard limit. The clock holds about five
/// descriptors per agent, so N = 200 already exceeds the usual soft limit of 1024.
/// Children inherit it. Returns the new soft limit.
pub fn raise_fd_limit() -> u64 {
    raise_to_hard(libc::RLIMIT_NOFILE)
}
