//! `compare` and `clean`: the commands that read run directories and the machine's
//! leftovers, not run a swarm.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use swarmrt_runtime::InputError;

use super::out_dir;
use crate::output::file_names;

#[derive(Args)]
pub(super) struct CompareArgs {
    /// Run directories (at least two); the first is the reference.
    #[arg(required = true, num_args = 2.., value_name = "RUN_DIR")]
    pub(super) dirs: Vec<PathBuf>,
    /// Where the figures and compare.csv go (default: runs/compare-<timestamp>); must be
    /// new or empty unless --force.
    #[arg(long)]
    pub(super) out: Option<PathBuf>,
    /// Overwrite this command's files in an existing --out directory, and compare runs
    /// that are not alike (another scenario, size, length, dt, engine or budget) with a
    /// warning instead of refusing them.
    #[arg(long)]
    pub(super) force: bool,
    /// Exit 1 if a run after the first breaks this: `METRIC OP VALUE`, VALUE a number or
    /// a multiple of the first run's (`1.10x`), e.g. 'step.p99 > 1.10x', 'misses > 0'.
    /// Repeatable.
    #[arg(long = "fail-if", value_name = "EXPR", value_parser = crate::compare::gate::parse_threshold)]
    pub(super) fail_if: Vec<crate::compare::gate::Threshold>,
    /// Print the rows (and any broken threshold) as JSON instead of the table.
    #[arg(long)]
    pub(super) json: bool,
}

pub(super) fn compare_cmd(args: CompareArgs) -> Result<ExitCode> {
    // Read every run before creating anything: a bad directory writes nothing.
    let rows = crate::compare::rows(&args.dirs)?;
    for r in &rows[1..] {
        if let Some(why) = crate::compare::gate::unlike(&rows[0], r) {
            if !args.force {
                return Err(InputError::Other(format!(
                    "{why}: compare like runs, or pass --force"
                ))
                .into());
            }
            eprintln!("swarmrt: warning: {why}");
        }
        if let Some(why) = crate::compare::gate::other_machine(&rows[0], r) {
            eprintln!("swarmrt: warning: {why}");
        }
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| swarmrt_record::default_run_dir("compare"));
    out_dir(&out, args.force)?;
    let broken = crate::compare::gate::check(&rows, &args.fail_if);
    if args.json {
        let value = serde_json::json!({
            "rows": rows,
            "fail_if": args.fail_if.iter().map(ToString::to_string).collect::<Vec<_>>(),
            "broken": broken.iter().map(|b| serde_json::json!({"run": b.run, "threshold": b.threshold, "why": b.why})).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print!("{}", crate::compare::table(&rows));
    }
    crate::compare::write_csv(&out.join("compare.csv"), &rows, &args.dirs)?;
    let labels = crate::compare::labels(&args.dirs);
    let mut files = swarmrt_figures::compare_figures(&out, &args.dirs, &labels)?;
    files.push(out.join("compare.csv"));
    if !args.json {
        println!("files in {}: {}", out.display(), file_names(&files));
    }
    for b in &broken {
        eprintln!("swarmrt: {}: fails `{}`: {}", b.run, b.threshold, b.why);
    }
    if broken.is_empty() && !args.fail_if.is_empty() && !args.json {
        let held: Vec<String> = args.fail_if.iter().map(|t| format!("`{t}`")).collect();
        println!("gate passed: no run fails {}", held.join(", "));
    }
    Ok(if broken.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `swarmrt clean`: says what it removed, what it left alone, and what it could not
/// remove (exit 1 then).
pub(super) fn clean_cmd() -> Result<ExitCode> {
    let c = swarmrt_runtime::transport::clean_all()?;
    if c.removed == 0 && c.stuck.is_empty() {
        println!("nothing to remove: no run of yours left files behind");
    } else if !c.runs.is_empty() {
        println!(
            "removed every file of {} runs: {}",
            c.runs.len(),
            c.runs.join(", ")
        );
    }
    if !c.stuck.is_empty() && c.removed > 0 {
        println!("removed {} files; some could not be removed", c.removed);
    }
    if !c.live.is_empty() {
        println!("left alone, still running: {}", c.live.join(", "));
    }
    if let Some(first) = c.stuck.first() {
        anyhow::bail!(
            "cannot remove {} files, {} among them",
            c.stuck.len(),
            first.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
