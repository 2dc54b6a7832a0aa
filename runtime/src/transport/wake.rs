//! The run's wake-ups: a shared page of futex words beside the run's iceoryx2 services.
//!
//! Ticks and states travel over iceoryx2; only the signals that say "look now" live
//! here, because iceoryx2 events cost one `notify()` per listener and one wake-up of the
//! listener per notify:
//! - **Tick.** The clock publishes a tick, bumps the tick word and wakes every waiting
//!   agent with a single FUTEX_WAKE: one syscall for the whole swarm (what it bought
//!   is measured in bench/results/history.md).
//! - **Gather.** Before a tick goes out, the clock says how many answers it expects
//!   ([`Wakeups::expect`]). Each agent counts itself in after sending
//!   ([`Wakeups::arrived`]); only the last one in wakes the clock. The clock then drains
//!   the step's states in one pass instead of waking once per state. Everything else that
//!   wants the clock to look (a control message, another host's states, an announcement,
//!   a late answer) bumps the gather word ([`Wakeups::wake_gatherer`]).
//!
//! The counter is keyed by the tick, so an answer to an older tick never counts toward a
//! newer one. Every wait has a timeout, so a dead clock or agent is still noticed.
//!
//! The page is `/dev/shm/<run's file prefix>wake`, so the cleanup that removes the
//! run's iceoryx2 files removes it too. The futexes are shared ones (no
//! FUTEX_PRIVATE_FLAG): they wake other processes. Each host of a run
//! has its own page; there an agent host's bridge publishes the ticks and gathers.

use std::ffi::CString;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use super::names::file_prefix_in;
use crate::error::{Error, Result};

/// The page's layout: each word on a cache line of its own, so the agents' counting
/// does not slow the tick word every agent reads.
#[repr(C, align(64))]
struct Line<T>(T);

#[repr(C)]
struct Page {
    tick: Line<AtomicU32>,
    /// (tick & 0xffff_ffff) << 32 | answers counted so far.
    arrivals: Line<AtomicU64>,
    /// Answers the gatherer waits for at the current tick.
    expected: Line<AtomicU32>,
    gather: Line<AtomicU32>,
    /// The clock's loop passes, for the supervisor's watchdog (see
    /// [`Wakeups::clock_beat`]).
    beat: Line<AtomicU64>,
}

/// The mapped page.
pub struct Wakeups {
    page: *const Page,
}

// SAFETY: the pointer is to a shared mapping that lives as long as the struct (it is
// never unmapped while the struct exists) and is only accessed atomically.
unsafe impl Send for Wakeups {}
unsafe impl Sync for Wakeups {}

const PAGE: usize = 4096;
const _: () = assert!(std::mem::size_of::<Page>() <= PAGE);

/// The file name of a host's page, under its file prefix.
pub fn page_name(run: &str, host: u32) -> String {
    format!("{}wake", file_prefix_in(run, host))
}

fn key(tick: u64) -> u64 {
    (tick & 0xffff_ffff) << 32
}

fn futex_wake(word: &AtomicU32, waiters: i32) {
    // SAFETY: FUTEX_WAKE on a word of a shared mapping.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            waiters,
            std::ptr::null::<libc::timespec>(),
        );
    }
}

/// Sleeps until `word` differs from `seen`, a wake-up, a signal, or `timeout`.
fn futex_wait(word: &AtomicU32, seen: u32, timeout: Duration) {
    if word.load(Ordering::SeqCst) != seen {
        return;
    }
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: FUTEX_WAIT on a word of a shared mapping, with a relative timeout; the
    // kernel returns at once if the word is no longer `seen`.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAIT, seen, &ts);
    }
}

impl Wakeups {
    /// Opens host 0's page of the run, creating it (zero) if no process of the run
    /// has yet.
    pub fn open(run: &str) -> Result<Self> {
        Self::open_in(run, 0)
    }

    /// The page of one host of the run.
    pub fn open_in(run: &str, host: u32) -> Result<Self> {
        let name = CString::new(format!("/{}", page_name(run, host)))
            .map_err(|_| Error::Fault("run name with a NUL".into()))?;
        let os = |what: &str| {
            Error::Fault(format!(
                "wake-up page: {what}: {}",
                std::io::Error::last_os_error()
            ))
        };
        // SAFETY: plain syscalls on a name we own; the fd is closed below, the mapping
        // is kept for the life of the struct. A new file is zero: every word starts 0.
        unsafe {
            let fd = libc::shm_open(name.as_ptr(), libc::O_CREAT | libc::O_RDWR, 0o600);
            if fd < 0 {
                return Err(os("shm_open"));
            }
            // A page another user made in advance would let them read and write the
            // run's wake-ups: it is refused, never used.
            let path = format!("/dev/shm/{}", page_name(run, host));
            if let Err(e) = super::owner::check_own_fd(fd, &path) {
                libc::close(fd);
                return Err(e);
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
            Ok(Wakeups {
                page: p as *const Page,
            })
        }
    }

    fn page(&self) -> &Page {
        // SAFETY: see the Send/Sync note: a live shared mapping, accessed atomically.
        unsafe { &*self.page }
    }

    /// The clock: one more pass of its loop ...
    pub fn beat(&self) {
        self.page().beat.0.fetch_add(1, Ordering::Relaxed);
    }

    /// ... or, with [`swarmrt_protocol::supervise::BEAT_FINISHING`], out of its loop
    /// for good (writing its files).
    pub fn set_beat(&self, beat: u64) {
        self.page().beat.0.store(beat, Ordering::Relaxed);
    }

    /// The clock's beat: 0 before its loop starts. A beat that stops moving is a clock
    /// that stopped or hung.
    pub fn clock_beat(&self) -> u64 {
        self.page().beat.0.load(Ordering::Relaxed)
    }

    /// The tick sequence number now; take it before looking for a tick, and wait on it.
    pub fn current(&self) -> u32 {
        self.page().tick.0.load(Ordering::SeqCst)
    }

    /// A tick is out: bump the tick word and wake every waiter, in one syscall.
    pub fn wake_all(&self) {
        self.page().tick.0.fetch_add(1, Ordering::SeqCst);
        futex_wake(&self.page().tick.0, i32::MAX);
    }

    /// Sleeps until the tick word differs from `seen` (a tick came after it was read),
    /// a signal, or `timeout`. Returns at once if it already differs.
    pub fn wait(&self, seen: u32, timeout: Duration) {
        futex_wait(&self.page().tick.0, seen, timeout);
    }

    /// The gatherer, before it publishes `tick`: `answers` agents will count themselves
    /// in; the last of them wakes it.
    pub fn expect(&self, tick: u64, answers: u32) {
        let p = self.page();
        p.expected.0.store(answers, Ordering::SeqCst);
        p.arrivals.0.store(key(tick), Ordering::SeqCst);
    }

    /// An agent has sent its answer to `tick`: counts it in, and wakes the gatherer if
    /// it was the last expected (or if `tick` is not the current one: a late answer the
    /// gatherer should see). Returns whether it woke the gatherer.
    pub fn arrived(&self, tick: u64) -> bool {
        let p = self.page();
        let mut cur = p.arrivals.0.load(Ordering::SeqCst);
        loop {
            if cur & !0xffff_ffff != key(tick) {
                self.wake_gatherer();
                return true;
            }
            match p.arrivals.0.compare_exchange_weak(
                cur,
                cur + 1,
                Ordering::SeqCst,
                Ordering::SeqCst,
            ) {
                Ok(_) => break,
                Err(now) => cur = now,
            }
        }
        let counted = (cur & 0xffff_ffff) as u32 + 1;
        let last = counted == p.expected.0.load(Ordering::SeqCst);
        if last {
            self.wake_gatherer();
        }
        last
    }

    /// Asks the gatherer to look now.
    pub fn wake_gatherer(&self) {
        let word = &self.page().gather.0;
        word.fetch_add(1, Ordering::SeqCst);
        futex_wake(word, i32::MAX);
    }

    /// The gather word now; the gatherer takes it before it drains, and waits on it.
    pub fn gather_seen(&self) -> u32 {
        self.page().gather.0.load(Ordering::SeqCst)
    }

    /// The gatherer sleeps until somebody asked it to look after it read `seen`, a
    /// signal, or `timeout`.
    pub fn wait_gather(&self, seen: u32, timeout: Duration) {
        futex_wait(&self.page().gather.0, seen, timeout);
    }
}

impl Drop for Wakeups {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping; nothing uses the pointer afterwards.
        unsafe {
            libc::munmap(self.page as *mut libc::c_void, PAGE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::file_prefix;
    use std::time::Instant;

    fn remove(run: &str) {
        std::fs::remove_file(format!("/dev/shm/{}", page_name(run, 0))).unwrap();
    }

    #[test]
    fn a_waiter_wakes_on_the_bump_and_times_out_without_it() {
        let run = format!("wake-test-{}", std::process::id());
        let a = Wakeups::open(&run).unwrap();
        let b = Wakeups::open(&run).unwrap();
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
        let path = format!("/dev/shm/{}wake", file_prefix(&run));
        assert!(std::path::Path::new(&path).exists());
        assert!(crate::transport::leftover_files(&run)
            .iter()
            .any(|p| p.ends_with(page_name(&run, 0))));
        remove(&run);
    }

    #[test]
    fn only_the_last_answer_of_the_current_tick_wakes_the_gatherer() {
        let run = format!("wake-count-{}", std::process::id());
        let clock = Wakeups::open(&run).unwrap();
        let agent = Wakeups::open(&run).unwrap();
        clock.expect(7, 3);
        let seen = clock.gather_seen();
        assert!(!agent.arrived(7));
        assert!(!agent.arrived(7));
        assert_eq!(clock.gather_seen(), seen, "woken before the last answer");
        assert!(agent.arrived(7));
        assert_ne!(clock.gather_seen(), seen);
        // A fourth (a rejoining agent) does not wake it again; a late answer to an older
        // tick does.
        let seen = clock.gather_seen();
        assert!(!agent.arrived(7));
        clock.expect(8, 2);
        assert!(agent.arrived(7));
        assert_ne!(clock.gather_seen(), seen);
        // Ticks are told apart by their low 32 bits.
        clock.expect(1 << 32 | 8, 1);
        assert!(agent.arrived(8));
        remove(&run);
    }

    #[test]
    fn the_last_of_many_processes_wakes_a_waiting_gatherer() {
        let run = format!("wake-many-{}", std::process::id());
        let clock = Wakeups::open(&run).unwrap();
        let n = 8;
        clock.expect(3, n);
        let seen = clock.gather_seen();
        let agents: Vec<_> = (0..n)
            .map(|_| {
                let run = run.clone();
                std::thread::spawn(move || Wakeups::open(&run).unwrap().arrived(3))
            })
            .collect();
        let t0 = Instant::now();
        while clock.gather_seen() == seen && t0.elapsed() < Duration::from_secs(5) {
            clock.wait_gather(seen, Duration::from_secs(5));
        }
        let woke: usize = agents.into_iter().map(|a| a.join().unwrap() as usize).sum();
        assert_eq!(woke, 1, "exactly one agent is the last");
        assert!(t0.elapsed() < Duration::from_secs(2));
        remove(&run);
    }
}
