//! The initial state: random from the run seed, or read from a CSV file.

#[cfg(feature = "io")]
use std::path::Path;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use swarmrt_agents::{DVec3, Kinematics, SeedStream};

#[cfg(feature = "io")]
use crate::error::InputError;
#[cfg(feature = "io")]
use crate::scenario::Scenario;
#[cfg(feature = "io")]
use crate::validate::{MAX_LENGTH, MAX_SPEED};

/// The header an initial-state CSV must have.
pub const INIT_HEADER: &str = "id,px,py,pz,vx,vy,vz";

#[cfg(feature = "io")]
/// The initial state of every agent, by id.
pub fn initial_state(s: &Scenario) -> Result<Vec<Kinematics>, InputError> {
    match &s.init.file {
        Some(path) => read_csv(path, s.agents),
        None => Ok(random(s.agents, s.seed, s.init.side, s.init.speed_sigma)),
    }
}

/// Positions uniform in [0, side)^3, then velocities N(0, sigma²) per component, all
/// from the init generator of `seed` (agent by agent, x then y then z).
pub fn random(n: usize, seed: u64, side: f64, sigma: f64) -> Vec<Kinematics> {
    let mut g = SeedStream::for_init(seed);
    let rng = g.rng();
    let mut pos = Vec::with_capacity(n);
    for _ in 0..n {
        pos.push(DVec3::new(
            rng.random_range(0.0..side),
            rng.random_range(0.0..side),
            rng.random_range(0.0..side),
        ));
    }
    // sigma is validated finite and >= 0, for which Normal::new cannot fail.
    let normal = Normal::new(0.0, sigma).unwrap_or_else(|_| Normal::new(0.0, 0.0).unwrap());
    pos.into_iter()
        .map(|p| Kinematics {
            p,
            v: DVec3::new(normal.sample(rng), normal.sample(rng), normal.sample(rng)),
        })
        .collect()
}

#[cfg(feature = "io")]
/// Reads `id,px,py,pz,vx,vy,vz` with exactly one row for each id in 0..n.
pub fn read_csv(path: &Path, n: usize) -> Result<Vec<Kinematics>, InputError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| InputError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_csv(&text, &file, n)
}

#[cfg(feature = "io")]
/// The parser behind [`read_csv`]; `file` names the source in errors.
pub fn parse_csv(text: &str, file: &str, n: usize) -> Result<Vec<Kinematics>, InputError> {
    let line_err = |line: usize, message: String| InputError::Line {
        file: file.to_string(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header = reader
        .headers()
        .map_err(|e| line_err(1, e.to_string()))?
        .iter()
        .collect::<Vec<_>>()
        .join(",");
    if header != INIT_HEADER {
        return Err(line_err(
            1,
            format!("header must be `{INIT_HEADER}`, found `{header}`"),
        ));
    }
    let mut state: Vec<Option<Kinematics>> = vec![None; n];
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            line_err(line, e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let (id, k) = parse_row(&record, n).map_err(|m| line_err(line, m))?;
        if state[id].is_some() {
            return Err(line_err(
                line,
                format!("id = {id} appears twice: one row per agent"),
            ));
        }
        state[id] = Some(k);
    }
    let missing: Vec<String> = state
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| i.to_string())
        .collect();
    if !missing.is_empty() {
        let shown = missing
            .iter()
            .take(8)
            .cloned()
            .collect::<Vec<_>>()
            .join(", ");
        let more = if missing.len() > 8 { ", …" } else { "" };
        return Err(InputError::Parse {
            file: file.to_string(),
            message: format!(
                "missing ids {shown}{more}: need one row for each id in 0..={} (agents = {n})",
                n - 1
            ),
        });
    }
    Ok(state.into_iter().flatten().collect())
}

/// One data row: the agent id and its state, or what is wrong with the row.
#[cfg(feature = "io")]
fn parse_row(record: &csv::StringRecord, n: usize) -> Result<(usize, Kinematics), String> {
    if record.len() != 7 {
        return Err(format!(
            "expected 7 fields ({INIT_HEADER}), found {}",
            record.len()
        ));
    }
    let id: usize = record[0]
        .parse()
        .map_err(|_| format!("id = `{}`: must be an integer in 0..={}", &record[0], n - 1))?;
    if id >= n {
        return Err(format!(
            "id = {id}: must be in 0..={} (the scenario has agents = {n})",
            n - 1
        ));
    }
    let mut v = [0.0f64; 6];
    for (k, name) in ["px", "py", "pz", "vx", "vy", "vz"].iter().enumerate() {
        let raw = &record[k + 1];
        let (bound, unit) = if k < 3 {
            (MAX_LENGTH, "m")
        } else {
            (MAX_SPEED, "m/s")
        };
        v[k] = raw
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && x.abs() <= bound)
            .ok_or_else(|| {
                format!("{name} = `{raw}`: must be a number in [-{bound}, {bound}] {unit}")
            })?;
    }
    Ok((
        id,
        Kinematics {
            p: DVec3::new(v[0], v[1], v[2]),
            v: DVec3::new(v[3], v[4], v[5]),
        },
    ))
}

/// Writes the initial state in the format [`read_csv`] reads.
pub fn to_csv(state: &[Kinematics]) -> String {
    let mut out = format!("{INIT_HEADER}\n");
    for (i, k) in state.iter().enumerate() {
        out.push_str(&format!(
            "{i},{},{},{},{},{},{}\n",
            k.p.x, k.p.y, k.p.z, k.v.x, k.v.y, k.v.z
        ));
    }
    out
}

#[cfg(all(test, feature = "io"))]
mod tests {
    use super::*;

    #[test]
    fn random_state_is_reproducible_and_in_range() {
        let a = random(10, 3, 10.0, 1.0);
        assert_eq!(a, random(10, 3, 10.0, 1.0));
        assert_ne!(a, random(10, 4, 10.0, 1.0));
        for k in &a {
            assert!(k.p.min_element() >= 0.0 && k.p.max_element() < 10.0);
        }
    }

    #[test]
    fn csv_round_trips() {
        let a = random(5, 1, 10.0, 1.0);
        assert_eq!(parse_csv(&to_csv(&a), "f", 5).unwrap(), a);
    }

    #[test]
    fn bad_csv_is_named_by_line_and_field() {
        let ok = "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n1,4,5,6,0,0,0\n";
        assert!(parse_csv(ok, "f", 2).is_ok());
        let cases = [
            (
                "id,px,py,pz,vx,vy\n0,1,2,3,0,0\n",
                2,
                "f line 1: header must be",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n",
                2,
                "f: missing ids 1",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,3,NaN,0,0\n1,1,1,1,0,0,0\n",
                2,
                "f line 2: vx = `NaN`",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n0,1,1,1,0,0,0\n",
                2,
                "f line 3: id = 0 appears twice",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n5,1,1,1,0,0,0\n",
                2,
                "f line 3: id = 5: must be in 0..=1",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0\n",
                2,
                "f line 2: expected 7 fields",
            ),
            (
                "id,px,py,pz,vx,vy,vz\nx,1,2,3,0,0,0\n",
                2,
                "f line 2: id = `x`",
            ),
            (
                "id,px,py,pz,vx,vy,vz\n0,1,2,abc,0,0,0\n",
                2,
                "f line 2: pz = `abc`",
            ),
        ];
        for (text, n, expected) in cases {
            let e = parse_csv(text, "f", n).unwrap_err().to_string();
            assert!(
                e.starts_with(expected),
                "{e:?} should start with {expected:?}"
            );
            assert!(!e.contains('\n'));
        }
    }
}
