//! A cyclictest-like probe of the machine itself, run beside a realtime run: a thread at
//! SCHED_FIFO 99 that asks to wake every millisecond and records how late it woke.
//!
//! Nothing on this machine outranks it but the kernel and the hypervisor, so a late
//! wake-up of the probe is a stall of the whole machine. In the same run as the
//! runtime's misses it tells a step the runtime lost from a step the machine lost.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use swarmrt_runtime::rt::RtSettings;
use swarmrt_runtime::wire::{monotonic_ns, sleep_until_ns};

const INTERVAL_NS: u64 = 1_000_000;
const PRIORITY: u8 = 99;

/// What the probe saw.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ProbeResult {
    /// Whether it ran at SCHED_FIFO 99 (false: the machine refused; then it measured
    /// at the default policy, which says far less).
    pub fifo: bool,
    pub wakeups: u64,
    /// The latest wake-up (ms).
    pub max_ms: f64,
    pub mean_us: f64,
    /// Wake-ups later than 1 ms and than 10 ms.
    pub over_1ms: u64,
    pub over_10ms: u64,
}

/// A running probe; [`Probe::stop`] ends it.
pub struct Probe {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<ProbeResult>,
}

impl Probe {
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let rt = RtSettings {
                priority: Some(PRIORITY),
                ..RtSettings::default()
            };
            let mut r = ProbeResult {
                fifo: rt.apply("probe", "probe").is_ok(),
                ..ProbeResult::default()
            };
            let (mut max, mut sum) = (0u64, 0u64);
            let mut next = monotonic_ns() + INTERVAL_NS;
            while !flag.load(Ordering::Relaxed) {
                sleep_until_ns(next);
                let now = monotonic_ns();
                let late = now.saturating_sub(next);
                max = max.max(late);
                sum += late;
                r.wakeups += 1;
                r.over_1ms += u64::from(late > 1_000_000);
                r.over_10ms += u64::from(late > 10_000_000);
                // As cyclictest: the wake-ups a stall swallowed are skipped, not counted
                // late one after another.
                next += INTERVAL_NS;
                while next <= now {
                    next += INTERVAL_NS;
                }
            }
            r.max_ms = max as f64 / 1e6;
            r.mean_us = sum as f64 / r.wakeups.max(1) as f64 / 1e3;
            r
        });
        Probe { stop, handle }
    }

    pub fn stop(self) -> ProbeResult {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap_or_default()
    }
}
