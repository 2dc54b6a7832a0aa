//! The paper's figures: its four configurations side by side.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::{draw_metrics_row, draw_trajectories, plot_err, Error, Result, RunData};

/// The paper's Fig. 2 and Fig. 3 from the runs of its four configurations (nominal
/// reactive, nominal FDA, delay + noise reactive, delay + noise FDA), into `out`.
/// `reading` names the reading of docs/model.md the runs used, for the titles.
pub fn paper_figures(out: &Path, runs: &[RunData], reading: &str) -> Result<Vec<PathBuf>> {
    if runs.len() != 4 {
        return Err(Error::Draw(format!(
            "paper figures need 4 runs, got {}",
            runs.len()
        )));
    }
    let traj = out.join("fig2-trajectories.svg");
    {
        let root = SVGBackend::new(&traj, (1400, 1290)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root
            .titled(
                &format!("Fig. 2: agent paths, seed 0, reading {reading}"),
                ("sans-serif", 22),
            )
            .map_err(plot_err)?;
        let cells = root.split_evenly((2, 2));
        let titles = [
            "nominal, reactive",
            "nominal, FDA",
            "delay + noise, reactive",
            "delay + noise, FDA",
        ];
        for ((cell, run), title) in cells.iter().zip(runs).zip(titles) {
            draw_trajectories(
                cell,
                &format!("{title} (S = {:.2} m)", run.path_length),
                run,
            )?;
        }
        root.present().map_err(plot_err)?;
    }
    let metrics = out.join("fig3-metrics.svg");
    {
        let root = SVGBackend::new(&metrics, (1500, 940)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root
            .titled(
                &format!("Fig. 3: metrics, seed 0, reading {reading}"),
                ("sans-serif", 22),
            )
            .map_err(plot_err)?;
        let rows = root.split_evenly((2, 1));
        draw_metrics_row(
            &rows[0],
            "nominal ",
            &[("reactive", &runs[0]), ("FDA", &runs[1])],
        )?;
        draw_metrics_row(
            &rows[1],
            "delay + noise ",
            &[("reactive", &runs[2]), ("FDA", &runs[3])],
        )?;
        root.present().map_err(plot_err)?;
    }
    Ok(vec![traj, metrics])
}
