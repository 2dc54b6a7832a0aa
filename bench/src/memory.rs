//! What a run's processes cost the machine: CPU time, and each agent's memory from
//! /proc/<pid>/smaps_rollup.

use std::path::PathBuf;
use std::time::{Duration, Instant};

/// User + system CPU seconds of this process and its reaped children.
pub fn cpu_seconds() -> f64 {
    let secs = |who| {
        // SAFETY: getrusage into a struct we own.
        let mut r: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(who, &mut r) };
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
        tv(r.ru_utime) + tv(r.ru_stime)
    };
    secs(libc::RUSAGE_SELF) + secs(libc::RUSAGE_CHILDREN)
}

/// (RSS, PSS, private) in KiB of a process.
pub fn memory_kib(pid: u32) -> Option<(u64, u64, u64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| {
        text.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some((
        field("Rss:")?,
        field("Pss:")?,
        field("Private_Clean:")? + field("Private_Dirty:")?,
    ))
}

/// Mean (RSS, PSS, private) per agent in MiB, read from the run's pids.json `after` into
/// the run.
pub fn sample_memory(dir: PathBuf, after: Duration) -> std::thread::JoinHandle<(f64, f64, f64)> {
    std::thread::spawn(move || {
        // Start-up of hundreds of processes takes a while: wait for the run to begin.
        let until = Instant::now() + Duration::from_secs(120);
        while !dir.join("pids.json").is_file() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(after);
        let Ok(text) = std::fs::read_to_string(dir.join("pids.json")) else {
            return (0.0, 0.0, 0.0);
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            return (0.0, 0.0, 0.0);
        };
        let pids: Vec<u32> = v["agents"]
            .as_object()
            .map(|a| {
                a.values()
                    .filter_map(|p| p.as_u64())
                    .map(|p| p as u32)
                    .collect()
            })
            .unwrap_or_default();
        let m: Vec<(u64, u64, u64)> = pids.iter().filter_map(|p| memory_kib(*p)).collect();
        if m.is_empty() {
            return (0.0, 0.0, 0.0);
        }
        let mean = |kib: u64| kib as f64 / m.len() as f64 / 1024.0;
        (
            mean(m.iter().map(|x| x.0).sum()),
            mean(m.iter().map(|x| x.1).sum()),
            mean(m.iter().map(|x| x.2).sum()),
        )
    })
}
