//! One swarm over 2 hosts against 1, in one run: the same N agents, the same scenario,
//! once on one host and once split over 2 hosts of this machine joined by
//! their bridges over Zenoh (loopback TCP). What the split costs is the ratio.

use std::path::Path;

use anyhow::{Context, Result};
use swarmrt_runtime::supervisor::{Hosts, RunOptions};
use swarmrt_scenario::{Mode, Scenario};

/// One run's figures.
#[derive(Debug, Default, Clone, serde::Serialize)]
struct Measured {
    step_p50_ms: f64,
    step_p99_ms: f64,
    step_p999_ms: f64,
    step_max_ms: f64,
    misses: u64,
    steps_per_s: f64,
    /// The network stages (2 hosts only), p50 and p99 in µs.
    network_tick_p50_us: f64,
    network_tick_p99_us: f64,
    network_state_p50_us: f64,
    network_state_p99_us: f64,
}

#[derive(Debug, serde::Serialize)]
struct Row {
    agents: usize,
    hosts: usize,
    realtime: Measured,
    fast: Measured,
}

fn measure(n: usize, hosts: usize, mode: Mode, duration: f64, work: &Path) -> Result<Measured> {
    let mut s = Scenario::builtin("perturbed-fda").context("built-in")?;
    s.agents = n;
    s.duration = duration;
    s.name = "hosts".into();
    s.validate()?;
    let out = work.join(format!("{n}-{hosts}-{}", mode.name()));
    let mut opts = RunOptions::new(mode, &out, &std::env::current_exe()?);
    opts.run = Some(format!(
        "hosts-{n}-{hosts}-{}-{}",
        mode.name(),
        std::process::id()
    ));
    opts.hosts = if hosts > 1 {
        Hosts::Local { k: hosts }
    } else {
        Hosts::One
    };
    let (_, p) = crate::run_clean(&s, &opts)?;
    let stage = |name: &str| p.latency.stages.get(name).cloned().unwrap_or_default();
    let (step, tick, state) = (stage("step"), stage("network_tick"), stage("network_state"));
    let _ = std::fs::remove_dir_all(&out);
    Ok(Measured {
        step_p50_ms: step.p50_us / 1e3,
        step_p99_ms: step.p99_us / 1e3,
        step_p999_ms: step.p999_us / 1e3,
        step_max_ms: step.max_us / 1e3,
        misses: p.latency.deadline_misses,
        steps_per_s: p.steps_per_s,
        network_tick_p50_us: tick.p50_us,
        network_tick_p99_us: tick.p99_us,
        network_state_p50_us: state.p50_us,
        network_state_p99_us: state.p99_us,
    })
}

/// Runs every N on 1 and on 2 hosts, realtime for `duration` s and fast for
/// `fast_duration` sim s; writes `out` (markdown) and `hosts.json` beside it.
pub fn hosts(agents: &[usize], duration: f64, fast_duration: f64, out: &Path) -> Result<String> {
    let work = std::env::temp_dir().join(format!("swarmrt-hosts-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let mut rows = Vec::new();
    for &n in agents {
        for hosts in [1, 2] {
            eprintln!("N = {n}, {hosts} host(s) ...");
            let realtime = measure(n, hosts, Mode::Realtime, duration, &work)?;
            let fast = measure(n, hosts, Mode::Fast, fast_duration, &work)?;
            rows.push(Row {
                agents: n,
                hosts,
                realtime,
                fast,
            });
        }
    }
    let mut md = format!(
        "Measured {} on this machine (2 vCPU), perturbed-fda, one run of \
         `cargo run --release -p swarmrt-bench -- hosts` (realtime {duration} s, fast \
         {fast_duration} s of sim time per cell). 2 hosts: two sets of iceoryx2 files on this \
         machine joined only by their bridges over Zenoh (loopback TCP).\n\n\
         | N | hosts | realtime step p50 / p99 / p99.9 / max (ms) | misses | network tick p50 / p99 (µs) | network state p50 / p99 (µs) | fast steps/s | fast vs 1 host |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        crate::today()
    );
    for r in &rows {
        let one = rows
            .iter()
            .find(|o| o.agents == r.agents && o.hosts == 1)
            .map_or(f64::NAN, |o| o.fast.steps_per_s);
        let rt = &r.realtime;
        let net = |p50: f64, p99: f64| {
            if r.hosts > 1 {
                format!("{p50:.0} / {p99:.0}")
            } else {
                "-".into()
            }
        };
        md.push_str(&format!(
            "| {} | {} | {:.2} / {:.2} / {:.2} / {:.2} | {} | {} | {} | {:.0} | {:.2} |\n",
            r.agents,
            r.hosts,
            rt.step_p50_ms,
            rt.step_p99_ms,
            rt.step_p999_ms,
            rt.step_max_ms,
            rt.misses,
            net(rt.network_tick_p50_us, rt.network_tick_p99_us),
            net(rt.network_state_p50_us, rt.network_state_p99_us),
            r.fast.steps_per_s,
            r.fast.steps_per_s / one,
        ));
    }
    let _ = std::fs::remove_dir_all(&work);
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(out, &md)?;
    std::fs::write(
        out.with_file_name("hosts.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    Ok(md)
}
