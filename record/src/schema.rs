//! The CSV schemas of a run directory, in one place: every writer formats its rows
//! here and every reader parses them here, by column name.
//!
//! Floats are written with Rust's `{}` (shortest form that round-trips), so a file read
//! back gives the very numbers that were computed, and the trajectory hash is a hash of
//! the numbers.

use std::fmt::Write as _;
use std::path::Path;

use serde::Deserialize;
use swarmrt_agents::DVec3;
use swarmrt_scenario::InputError;

use crate::metrics::{AgentRow, StepMetrics};

/// trajectories.csv: one row per agent per step; u is the control applied from k to k+1.
pub const TRAJECTORIES_HEADER: &str = "step,t,id,px,py,pz,vx,vy,vz,ux,uy,uz";
/// metrics.csv: one row per step.
pub const METRICS_HEADER: &str = "step,t,gamma,dmin,dmean,dmax,cx,cy,cz,agents";
/// metrics.csv of a run recorded before it had `agents`: still read (drawn, compared).
const METRICS_HEADER_WITHOUT_AGENTS: &str = "step,t,gamma,dmin,dmean,dmax,cx,cy,cz";

/// Appends one trajectories.csv line.
pub fn trajectory_line(out: &mut String, step: u64, t: f64, a: &AgentRow) {
    let _ = writeln!(
        out,
        "{step},{t},{},{},{},{},{},{},{},{},{},{}",
        a.id, a.p.x, a.p.y, a.p.z, a.v.x, a.v.y, a.v.z, a.u.x, a.u.y, a.u.z
    );
}

/// Appends one metrics.csv line.
pub fn metrics_line(out: &mut String, step: u64, t: f64, m: &StepMetrics) {
    let _ = writeln!(
        out,
        "{step},{t},{},{},{},{},{},{},{},{}",
        m.gamma, m.dmin, m.dmean, m.dmax, m.centroid.x, m.centroid.y, m.centroid.z, m.agents
    );
}

/// One row of trajectories.csv.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct TrajectoryRow {
    pub step: u64,
    pub t: f64,
    pub id: u32,
    pub px: f64,
    pub py: f64,
    pub pz: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub ux: f64,
    pub uy: f64,
    pub uz: f64,
}

impl TrajectoryRow {
    pub fn p(&self) -> DVec3 {
        DVec3::new(self.px, self.py, self.pz)
    }

    pub fn frame(&self) -> AgentRow {
        AgentRow {
            id: self.id,
            p: self.p(),
            v: DVec3::new(self.vx, self.vy, self.vz),
            u: DVec3::new(self.ux, self.uy, self.uz),
        }
    }
}

/// One row of metrics.csv. A metric without a value (no neighbours) reads as NaN.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct MetricsRow {
    pub step: u64,
    pub t: f64,
    pub gamma: f64,
    pub dmin: f64,
    pub dmean: f64,
    pub dmax: f64,
    pub cx: f64,
    pub cy: f64,
    pub cz: f64,
    /// The agents in the step's rows (None in a file from before the column).
    #[serde(default)]
    pub agents: Option<usize>,
}

impl MetricsRow {
    pub fn centroid(&self) -> DVec3 {
        DVec3::new(self.cx, self.cy, self.cz)
    }

    pub fn metrics(&self) -> StepMetrics {
        StepMetrics {
            gamma: self.gamma,
            dmin: self.dmin,
            dmean: self.dmean,
            dmax: self.dmax,
            centroid: self.centroid(),
            agents: self.agents.unwrap_or(0),
        }
    }
}

/// Reads every row of a CSV file with `header`, naming the file and line of a bad row.
fn read_rows<T: for<'de> Deserialize<'de>>(
    path: &Path,
    headers: &[&str],
) -> Result<Vec<T>, InputError> {
    let file = path.display().to_string();
    let mut reader = csv::Reader::from_reader(
        crate::safe::open(path, crate::safe::LARGE_FILE).map_err(|source| InputError::Read {
            path: path.to_path_buf(),
            source,
        })?,
    );
    let found = reader
        .headers()
        .map_err(|e| InputError::Parse {
            file: file.clone(),
            message: e.to_string(),
        })?
        .iter()
        .collect::<Vec<_>>()
        .join(",");
    if !headers.contains(&found.as_str()) {
        return Err(InputError::Line {
            file,
            line: 1,
            message: format!("header `{found}`, expected `{}`", headers[0]),
        });
    }
    let mut rows = Vec::new();
    for (i, row) in reader.deserialize::<T>().enumerate() {
        rows.push(row.map_err(|e| InputError::Line {
            file: file.clone(),
            line: i + 2,
            message: match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => err.to_string(),
                _ => e.to_string(),
            },
        })?);
    }
    Ok(rows)
}

/// Reads a run's trajectories.csv.
pub fn read_trajectories(path: &Path) -> Result<Vec<TrajectoryRow>, InputError> {
    read_rows(path, &[TRAJECTORIES_HEADER])
}

/// Reads a run's metrics.csv.
pub fn read_metrics(path: &Path) -> Result<Vec<MetricsRow>, InputError> {
    read_rows(path, &[METRICS_HEADER, METRICS_HEADER_WITHOUT_AGENTS])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_written_here_read_back_to_the_same_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let a = AgentRow {
            id: 4,
            p: DVec3::new(0.1, -2.5e-9, 3.0),
            v: DVec3::new(1.0 / 3.0, 0.0, -0.0),
            u: DVec3::new(f64::MIN_POSITIVE, 7.0, 8.5),
        };
        let m = StepMetrics {
            gamma: f64::NAN,
            dmin: 1.5,
            dmean: 2.0,
            dmax: 2.5,
            centroid: DVec3::new(1.0, 2.0, 3.0),
            agents: 9,
        };
        let (mut t, mut mt) = (
            format!("{TRAJECTORIES_HEADER}\n"),
            format!("{METRICS_HEADER}\n"),
        );
        trajectory_line(&mut t, 7, 0.14, &a);
        metrics_line(&mut mt, 7, 0.14, &m);
        std::fs::write(dir.path().join("t.csv"), t).unwrap();
        std::fs::write(dir.path().join("m.csv"), mt).unwrap();
        let rows = read_trajectories(&dir.path().join("t.csv")).unwrap();
        assert_eq!(
            (rows[0].step, rows[0].id, rows[0].p(), rows[0].vy),
            (7, 4, a.p, 0.0)
        );
        assert_eq!(rows[0].ux, f64::MIN_POSITIVE);
        let rows = read_metrics(&dir.path().join("m.csv")).unwrap();
        assert!(rows[0].gamma.is_nan());
        assert_eq!(rows[0].centroid(), m.centroid);
        assert_eq!(rows[0].agents, Some(9));
        // A file from before the agents column still reads.
        let old = dir.path().join("old.csv");
        std::fs::write(
            &old,
            "step,t,gamma,dmin,dmean,dmax,cx,cy,cz\n0,0,1,1,1,1,0,0,0\n",
        )
        .unwrap();
        assert_eq!(read_metrics(&old).unwrap()[0].agents, None);
    }

    #[test]
    fn a_bad_row_names_the_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.csv");
        std::fs::write(
            &path,
            format!("{METRICS_HEADER}\n0,0,1,1,1,1,0,0,0,2\n1,0.02,x,1,1,1,0,0,0,2\n"),
        )
        .unwrap();
        let e = read_metrics(&path).unwrap_err().to_string();
        assert!(e.contains("m.csv line 3"), "{e}");
        std::fs::write(&path, "step,t\n0,0\n").unwrap();
        let e = read_metrics(&path).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("expected"), "{e}");
    }
}
