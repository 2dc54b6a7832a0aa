//! The zygote's fork, as CPython must be told of one: what `os.fork()` does around
//! `fork(2)` (its locks taken before, its state made whole again on each side after).

use pyo3::prelude::*;

/// Forks this process with the interpreter's consent; the child's pid, or 0 in it.
pub fn fork() -> std::io::Result<libc::pid_t> {
    Python::attach(|_py| {
        // SAFETY: called with the GIL held, from the one thread the zygote has, as
        // CPython's own `os.fork()` calls them.
        unsafe {
            pyo3::ffi::PyOS_BeforeFork();
            let pid = libc::fork();
            if pid == 0 {
                pyo3::ffi::PyOS_AfterFork_Child();
            } else {
                pyo3::ffi::PyOS_AfterFork_Parent();
            }
            if pid < 0 {
                Err(std::io::Error::last_os_error())
            } else {
                Ok(pid)
            }
        }
    })
}

/// Before the zygote's first fork: everything imported so far is moved out of the
/// garbage collector's sight (`gc.freeze()`), so that no collection in an agent writes
/// to the pages it shares with the zygote and the other agents.
pub fn freeze() {
    Python::attach(|py| {
        if let Ok(gc) = py.import("gc") {
            let _ = gc.call_method0(pyo3::intern!(py, "freeze"));
        }
    });
}
