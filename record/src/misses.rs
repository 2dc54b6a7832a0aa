//! misses.csv: one row per late state and per step over budget of a realtime run, with
//! its parts and its cause ([`swarmrt_protocol::miss`]). Written by the recorder thread
//! as the clock explains each miss, so the step loop never formats a row.

use std::io::{self, Write};
use std::path::Path;

pub use swarmrt_protocol::miss::{Breakdown, Cause, Miss, MissAnalysis, MissKind};

pub const MISSES_HEADER: &str =
    "kind,step,t,agent,late_ms,cause,wake_ms,compute_ms,send_ms,collect_ms,cpu,stall_ms";

fn ms(ns: u64) -> String {
    format!("{:.3}", ns as f64 / 1e6)
}

/// The CSV line of `m` (without the newline); `dt` gives the step's time.
pub fn miss_line(m: &Miss, dt: f64) -> String {
    let kind = match m.kind {
        MissKind::State => "state",
        MissKind::Step => "step",
    };
    let parts = m.parts.map_or_else(
        || ",,,".to_string(),
        |b| {
            format!(
                "{},{},{},{}",
                ms(b.wake_ns),
                ms(b.compute_ns),
                ms(b.send_ns),
                ms(b.collect_ns)
            )
        },
    );
    let cpu = m.cpu.map(|c| c.to_string()).unwrap_or_default();
    format!(
        "{kind},{},{},{},{},{},{parts},{cpu},{}",
        m.step,
        crate::metrics::step_time(m.step, dt),
        m.agent,
        ms(m.late_ns),
        m.cause.name(),
        ms(m.stall_ns)
    )
}

/// misses.csv of a run directory, opened with its header.
pub struct MissWriter {
    file: io::BufWriter<std::fs::File>,
    dt: f64,
    path: std::path::PathBuf,
}

impl MissWriter {
    pub fn create(dir: &Path, dt: f64) -> io::Result<Self> {
        let path = dir.join("misses.csv");
        let named = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        let mut file = io::BufWriter::new(crate::safe::create(&path)?);
        writeln!(file, "{MISSES_HEADER}").map_err(named)?;
        Ok(MissWriter { file, dt, path })
    }

    pub fn write(&mut self, m: &Miss) -> io::Result<()> {
        writeln!(self.file, "{}", miss_line(m, self.dt)).map_err(|e| self.named(e))
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.file.flush().map_err(|e| self.named(e))
    }

    fn named(&self, e: io::Error) -> io::Error {
        io::Error::new(e.kind(), format!("{}: {e}", self.path.display()))
    }
}

/// One row of misses.csv, read back.
#[derive(Clone, Debug, PartialEq)]
pub struct MissRow {
    pub kind: MissKind,
    pub step: u64,
    pub t: f64,
    pub agent: usize,
    pub late_ms: f64,
    pub cause: Cause,
}

/// Reads misses.csv; an error names the line and the field.
pub fn read_misses(path: &Path) -> Result<Vec<MissRow>, String> {
    let text = crate::safe::read_to_string(path, crate::safe::LARGE_FILE)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let at = |what: &str| format!("{}: line {}: {what}", path.display(), i + 1);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 12 {
            return Err(at("expected 12 fields"));
        }
        let kind = match f[0] {
            "state" => MissKind::State,
            "step" => MissKind::Step,
            other => return Err(at(&format!("kind `{other}`: expected state or step"))),
        };
        let cause = Cause::ALL
            .into_iter()
            .find(|c| c.name() == f[5])
            .ok_or_else(|| at(&format!("cause `{}` is not one of the causes", f[5])))?;
        let num = |k: usize, name: &str| {
            f[k].parse::<f64>()
                .map_err(|_| at(&format!("{name} `{}` is not a number", f[k])))
        };
        rows.push(MissRow {
            kind,
            step: f[1]
                .parse()
                .map_err(|_| at(&format!("step `{}` is not a step", f[1])))?,
            t: num(2, "t")?,
            agent: f[3]
                .parse()
                .map_err(|_| at(&format!("agent `{}` is not an agent id", f[3])))?,
            late_ms: num(4, "late_ms")?,
            cause,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_reads_back_and_unknown_parts_stay_empty() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = MissWriter::create(dir.path(), 0.02).unwrap();
        let parts = Breakdown {
            wake_ns: 100_000,
            compute_ns: 30_000_000,
            send_ns: 5_000,
            collect_ns: 20_000,
        };
        let late = Miss {
            kind: MissKind::State,
            step: 400,
            agent: 4,
            late_ns: 10_125_000,
            parts: Some(parts),
            cpu: Some(1),
            stall_ns: 0,
            cause: Cause::ComputeOverrun,
        };
        let frozen = Miss {
            kind: MissKind::Step,
            parts: None,
            cpu: None,
            cause: Cause::Frozen,
            ..late
        };
        w.write(&late).unwrap();
        w.write(&frozen).unwrap();
        w.flush().unwrap();
        let text = std::fs::read_to_string(dir.path().join("misses.csv")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], MISSES_HEADER);
        assert_eq!(
            lines[1],
            "state,400,8,4,10.125,compute_overrun,0.100,30.000,0.005,0.020,1,0.000"
        );
        assert_eq!(lines[2], "step,400,8,4,10.125,frozen,,,,,,0.000");
        let rows = read_misses(&dir.path().join("misses.csv")).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[1].kind, rows[1].cause),
            (MissKind::Step, Cause::Frozen)
        );
        std::fs::write(
            dir.path().join("bad.csv"),
            format!("{MISSES_HEADER}\nstate,1,0,2,1,lazy,,,,,,0\n"),
        )
        .unwrap();
        let e = read_misses(&dir.path().join("bad.csv")).unwrap_err();
        assert!(e.contains("line 2") && e.contains("cause `lazy`"), "{e}");
    }
}
