//! The scale benchmark's markdown: one line per N, and the machine's name.

use super::{Measured, Row};

/// One line of the markdown table.
pub(super) fn markdown_row(row: &Row) -> String {
    let (rt, fifo, fast) = (&row.realtime, &row.realtime_fifo, &row.fast);
    let (base_rt, base_fast) = (&row.baseline_realtime, &row.baseline_fast);
    let stall = |m: &Measured| {
        m.probe
            .as_ref()
            .filter(|p| p.fifo)
            .map_or("-".to_string(), |p| format!("{:.1}", p.max_ms))
    };
    let causes = |m: &Measured| {
        if m.misses_by_cause.is_empty() {
            return "none".to_string();
        }
        let parts: Vec<String> = m
            .misses_by_cause
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        parts.join(", ")
    };
    let over = |m: &Measured| {
        let o = &m.over_budget;
        format!("{} ({} own)", o.steps, o.own())
    };
    let journal = |m: &Measured| {
        let check = match m.replays {
            Some(true) => "replays",
            Some(false) => "DOES NOT replay",
            None => "not replayed",
        };
        format!(
            "{:.1} B/step, {check} in {:.2} s",
            m.journal_bytes_per_step, m.replay_s
        )
    };
    format!(
        "| {} | {:.3} / {:.3} / {:.3} / {:.3} | {:.3} / {:.3} / {:.3} / {:.3} | {} | {} / {} | {} / {} | {} / {} | {} / {} | {:.3} | **{:.2}** | **{:.2}** | {:.0} | {:.0} | {:.0} | **{:.2}** | {:.0} | **{:.2}** | {:.2} | {:.0} | **{:.2}** | {:.2} | {} | {} | {:.2} | {:.1} / {:.1} / {:.1} | {:.2} |",
        row.agents,
        rt.p50, rt.p99, rt.p999, rt.max,
        fifo.p50, fifo.p99, fifo.p999, fifo.max,
        fifo.misses,
        over(rt),
        over(fifo),
        causes(rt),
        causes(fifo),
        journal(rt),
        journal(fifo),
        stall(rt),
        stall(fifo),
        base_rt.step_p50_us / 1000.0,
        rt.p50 / (base_rt.step_p50_us / 1000.0),
        row.realtime_vs_limit,
        fast.steps_per_s,
        base_fast.steps_per_s,
        row.limit_steps_per_s,
        row.fast_vs_limit,
        row.limit_recording_steps_per_s,
        row.fast_vs_limit_recording,
        row.compute_process_vs_engine,
        row.floor_steps_per_s,
        row.fast_vs_floor,
        fast.p50 / (base_fast.step_p50_us / 1000.0),
        rt.misses,
        base_rt.misses,
        rt.cpu_cores,
        rt.rss_mib,
        rt.pss_mib,
        rt.private_mib,
        fast.startup_s,
    )
}

/// This machine's CPU model, from /proc/cpuinfo.
pub(super) fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default()
}
