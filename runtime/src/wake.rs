//! The tick wake-up: one futex word in a shared page beside the run's iceoryx2 services.
//!
//! The clock publishes a tick on iceoryx2, then bumps the word and wakes every waiting
//! agent with a single FUTEX_WAKE, where an iceoryx2 event costs one `notify()` per
//! listener. The tick itself still travels over iceoryx2; only the wake-up changed.
//! What it bought (the README's A/B): the bare pattern's fast pace +20 to +70 %, the
//! runtime's median step -15 to -20 % at N = 200 and 500, but a longer tail at N = 500,
//! where all agents now wake at once.
//!
//! The page is `/dev/shm/iox2_swarmrt_<run>.tick_wake`, under the run's file prefix, so
//! the cleanup that removes the run's iceoryx2 files removes it too. The futex is a
//! shared one (no FUTEX_PRIVATE_FLAG): it wakes other processes.

use std::ffi::CString;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::error::{Error, Result};
use crate::transport::file_prefix_in;

/// The mapped word.
pub struct TickWake {
    word: *const AtomicU32,
}

// SAFETY: the pointer is to a shared mapping that lives as long as the struct (it is
// never unmapped while the struct exists) and is only accessed atomically.
unsafe impl Send for TickWake {}
unsafe impl Sync for TickWake {}

const PAGE: usize = 4096;

impl TickWake {
    /// Opens the run's word, creating it (zero) if no process of the run has yet.
    pub fn open(run: &str) -> Result<Self> {
        Self::open_in(run, 0)
    }

    /// The word of one domain of the run.
    pub fn open_in(run: &str, domain: u32) -> Result<Self> {
        let name = CString::new(format!("/{}tick_wake", file_prefix_in(run, domain)))
            .map_err(|_| Error::Fault("run name with a NUL".into()))?;
        let os = |what: &str| {
            Error::Fault(format!(
                "tick wake-up page: {what}: {}",
                std::io::Error::last_os_error()
            ))
        };
        // SAFETY: plain syscalls on a name we own; the fd is closed below, the mapping
        // is kept for the life of the struct.
        unsafe {
            let fd = libc::shm_open(name.as_ptr(), libc::O_CREAT | libc::O_RDWR, 0o600);
            if fd < 0 {
                return Err(os("shm_open"));
            }
            // Growing an already-grown file to the same size changes nothing.
            if libc::ftruncate(fd, PAGE as libc::off_t) != 0 {
                libc::close(fd);
                return Err(os("ftruncate"));
            }
            let p = libc::mmap(
                std::ptr::null_mut(),
                PAGE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            );
            libc::close(fd);
            if p == libc::MAP_FAILED {
                return Err(os("mmap"));
            }
            Ok(TickWake {
                word: p as *const AtomicU32,
            })
        }
    }

    fn word(&self) -> &AtomicU32 {
        // SAFETY: see the Send/Sync note: a live shared mapping, accessed atomically.
        unsafe { &*self.word }
    }

    /// The tick sequence number now; take it before looking for a tick, and wait on it.
    pub fn current(&self) -> u32 {
        self.word().load(Ordering::SeqCst)
    }

    /// A tick is out: bump the word and wake every waiter, in one syscall.
    pub fn wake_all(&self) {
        self.word().fetch_add(1, Ordering::SeqCst);
        // SAFETY: FUTEX_WAKE on a word of a shared mapping.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.word,
                libc::FUTEX_WAKE,
                i32::MAX,
                std::ptr::null::<libc::timespec>(),
            );
        }
    }

    /// Sleeps until the word differs from `seen` (a tick came after it was read), a
    /// signal, or `timeout`. Returns at once if it already differs.
    pub fn wait(&self, seen: u32, timeout: Duration) {
        if self.current() != seen {
            return;
        }
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: FUTEX_WAIT on a word of a shared mapping, with a relative timeout;
        // the kernel returns at once if the word is no longer `seen`.
        unsafe {
            libc::syscall(libc::SYS_futex, self.word, libc::FUTEX_WAIT, seen, &ts);
        }
    }
}

impl Drop for TickWake {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping; nothing uses the pointer afterwards.
        unsafe {
            libc::munmap(self.word as *mut libc::c_void, PAGE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::file_prefix;
    use std::time::Instant;

    #[test]
    fn a_waiter_wakes_on_the_bump_and_times_out_without_it() {
        let run = format!("wake-test-{}", std::process::id());
        let a = TickWake::open(&run).unwrap();
        let b = TickWake::open(&run).unwrap();
        let seen = b.current();
        let t0 = Instant::now();
        b.wait(seen, Duration::from_millis(30));
        assert!(
            t0.elapsed() >= Duration::from_millis(25),
            "timed out, not woken"
        );
        let waiter = std::thread::spawn(move || {
            let t0 = Instant::now();
            b.wait(seen, Duration::from_secs(5));
            (t0.elapsed(), b.current())
        });
        std::thread::sleep(Duration::from_millis(50));
        a.wake_all();
        let (waited, now) = waiter.join().unwrap();
        assert!(waited < Duration::from_secs(2), "{waited:?}");
        assert_eq!(now, seen.wrapping_add(1));
        let path = format!("/dev/shm/{}tick_wake", file_prefix(&run));
        assert!(std::path::Path::new(&path).exists());
        assert!(crate::transport::leftover_files(&run)
            .iter()
            .any(|p| p.ends_with(format!("{}tick_wake", file_prefix(&run)))));
        std::fs::remove_file(path).unwrap();
    }
}
