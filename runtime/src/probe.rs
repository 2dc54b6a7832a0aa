//! A cyclictest-like probe of the machine itself, run beside a realtime run: one thread
//! per CPU, pinned to it, at SCHED_FIFO 99, that asks to wake every millisecond and
//! records how late it woke (as `cyclictest -t -a -p 99 -i 1000`).
//!
//! Nothing on the machine outranks it but the kernel and the hypervisor, so a late
//! wake-up of the probe is a stall of its CPU. One thread per CPU, because a hypervisor
//! can stop one vCPU while the other runs: a probe on the other one does not see it,
//! but the agents on the stopped one are late. Each stall goes to the clock as it ends
//! ([`Probe::stalls`]), and a miss inside one longer than its lateness is the machine's.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use crossbeam::channel::{bounded, Receiver, Sender};
pub use swarmrt_protocol::report::ProbeReport;

use crate::rt::{allowed_cpus, CpuList, RtSettings};
use crate::wire::{monotonic_ns, sleep_until_ns};

const INTERVAL_NS: u64 = 1_000_000;
pub const PRIORITY: u8 = 99;
/// A wake-up this late is reported as a stall (below it, a miss is never the machine's:
/// a state's slack is never that small and its lateness still unexplained).
const STALL_NS: u64 = 200_000;

/// A running probe; [`Probe::stop`] ends it.
pub struct Probe {
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<ProbeReport>>,
    stalls: Receiver<(u64, u64)>,
}

impl Probe {
    /// Whether this process may run the probe at SCHED_FIFO 99.
    pub fn allowed() -> bool {
        RtSettings {
            priority: Some(PRIORITY),
            ..RtSettings::default()
        }
        .check("--probe", "--probe")
        .is_ok()
    }

    /// One probe thread on each CPU this process may use (one unpinned thread if the
    /// machine does not say which).
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        // Never blocks a probe thread: a full queue drops stalls (the clock drains it
        // once a loop, far more often than stalls come).
        let (tx, stalls) = bounded(4096);
        let mut cpus: Vec<Option<usize>> = allowed_cpus().into_iter().map(Some).collect();
        if cpus.is_empty() {
            cpus.push(None);
        }
        let handles = cpus
            .into_iter()
            .filter_map(|cpu| {
                let flag = stop.clone();
                let tx = tx.clone();
                std::thread::Builder::new()
                    .name("probe".into())
                    .spawn(move || probe(cpu, &flag, &tx))
                    .ok()
            })
            .collect();
        Probe {
            stop,
            handles,
            stalls,
        }
    }

    /// The stalls that ended since the last call, as (start, end) in ns.
    pub fn stalls(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        self.stalls.try_iter()
    }

    pub fn stop(mut self) -> ProbeReport {
        self.stop.store(true, Ordering::Relaxed);
        merge(
            std::mem::take(&mut self.handles)
                .into_iter()
                .map(|h| h.join().unwrap_or_default())
                .collect(),
        )
    }
}

/// A clock that fails part-way still lets its probe threads go.
impl Drop for Probe {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// The CPUs' probes as one: the latest wake-up of any, the counts summed.
pub fn merge(parts: Vec<ProbeReport>) -> ProbeReport {
    let wakeups: u64 = parts.iter().map(|p| p.wakeups).sum();
    ProbeReport {
        fifo: !parts.is_empty() && parts.iter().all(|p| p.fifo),
        cpus: parts.len(),
        wakeups,
        max_ms: parts.iter().map(|p| p.max_ms).fold(0.0, f64::max),
        mean_us: parts
            .iter()
            .map(|p| p.mean_us * p.wakeups as f64)
            .sum::<f64>()
            / wakeups.max(1) as f64,
        over_1ms: parts.iter().map(|p| p.over_1ms).sum(),
        over_10ms: parts.iter().map(|p| p.over_10ms).sum(),
        max_ms_per_cpu: parts.iter().map(|p| p.max_ms).collect(),
    }
}

/// The probe of one CPU, until `flag` is set.
fn probe(cpu: Option<usize>, flag: &AtomicBool, stalls: &Sender<(u64, u64)>) -> ProbeReport {
    let rt = RtSettings {
        priority: Some(PRIORITY),
        affinity: cpu.map(CpuList::from),
        ..RtSettings::default()
    };
    let mut r = ProbeReport {
        fifo: rt.apply("--probe", "--probe").is_ok(),
        cpus: 1,
        ..ProbeReport::default()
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
        if late > STALL_NS {
            let _ = stalls.try_send((next, now));
        }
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpus_probes_merge_into_the_latest_wake_up_and_summed_counts() {
        let cpu = |max_ms, mean_us, wakeups, over_10ms| ProbeReport {
            fifo: true,
            cpus: 1,
            wakeups,
            max_ms,
            mean_us,
            over_1ms: over_10ms,
            over_10ms,
            max_ms_per_cpu: vec![],
        };
        let m = merge(vec![cpu(2.0, 10.0, 100, 0), cpu(30.0, 40.0, 300, 2)]);
        assert!(m.fifo);
        assert_eq!((m.cpus, m.wakeups, m.over_10ms), (2, 400, 2));
        assert_eq!(m.max_ms, 30.0);
        assert_eq!(m.max_ms_per_cpu, vec![2.0, 30.0]);
        assert!((m.mean_us - 32.5).abs() < 1e-12);
        // A CPU whose probe could not get SCHED_FIFO makes the whole one not FIFO.
        let mut other = cpu(1.0, 1.0, 1, 0);
        other.fifo = false;
        assert!(!merge(vec![cpu(1.0, 1.0, 1, 0), other]).fifo);
        assert!(!merge(vec![]).fifo);
    }

    #[test]
    fn a_probe_wakes_about_every_millisecond_and_stops() {
        let p = Probe::start();
        std::thread::sleep(std::time::Duration::from_millis(50));
        let _ = p.stalls().count();
        let r = p.stop();
        // At least a few wake-ups per CPU in 50 ms, however loaded the machine.
        assert!(r.wakeups >= r.cpus as u64 * 5, "{r:?}");
        assert_eq!(r.max_ms_per_cpu.len(), r.cpus);
    }
}
