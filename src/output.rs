//! What a run prints at its end: the summary, the latency stage table, the faults and
//! the figures.

macro_rules! w {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        // Writing into a String cannot fail.
        let _ = writeln!($out, $($arg)*);
    }};
}

use std::path::Path;

use anyhow::Result;
use swarmrt_record::{LatencyReport, ProcessReport, Summary};

/// Draws a run directory's figures and says where they are.
pub fn draw(dir: &Path) -> Result<()> {
    let files = swarmrt_figures::report(dir)?;
    println!("  figures       {}", file_names(&files));
    Ok(())
}

/// [`draw`] for a run kept in memory as it was written: the same figures.
pub fn draw_of(dir: &Path, run: &swarmrt_figures::RunData) -> Result<()> {
    let files = swarmrt_figures::report_of(dir, run)?;
    println!("  figures       {}", file_names(&files));
    Ok(())
}

/// The files' names, comma-separated, for the line that says what a command wrote.
pub fn file_names(files: &[std::path::PathBuf]) -> String {
    files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// "1200-1209" for consecutive pids, else a list, shortened to its ends when long.
pub fn pid_range(pids: &[u32]) -> String {
    /// Past this many, a list of pids is shortened to its ends: 500 of them fill a screen.
    const SHOWN: usize = 12;
    let list = |p: &[u32]| p.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    match (pids.first(), pids.last()) {
        (Some(a), Some(b)) if pids.windows(2).all(|w| w[1] == w[0] + 1) => format!("{a}-{b}"),
        _ if pids.len() > SHOWN => format!(
            "{},…,{} ({} pids)",
            list(&pids[..SHOWN / 2]),
            list(&pids[pids.len() - 2..]),
            pids.len()
        ),
        _ => list(pids),
    }
}

/// The stage table printed at the end of a multi-process run.
pub fn print_latency(p: &ProcessReport) {
    print!("{}", latency_text(p));
}

/// [`print_latency`]'s lines.
pub fn latency_text(p: &ProcessReport) -> String {
    let mut out = String::new();
    let l: &LatencyReport = &p.latency;
    w!(
        out,
        "  latency (µs)  {:<12} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "stage",
        "count",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max"
    );
    // In the order of a state's way, not the names' order.
    for stage in swarmrt_record::Stage::ALL {
        let Some(s) = l.stages.get(stage.name()) else {
            continue;
        };
        w!(
            out,
            "                {:<12} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            stage.name(),
            s.count,
            s.p50_us,
            s.p90_us,
            s.p99_us,
            s.p999_us,
            s.max_us
        );
    }
    w!(out,
        "  budget        step p99 uses {:.1}% of the {} ms budget; steps over it: {}; deadline misses (late agent states): {}, stale at the next tick: {}",
        100.0 * l.step_p99_budget_share,
        l.budget_us / 1000.0,
        l.steps_over_budget,
        l.deadline_misses,
        l.stale_samples
    );
    if p.mode == swarmrt_scenario::Mode::Realtime {
        misses_text(&mut out, p);
        standouts_text(&mut out, p);
    }
    let rt = &p.realtime;
    if rt.priority.is_some() || rt.agent_priority.is_some() || rt.affinity.is_some() || rt.mlockall
    {
        let prio = |p: Option<u8>| p.map_or("SCHED_OTHER".into(), |p| format!("SCHED_FIFO {p}"));
        let cpus = |c: &Option<String>| c.clone().unwrap_or_else(|| "any".into());
        w!(
            out,
            "  real time     clock {} on CPUs {}, agents {} on CPUs {}{}",
            prio(rt.priority),
            cpus(&rt.affinity),
            prio(rt.agent_priority),
            cpus(&rt.agent_affinity),
            if rt.mlockall { ", memory locked" } else { "" }
        );
    }
    w!(out,
        "  pace          {:.0} steps/s, {:.2}x real time; start-up {:.2} s (clock start to first tick)",
        p.steps_per_s, p.realtime_factor, p.startup_s
    );
    out
}

/// The auto-analysis of a realtime run's misses: causes, the worst step, the agents
/// that stand out, the machine.
fn misses_text(out: &mut String, p: &ProcessReport) {
    let a = &p.misses;
    let ms = |ns: u64| ns as f64 / 1e6;
    if a.states() > 0 {
        let shares: Vec<String> = a
            .shares()
            .iter()
            .map(|(c, n, share)| format!("{} {:.0}% ({n})", c.name(), 100.0 * share))
            .collect();
        w!(
            out,
            "  misses        {} late states: {}",
            a.states(),
            shares.join(", ")
        );
    }
    let steps: Vec<String> = a
        .steps_by_cause
        .iter()
        .filter(|(_, &n)| n > 0)
        .map(|(c, n)| format!("{} {n}", c.name()))
        .collect();
    if !steps.is_empty() {
        w!(
            out,
            "                steps over budget by the cause of their last state: {}",
            steps.join(", ")
        );
    }
    if let Some(w) = &a.worst {
        let kind = match w.kind {
            swarmrt_record::misses::MissKind::Step => "step",
            swarmrt_record::misses::MissKind::State => "late state",
        };
        let parts = w.parts.map_or(String::new(), |b| {
            format!(
                " (wake {:.2}, compute {:.2}, send {:.2}, collect {:.2} ms)",
                ms(b.wake_ns),
                ms(b.compute_ns),
                ms(b.send_ns),
                ms(b.collect_ns)
            )
        });
        w!(
            out,
            "  worst {kind:<7} step {} {:.2} ms over: agent {}, {}{parts}",
            w.step,
            ms(w.late_ns),
            w.agent,
            w.cause.name()
        );
    }
}

/// The agents that stand out (most misses, highest response p99) and what the machine-stall
/// probe saw.
fn standouts_text(out: &mut String, p: &ProcessReport) {
    let worst = &p.latency.worst_agents;
    if !worst.by_p99.is_empty() {
        let by_misses: Vec<String> = worst
            .by_misses
            .iter()
            .map(|t| format!("{} ({})", t.agent, t.misses))
            .collect();
        let by_p99: Vec<String> = worst
            .by_p99
            .iter()
            .take(3)
            .map(|t| format!("{} {:.2} ms", t.agent, t.response_p99_us / 1e3))
            .collect();
        w!(
            out,
            "  worst agents  by misses: {}; by own response p99: {} (median agent {:.2} ms)",
            if by_misses.is_empty() {
                "none".to_string()
            } else {
                by_misses.join(", ")
            },
            by_p99.join(", "),
            worst.median_response_p99_us / 1e3
        );
    }
    if let Some(probe) = &p.probe {
        w!(
            out,
            "  machine       probe: {} CPUs{}, latest wake-up {:.2} ms, {} wake-ups over 1 ms",
            probe.cpus,
            if probe.fifo {
                " at SCHED_FIFO 99"
            } else {
                " (SCHED_FIFO refused)"
            },
            probe.max_ms,
            probe.over_1ms
        );
    }
}

/// The faults line, when anything happened.
pub fn print_faults(p: &ProcessReport) {
    print!("{}", faults_text(p));
}

/// [`print_faults`]'s lines.
pub fn faults_text(p: &ProcessReport) -> String {
    let mut out = String::new();
    let f = &p.faults;
    if f.frozen + f.slow_steps + f.stalls > 0 {
        let n = |k: u64, one: &str, many: &str| format!("{k} {}", if k == 1 { one } else { many });
        w!(
            out,
            "  timing faults {}, {}, {} detected ({:.2} s waited)",
            n(f.frozen, "freeze", "freezes"),
            n(f.slow_steps, "slow agent-step", "slow agent-steps"),
            n(f.stalls, "stall", "stalls"),
            f.stalled_s
        );
    }
    if f.deaths > 0 {
        w!(out, "  faults        {}", roster_losses(f));
    }
    if let Some(first) = &f.law_error {
        let more = f.law_errors.saturating_sub(1);
        let more = if more > 0 {
            format!(" (and {more} more)")
        } else {
            String::new()
        };
        w!(out, "  law error     {first}{more}");
    }
    if f.rows_lost > 0 {
        w!(out,
            "  rows lost     {}: steps written without an agent of the roster, which had no state for them (docs/model.md, Rows)",
            f.rows_lost
        );
    }
    out
}

/// "3 left the roster: 1 killed on schedule, 2 died (...); 1 respawn, 1 rejoin".
fn roster_losses(f: &swarmrt_record::FaultReport) -> String {
    let ms = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{v:.2} ms"));
    let died = format!(
        "{} died (noticed after p50 {}, max {})",
        f.died,
        ms(f.detection_ms_p50),
        ms(f.detection_ms_max)
    );
    let causes: Vec<String> = [
        (f.kills, "killed on schedule".to_string()),
        (f.died, died),
        (f.partitioned, "cut off by a lost bridge".to_string()),
        (f.dropped, "dropped as stalled".to_string()),
        (f.faulty, "killed for a non-finite state".to_string()),
        (
            f.law_errors,
            "killed for a law error (its traceback is in events.jsonl)".to_string(),
        ),
    ]
    .into_iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| {
        if what.starts_with(char::is_numeric) {
            what
        } else {
            format!("{n} {what}")
        }
    })
    .collect();
    format!(
        "{} left the roster: {}; {} respawns, {} rejoins",
        f.deaths,
        causes.join(", "),
        f.respawns,
        f.rejoins
    )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("n/a".to_string(), |x| format!("{x:.digits$}"))
}

/// The human summary printed at the end of a run.
pub fn print_summary(s: &Summary, dir: &Path, wall: f64) {
    print!("{}", summary_text(s, dir, wall));
}

/// [`print_summary`]'s lines.
pub fn summary_text(s: &Summary, dir: &Path, wall: f64) -> String {
    let mut out = String::new();
    let o = &s.outcome;
    // K steps of dt planned (states 0..=K); an interrupted run says how far it got.
    let steps = match (s.completed, s.last_step) {
        (true, _) => format!("{} steps", s.steps),
        (false, last) => format!("{} of {} steps", last.unwrap_or(0), s.steps),
    };
    w!(
        out,
        "{} ({}, controller {}): {} agents, {steps} of {} s, seed {}{}",
        s.scenario,
        s.engine,
        s.controller,
        s.agents,
        s.dt,
        s.seed,
        match (
            s.completed,
            s.process.as_ref().and_then(|p| p.broke.as_ref())
        ) {
            (true, _) => String::new(),
            (false, Some(b)) => format!(" — STOPPED: break on `{}` at step {}", b.rule, b.step),
            (false, None) => " — INTERRUPTED".to_string(),
        }
    );
    w!(
        out,
        "  alignment     final gamma {}, mean over the last 5 s {}, gamma >= 0.95 {}",
        fmt_opt(o.final_gamma, 4),
        fmt_opt(o.gamma_last5s_mean, 4),
        o.t_gamma95
            .map_or("not reached".to_string(), |t| format!("at t = {t:.2} s")),
    );
    w!(
        out,
        "  path length   S = {:.3} m (flock centroid)",
        o.path_length
    );
    w!(
        out,
        "  distance      min over the run {} m",
        fmt_opt(o.dmin_run, 3)
    );
    w!(out, "  trajectory    sha256 {}", s.trajectory_sha256);
    if let Some(j) = &s.journal {
        w!(out, "  journal       {}", journal_line(j));
    }
    if let Some(m) = &s.margin {
        w!(out, "  delay margin  {}", crate::margin::summary_line(m));
    }
    if let Some(r) = &s.replay {
        let what = if r.what_if.is_empty() {
            "replay".to_string()
        } else {
            format!("what-if {}", r.what_if.join(", "))
        };
        let verdict = match (r.matches, r.what_if.is_empty()) {
            (true, true) => "the run's trajectory, bit for bit",
            (false, true) => "NOT the run's trajectory",
            (true, false) => "the same trajectory as the run",
            (false, false) => "a trajectory other than the run's, under its timing",
        };
        w!(out, "  {what:<13} of {}: {verdict}", r.of);
    }
    if wall > 0.0 {
        w!(out, "  run files     {}  ({wall:.3} s wall)", dir.display());
    } else {
        // Not known: the summary of a run read back, which recorded no wall time.
        w!(out, "  run files     {}", dir.display());
    }
    out
}

/// The journal's size and what its replay check found.
fn journal_line(j: &swarmrt_record::JournalReport) -> String {
    let check = match j.replays {
        Some(true) => "it replays to this trajectory, bit for bit".to_string(),
        Some(false) if j.lost_ticks > 0 => format!(
            "it cannot be replayed: the agents took {} ticks the clock never heard of (a full queue dropped every answer to them; docs/replay.md)",
            j.lost_ticks
        ),
        Some(false) => "it does NOT replay to this trajectory (please report it)".to_string(),
        None => "replay not checked (`swarmrt replay DIR` checks it)".to_string(),
    };
    format!(
        "{} records, {} bytes ({:.1} B/step); {check}",
        j.records, j.bytes, j.bytes_per_step
    )
}

#[cfg(test)]
mod tests {
    use super::{journal_line, pid_range};

    #[test]
    fn the_journal_line_says_why_a_run_cannot_be_replayed() {
        let mut j = swarmrt_record::JournalReport {
            bytes: 840,
            records: 12,
            bytes_per_step: 0.7,
            replays: Some(true),
            lost_ticks: 0,
        };
        assert_eq!(
            journal_line(&j),
            "12 records, 840 bytes (0.7 B/step); it replays to this trajectory, bit for bit"
        );
        j.replays = Some(false);
        assert!(journal_line(&j).ends_with("(please report it)"));
        j.lost_ticks = 3;
        let line = journal_line(&j);
        assert!(
            line.contains("cannot be replayed: the agents took 3 ticks"),
            "{line}"
        );
        j.replays = None;
        assert!(journal_line(&j).ends_with("(`swarmrt replay DIR` checks it)"));
    }

    #[test]
    fn pid_lists_are_ranges_short_lists_or_their_ends() {
        assert_eq!(pid_range(&[7, 8, 9]), "7-9");
        assert_eq!(pid_range(&[7, 9, 12]), "7,9,12");
        let many: Vec<u32> = (0..500).map(|i| 1000 + 2 * i).collect();
        assert_eq!(
            pid_range(&many),
            "1000,1002,1004,1006,1008,1010,…,1996,1998 (500 pids)"
        );
    }
}
