//! A cyclictest-like probe of the machine itself, run beside a realtime run: one thread
//! per CPU, pinned to it, at SCHED_FIFO 99, that asks to wake every millisecond and
//! records how late it woke (as `cyclictest -t -a -p 99 -i 1000`).
//!
//! Nothing on this machine outranks it but the kernel and the hypervisor, so a late
//! wake-up of the probe is a stall of its CPU. One thread per CPU, because a hypervisor
//! can stop one vCPU while the other runs: a probe on the other one does not see it,
//! but the agents on the stopped one are late. In the same run as the runtime's misses
//! it tells a step the runtime lost from a step the machine lost.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use swarmrt_runtime::rt::{CpuList, RtSettings};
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
    /// The latest wake-up of each CPU's probe (ms), CPU 0 first.
    pub max_ms_per_cpu: Vec<f64>,
}

impl ProbeResult {
    /// The CPUs' probes as one: the latest wake-up of any, the counts summed.
    fn merge(parts: Vec<ProbeResult>) -> Self {
        let wakeups: u64 = parts.iter().map(|p| p.wakeups).sum();
        ProbeResult {
            fifo: !parts.is_empty() && parts.iter().all(|p| p.fifo),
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
}

/// A running probe; [`Probe::stop`] ends it.
pub struct Probe {
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<ProbeResult>>,
}

impl Probe {
    /// One probe thread on each CPU this process may use (one unpinned thread if
    /// the machine does not say which).
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let mut cpus: Vec<Option<usize>> = swarmrt_runtime::rt::allowed_cpus()
            .into_iter()
            .map(Some)
            .collect();
        if cpus.is_empty() {
            cpus.push(None);
        }
        let handles = cpus
            .into_iter()
            .map(|cpu| {
                let flag = stop.clone();
                std::thread::spawn(move || probe(cpu, &flag))
            })
            .collect();
        Probe { stop, handles }
    }

    pub fn stop(self) -> ProbeResult {
        self.stop.store(true, Ordering::Relaxed);
        ProbeResult::merge(
            self.handles
                .into_iter()
                .map(|h| h.join().unwrap_or_default())
                .collect(),
        )
    }
}

/// The probe of one CPU, until `flag` is set.
fn probe(cpu: Option<usize>, flag: &AtomicBool) -> ProbeResult {
    let rt = RtSettings {
        priority: Some(PRIORITY),
        affinity: cpu.map(CpuList::from),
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpus_probes_merge_into_the_latest_wake_up_and_summed_counts() {
        let cpu = |max_ms, mean_us, wakeups, over_10ms| ProbeResult {
            fifo: true,
            wakeups,
            max_ms,
            mean_us,
            over_1ms: over_10ms,
            over_10ms,
            max_ms_per_cpu: vec![],
        };
        let m = ProbeResult::merge(vec![cpu(2.0, 10.0, 100, 0), cpu(30.0, 40.0, 300, 2)]);
        assert!(m.fifo);
        assert_eq!((m.wakeups, m.over_10ms), (400, 2));
        assert_eq!(m.max_ms, 30.0);
        assert_eq!(m.max_ms_per_cpu, vec![2.0, 30.0]);
        assert!((m.mean_us - 32.5).abs() < 1e-12);
        // A CPU whose probe could not get SCHED_FIFO makes the whole one not FIFO.
        let mut other = cpu(1.0, 1.0, 1, 0);
        other.fifo = false;
        assert!(!ProbeResult::merge(vec![cpu(1.0, 1.0, 1, 0), other]).fifo);
        assert!(!ProbeResult::merge(vec![]).fifo);
    }
}
