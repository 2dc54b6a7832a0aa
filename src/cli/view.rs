//! `view` and `export`: a run directory as a page to watch, or as an MCAP file for the
//! field's viewers.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use crate::output::{faults_text, latency_text, summary_text};

#[derive(Args)]
pub(super) struct ViewArgs {
    /// The run directory.
    pub(super) dir: PathBuf,
    /// Open the page in a browser (`xdg-open`, or $BROWSER) once it is written.
    #[arg(long)]
    pub(super) open: bool,
}

#[derive(Args)]
pub(super) struct ExportArgs {
    /// The run directory.
    pub(super) dir: PathBuf,
    /// Write run.mcap: positions and velocities per step (foxglove.PointCloud), the
    /// metrics and latency as plottable channels, the events as log messages.
    #[arg(long, required = true)]
    pub(super) mcap: bool,
    /// Where to write it (default: RUN_DIR/run.mcap); an existing file is refused
    /// unless --force.
    #[arg(long)]
    pub(super) out: Option<PathBuf>,
    /// Overwrite an existing file.
    #[arg(long)]
    pub(super) force: bool,
}

/// The summary `swarmrt` printed for the run in `dir`, for its page.
pub(crate) fn summary_lines(dir: &Path) -> String {
    let Ok(s) = swarmrt_record::read_summary(dir) else {
        return String::new();
    };
    let wall = s.process.as_ref().map_or(0.0, |p| p.wall_s);
    let mut out = summary_text(&s, dir, wall);
    if let Some(p) = &s.process {
        out.push_str(&latency_text(p));
        out.push_str(&faults_text(p));
    }
    out
}

/// Writes `dir`'s page and says where.
pub(crate) fn write_view(dir: &Path) -> Result<PathBuf> {
    let path = swarmrt_view::write_page(dir, &summary_lines(dir))?;
    println!("  page          {}", path.display());
    Ok(path)
}

pub(super) fn view_cmd(args: ViewArgs) -> Result<ExitCode> {
    let path = write_view(&args.dir)?;
    if args.open {
        open(&path);
    }
    Ok(ExitCode::SUCCESS)
}

/// Starts a browser on `path`, if the machine has one; says so if not.
fn open(path: &Path) {
    let browser = std::env::var("BROWSER").unwrap_or_else(|_| "xdg-open".to_string());
    match std::process::Command::new(&browser)
        .arg(path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        Ok(_) => {}
        Err(e) => eprintln!("swarmrt: could not start {browser} ({e}): open the file yourself"),
    }
}

pub(super) fn export_cmd(args: ExportArgs) -> Result<ExitCode> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.dir.join(swarmrt_view::mcap::FILE));
    let report = swarmrt_view::mcap::export(&args.dir, &out, args.force)?;
    println!(
        "  mcap          {} ({} channels, {} messages, {:.1} MB)",
        out.display(),
        report.channels,
        report.messages,
        report.bytes as f64 / 1e6
    );
    Ok(ExitCode::SUCCESS)
}
