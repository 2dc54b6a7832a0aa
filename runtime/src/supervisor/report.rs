//! What a run that ended reports: its summary, or why the clock died, and pids.json.

use std::path::{Path, PathBuf};

use swarmrt_protocol::Nanos;
use swarmrt_record::{read_summary, recover_summary, write_summary};

use super::{Pids, RunReport, Supervision};
use crate::error::{Error, Result};

/// The report of a run whose clock has exited.
pub(super) fn conclude(
    sup: Supervision<'_>,
    agents_gone: Nanos,
    leftovers: Vec<PathBuf>,
) -> Result<RunReport> {
    let opts = sup.opts;
    let clock_exit = sup.core.clock_exit().map(|(code, _)| code);
    // The clock ended the run early (every agent dead, the disk full, agents that
    // never started) and has said why on stderr; its summary records it too.
    if clock_exit == Some(1) {
        return Err(Error::Reported);
    }
    if let Some(failure) = sup.core.failure() {
        // The clock stopped as told and wrote a summary of a stopped run, or was killed
        // for being stuck and wrote none: either way it must not read as a run that
        // merely ended early.
        if opts.out.join("summary.json").exists() {
            let mut summary = read_summary(&opts.out)?;
            summary.fault = Some(failure.to_string());
            write_summary(&opts.out, &summary)?;
        } else {
            let engine = format!("run {}", opts.mode.name());
            recover_summary(
                &opts.out,
                sup.scenario,
                &engine,
                &opts.controller,
                &failure.to_string(),
            )?;
        }
        return Err(Error::Fault(format!(
            "{failure}; the run files in {} keep every complete step",
            opts.out.display()
        )));
    }
    if let Some((code, died)) = sup.core.clock_exit().filter(|(c, _)| *c != 0 && *c != 130) {
        // The clock died: keep what it wrote, and say so.
        let after_ms = agents_gone.since(died) as f64 / 1e6;
        let mut fault = format!(
            "the clock died (exit {code}) near step {}; every agent had exited {after_ms:.0} ms after it",
            sup.core.last_step()
        );
        fault.push_str(&crate::process::sigbus_note(code));
        if !opts.out.join("summary.json").exists() {
            let engine = format!("run {}", opts.mode.name());
            recover_summary(&opts.out, sup.scenario, &engine, &opts.controller, &fault)?;
        }
        let left = if leftovers.is_empty() {
            ""
        } else {
            " (some iceoryx2 files remain)"
        };
        return Err(Error::Fault(format!(
            "{fault}; the run files in {} keep every complete step{left}",
            opts.out.display()
        )));
    }
    Ok(RunReport {
        summary: read_summary(&opts.out)?,
        pids: sup.pids,
        interrupted: sup.core.interrupted(),
        leftovers,
        clock_exit,
    })
}

/// Writes `pids.json`: every process of the run. Through a new file renamed over the
/// old, so a reader (a test, or whoever injects faults by hand while the run respawns)
/// never sees it half written.
pub(super) fn write_pids(dir: &Path, pids: &Pids) -> Result<()> {
    let text = serde_json::to_string_pretty(pids).map_err(|e| Error::Fault(e.to_string()))?;
    // On a full disk the temporary goes with the error: nothing half-written is left.
    Ok(swarmrt_record::safe::write_whole(
        &dir.join("pids.json"),
        text.as_bytes(),
    )?)
}
