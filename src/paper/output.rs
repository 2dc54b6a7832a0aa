//! What the study writes: paper.md, paper.json, paper-runs.csv and the figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use swarmrt_agents::Reading;
use swarmrt_figures as plot;
use swarmrt_runtime::engine::{default_controller, simulate};
use swarmrt_runtime::{Error, Result};

use super::{scenario, study, ConfigStats, PaperReport, Spread, CONFIGS, READINGS};

fn fmt_spread(s: &Option<Spread>, digits: usize) -> String {
    s.map_or("n/a".into(), |s| {
        format!("{:.d$} ({:.d$}–{:.d$})", s.median, s.q1, s.q3, d = digits)
    })
}

/// The markdown of the report.
pub fn markdown(r: &PaperReport) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "Median (IQR) over {} seeds; n = 10, T = 25 s, dt = 0.02 s; in-process engine, docs/model.md semantics.\n", r.seeds);
    for (reading, _) in READINGS {
        let rows: Vec<&ConfigStats> = r.stats.iter().filter(|s| s.reading == reading).collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(md, "#### Reading: {reading}\n");
        let _ = writeln!(md, "| configuration | S (m) | final gamma | mean gamma, last 5 s | mean gamma, whole run | t(gamma >= 0.95) (s) | reached | min distance (m) |");
        let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- |");
        for s in rows {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {}/{} | {} |",
                s.config,
                fmt_spread(&s.path_length, 2),
                fmt_spread(&s.final_gamma, 3),
                fmt_spread(&s.gamma_last5s_mean, 3),
                fmt_spread(&s.gamma_mean, 3),
                fmt_spread(&s.t_gamma95, 2),
                s.reached_gamma95,
                s.runs,
                fmt_spread(&s.dmin_run, 3)
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "Per-seed FDA/reactive S ratio (same initial state):\n");
    let _ = writeln!(md, "| reading | regime | median | IQR | seeds |");
    let _ = writeln!(md, "| --- | --- | --- | --- | --- |");
    for (reading, regime, s) in &r.s_ratio {
        let _ = writeln!(
            md,
            "| {reading} | {regime} | {:.3} | {:.3}–{:.3} | {} |",
            s.median, s.q1, s.q3, s.n
        );
    }
    let _ = writeln!(md, "\nVerdicts:\n");
    for v in &r.verdicts {
        let _ = writeln!(
            md,
            "- **{}** — {} (reading: {}). {}.",
            v.verdict, v.claim, v.reading, v.evidence
        );
    }
    md
}

/// `swarmrt paper`: runs the study and writes paper.md, paper.json, paper-runs.csv,
/// the figures of seed 0 and their run directories into `out`.
///
/// `out` may hold an earlier study (the CLI refuses a non-empty one unless `--force`):
/// the study overwrites its own files there, so `--out docs/results --force`
/// regenerates the committed results.
pub fn paper(seeds: u64, out: &Path, threads: usize) -> Result<(PaperReport, Vec<PathBuf>)> {
    swarmrt_record::prepare_dir(out, true)?;
    let report = study(seeds, threads)?;
    let mut files = Vec::new();
    let md = markdown(&report);
    std::fs::write(out.join("paper.md"), &md)?;
    files.push(out.join("paper.md"));
    std::fs::write(
        out.join("paper.json"),
        serde_json::to_string_pretty(&report).map_err(std::io::Error::other)? + "\n",
    )?;
    files.push(out.join("paper.json"));
    let mut csv = String::from("config,reading,seed,path_length,final_gamma,gamma_last5s_mean,gamma_mean,t_gamma95,dmin_run\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for r in &report.rows {
        let o = &r.outcome;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            r.config,
            r.reading,
            r.seed,
            o.path_length,
            opt(o.final_gamma),
            opt(o.gamma_last5s_mean),
            opt(o.gamma_mean),
            opt(o.t_gamma95),
            opt(o.dmin_run)
        );
    }
    std::fs::write(out.join("paper-runs.csv"), csv)?;
    files.push(out.join("paper-runs.csv"));
    files.extend(figures(out)?);
    Ok((report, files))
}

/// The paper's Fig. 2 and Fig. 3 for seed 0: reactive and FDA side by side, nominal
/// above delay + noise.
fn figures(out: &Path) -> Result<Vec<PathBuf>> {
    let seed_dir = out.join("seed0");
    if seed_dir.is_dir() {
        std::fs::remove_dir_all(&seed_dir)?; // the study's own, from an earlier run
    }
    let mut runs = Vec::new();
    for config in CONFIGS {
        let dir = seed_dir.join(config);
        simulate(
            &scenario(config, 0, Reading::default())?,
            &dir,
            &default_controller(),
            Some(1),
        )?;
        runs.push(plot::load(&dir)?);
    }
    let reading = Reading::default();
    let label = format!(
        "default (neighbors = {}, own_state = {})",
        serde_plain(&reading.neighbors),
        serde_plain(&reading.own_state)
    );
    plot::paper_figures(out, &runs, &label).map_err(figure_error)
}

/// A unit enum as the scenario file spells it (`"perceived"` → `perceived`).
fn serde_plain<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v)
        .unwrap_or_default()
        .trim_matches('"')
        .to_string()
}

fn figure_error(e: plot::Error) -> Error {
    match e {
        plot::Error::Input(e) => Error::Input(e),
        plot::Error::Draw(m) => Error::Fault(format!("figure: {m}")),
    }
}
