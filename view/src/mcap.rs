//! A run directory as an MCAP file (`swarmrt export --mcap`): the log format of ROS 2
//! bags and Foxglove.
//!
//! | topic | schema | one message per |
//! | --- | --- | --- |
//! | `/swarm/agents` | `foxglove.PointCloud` (x, y, z, vx, vy, vz as float64, id as uint32) | step |
//! | `/swarm/metrics` | `swarmrt.Metrics` (γ, distances, centroid, agents, S so far) | step |
//! | `/latency/<stage>` | `swarmrt.LatencyInterval` (count, p99, max in µs) | interval of latency/<stage>.hlog |
//! | `/misses` | `swarmrt.Miss` | row of misses.csv |
//! | `/events` | `foxglove.Log` (the event's JSON line as its message) | line of events.jsonl |
//!
//! Every message is JSON, its schema a JSON Schema; its log time is its sim time (step ·
//! dt), so the file is the same on every export of a run. The run's parameters are the
//! `swarmrt.run` metadata record.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use base64::Engine as _;
use serde::Serialize;
use serde_json::json;
use swarmrt_record::misses::MissKind;
use swarmrt_record::{read_summary, Stage};

use crate::ViewError;

/// The export's file name in a run directory.
pub const FILE: &str = "run.mcap";

/// What an export wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Report {
    pub channels: usize,
    pub messages: u64,
    pub bytes: u64,
}

/// foxglove.PointCloud's NumericType values (Foxglove's schemas).
const FLOAT64: u32 = 8;
const UINT32: u32 = 5;
/// One point: x, y, z, vx, vy, vz as f64, then the id as u32.
const STRIDE: usize = 6 * 8 + 4;

/// Writes run directory `dir` as MCAP to `out` (refused if it exists, unless `force`).
/// The file appears whole or not at all.
pub fn export(dir: &Path, out: &Path, force: bool) -> Result<Report, ViewError> {
    if !dir.join("summary.json").is_file() {
        return Err(ViewError::NotARun(dir.to_path_buf()));
    }
    if !force && std::fs::symlink_metadata(out).is_ok() {
        return Err(ViewError::Data(format!(
            "{}: exists (use --force to overwrite it, or --out)",
            out.display()
        )));
    }
    let summary = read_summary(dir)?;
    let trajectories = dir.join("trajectories.csv");
    if !trajectories.is_file() {
        return Err(ViewError::NoTrajectories(dir.to_path_buf()));
    }
    let rows = swarmrt_record::schema::read_trajectories(&trajectories)?;
    if rows.is_empty() {
        return Err(ViewError::NoTrajectories(dir.to_path_buf()));
    }
    let path = crate::run::path_so_far(&crate::run::frames(&rows, summary.agents, &trajectories)?);
    let metrics = swarmrt_record::schema::read_metrics(&dir.join("metrics.csv"))?;
    let events = swarmrt_record::event::read_events(&dir.join("events.jsonl"))?;
    let misses = match dir.join("misses.csv") {
        p if p.is_file() => swarmrt_record::misses::read_misses(&p).map_err(ViewError::Data)?,
        _ => Vec::new(),
    };
    let werr = |source| ViewError::Write {
        path: out.to_path_buf(),
        source,
    };
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let (tmp, file) = crate::tempfile_in(parent).map_err(werr)?;
    let written = (|| -> Result<Report, ViewError> {
        let mut w = mcap::Writer::new(BufWriter::new(file)).map_err(mcap_err)?;
        let mut x = Export {
            w: &mut w,
            messages: 0,
            channels: 0,
        };
        x.metadata(dir, &summary)?;
        x.agents(&rows, summary.agents)?;
        x.metrics(&metrics, &path)?;
        x.latency(dir)?;
        x.misses(&misses, summary.dt)?;
        x.events(&events)?;
        let (messages, channels) = (x.messages, x.channels);
        w.finish().map_err(mcap_err)?;
        let mut inner = w.into_inner();
        inner.flush().map_err(werr)?;
        let bytes = inner.stream_position().map_err(werr)?;
        inner
            .into_inner()
            .map_err(|e| werr(e.into_error()))?
            .sync_all()
            .map_err(werr)?;
        Ok(Report {
            channels,
            messages,
            bytes,
        })
    })();
    match written {
        Ok(report) => {
            std::fs::rename(&tmp, out).map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                werr(e)
            })?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn mcap_err(e: mcap::McapError) -> ViewError {
    ViewError::Data(format!("writing MCAP: {e}"))
}

struct Export<'a, W: Write + Seek> {
    w: &'a mut mcap::Writer<W>,
    messages: u64,
    channels: usize,
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn stamp(t: f64) -> serde_json::Value {
    let n = ns(t);
    json!({ "sec": n / 1_000_000_000, "nsec": n % 1_000_000_000 })
}

impl<W: Write + Seek> Export<'_, W> {
    fn channel(
        &mut self,
        topic: &str,
        schema: &str,
        body: serde_json::Value,
    ) -> Result<u16, ViewError> {
        let body = serde_json::to_vec(&body).unwrap_or_default();
        let id = self
            .w
            .add_schema(schema, "jsonschema", &body)
            .map_err(mcap_err)?;
        let id = self
            .w
            .add_channel(id, topic, "json", &BTreeMap::new())
            .map_err(mcap_err)?;
        self.channels += 1;
        Ok(id)
    }

    fn write(&mut self, channel: u16, t: f64, body: &impl Serialize) -> Result<(), ViewError> {
        let data = serde_json::to_vec(body).unwrap_or_default();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.messages as u32,
            log_time: ns(t),
            publish_time: ns(t),
        };
        self.w
            .write_to_known_channel(&header, &data)
            .map_err(mcap_err)?;
        self.messages += 1;
        Ok(())
    }

    fn metadata(&mut self, dir: &Path, s: &swarmrt_record::Summary) -> Result<(), ViewError> {
        let mut m = BTreeMap::new();
        m.insert("scenario".to_string(), s.scenario.clone());
        m.insert("engine".to_string(), s.engine.clone());
        m.insert("controller".to_string(), s.controller.clone());
        m.insert("agents".to_string(), s.agents.to_string());
        m.insert("steps".to_string(), s.steps.to_string());
        m.insert("dt".to_string(), s.dt.to_string());
        m.insert("seed".to_string(), s.seed.to_string());
        m.insert("trajectory_sha256".to_string(), s.trajectory_sha256.clone());
        for (k, v) in &s.controller_params {
            m.insert(format!("controller.{k}"), v.to_string());
        }
        if let Ok(text) = std::fs::read_to_string(dir.join("scenario.toml")) {
            m.insert("scenario.toml".to_string(), text);
        }
        self.w
            .write_metadata(&mcap::records::Metadata {
                name: "swarmrt.run".to_string(),
                metadata: m,
            })
            .map_err(mcap_err)
    }

    fn agents(
        &mut self,
        rows: &[swarmrt_record::schema::TrajectoryRow],
        agents: usize,
    ) -> Result<(), ViewError> {
        let ch = self.channel("/swarm/agents", "foxglove.PointCloud", point_cloud_schema())?;
        let fields: Vec<_> = ["x", "y", "z", "vx", "vy", "vz"]
            .iter()
            .enumerate()
            .map(|(i, n)| json!({ "name": n, "offset": i * 8, "type": FLOAT64 }))
            .chain(std::iter::once(
                json!({ "name": "id", "offset": 48, "type": UINT32 }),
            ))
            .collect();
        let mut data = Vec::with_capacity(agents * STRIDE);
        let mut i = 0;
        while i < rows.len() {
            let (step, t) = (rows[i].step, rows[i].t);
            data.clear();
            while i < rows.len() && rows[i].step == step {
                let r = &rows[i];
                for v in [r.px, r.py, r.pz, r.vx, r.vy, r.vz] {
                    data.extend_from_slice(&v.to_le_bytes());
                }
                data.extend_from_slice(&r.id.to_le_bytes());
                i += 1;
            }
            let msg = json!({
                "timestamp": stamp(t),
                "frame_id": "world",
                "pose": { "position": { "x": 0, "y": 0, "z": 0 },
                          "orientation": { "x": 0, "y": 0, "z": 0, "w": 1 } },
                "point_stride": STRIDE,
                "fields": fields,
                "data": base64::engine::general_purpose::STANDARD.encode(&data),
            });
            self.write(ch, t, &msg)?;
        }
        Ok(())
    }

    fn metrics(
        &mut self,
        metrics: &[swarmrt_record::schema::MetricsRow],
        path: &[f64],
    ) -> Result<(), ViewError> {
        let ch = self.channel(
            "/swarm/metrics",
            "swarmrt.Metrics",
            object_schema(&[
                ("step", "integer"),
                ("t", "number"),
                ("gamma", "number"),
                ("dmin", "number"),
                ("dmean", "number"),
                ("dmax", "number"),
                ("cx", "number"),
                ("cy", "number"),
                ("cz", "number"),
                ("agents", "integer"),
                ("path", "number"),
            ]),
        )?;
        let num = |x: f64| {
            if x.is_finite() {
                json!(x)
            } else {
                serde_json::Value::Null
            }
        };
        for m in metrics {
            let msg = json!({
                "step": m.step, "t": m.t, "gamma": num(m.gamma), "dmin": num(m.dmin),
                "dmean": num(m.dmean), "dmax": num(m.dmax), "cx": num(m.cx), "cy": num(m.cy),
                "cz": num(m.cz), "agents": m.agents,
                "path": path.get(m.step as usize).copied().unwrap_or(f64::NAN),
            });
            self.write(ch, m.t, &msg)?;
        }
        Ok(())
    }

    fn latency(&mut self, dir: &Path) -> Result<(), ViewError> {
        for stage in Stage::ALL {
            let file = dir.join("latency").join(format!("{}.hlog", stage.name()));
            if !file.is_file() {
                continue;
            }
            let intervals = swarmrt_record::hlog::read_intervals(&file).map_err(ViewError::Data)?;
            let topic = format!("/latency/{}", stage.name());
            let ch = self.channel(
                &topic,
                "swarmrt.LatencyInterval",
                object_schema(&[
                    ("t", "number"),
                    ("length_s", "number"),
                    ("count", "integer"),
                    ("p99_us", "number"),
                    ("max_us", "number"),
                ]),
            )?;
            for iv in intervals {
                let msg = json!({
                    "t": iv.start_s, "length_s": iv.length_s, "count": iv.count,
                    "p99_us": iv.p99_ns as f64 / 1e3, "max_us": iv.max_ns as f64 / 1e3,
                });
                self.write(ch, iv.start_s, &msg)?;
            }
        }
        Ok(())
    }

    fn misses(
        &mut self,
        misses: &[swarmrt_record::misses::MissRow],
        dt: f64,
    ) -> Result<(), ViewError> {
        if misses.is_empty() {
            return Ok(());
        }
        let ch = self.channel(
            "/misses",
            "swarmrt.Miss",
            object_schema(&[
                ("kind", "string"),
                ("step", "integer"),
                ("t", "number"),
                ("agent", "integer"),
                ("late_ms", "number"),
                ("cause", "string"),
            ]),
        )?;
        for m in misses {
            let kind = if m.kind == MissKind::State {
                "state"
            } else {
                "step"
            };
            let msg = json!({
                "kind": kind, "step": m.step, "t": m.t, "agent": m.agent,
                "late_ms": m.late_ms, "cause": m.cause.name(),
            });
            self.write(ch, swarmrt_scenario::step_time(m.step, dt), &msg)?;
        }
        Ok(())
    }

    fn events(&mut self, events: &[swarmrt_record::EventRecord]) -> Result<(), ViewError> {
        if events.is_empty() {
            return Ok(());
        }
        let ch = self.channel("/events", "foxglove.Log", log_schema())?;
        for e in events {
            let line = swarmrt_record::event::to_line(e);
            let kind = serde_json::from_str::<serde_json::Value>(&line)
                .ok()
                .and_then(|v| v["event"].as_str().map(str::to_string))
                .unwrap_or_default();
            let t = e.t.unwrap_or(0.0);
            // foxglove.Log levels: INFO 2, WARNING 3, ERROR 4.
            let level = match kind.as_str() {
                "run_failed" | "law_error" | "faulty" => 4,
                "deadline_miss" | "stall" | "kill" | "death_detected" | "rows_lost" => 3,
                _ => 2,
            };
            let msg = json!({
                "timestamp": stamp(t), "level": level, "message": line,
                "name": kind, "file": "events.jsonl", "line": 0,
            });
            self.write(ch, t, &msg)?;
        }
        Ok(())
    }
}

fn object_schema(fields: &[(&str, &str)]) -> serde_json::Value {
    let props: serde_json::Map<String, serde_json::Value> = fields
        .iter()
        .map(|(n, ty)| (n.to_string(), json!({ "type": [ty, "null"] })))
        .collect();
    json!({ "type": "object", "properties": props })
}

fn time_schema() -> serde_json::Value {
    json!({ "type": "object", "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } } })
}

fn point_cloud_schema() -> serde_json::Value {
    let vec3 = json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } });
    let quat = json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" },
        "w": { "type": "number" } } });
    json!({
        "title": "foxglove.PointCloud",
        "description": "A collection of N-dimensional points, which may contain additional fields with information like normals, intensity, etc.",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "frame_id": { "type": "string" },
            "pose": { "type": "object", "properties": { "position": vec3, "orientation": quat } },
            "point_stride": { "type": "integer", "minimum": 0 },
            "fields": { "type": "array", "items": { "type": "object", "properties": {
                "name": { "type": "string" },
                "offset": { "type": "integer", "minimum": 0 },
                "type": { "type": "integer" } } } },
            "data": { "type": "string", "contentEncoding": "base64" }
        }
    })
}

fn log_schema() -> serde_json::Value {
    json!({
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "level": { "type": "integer" },
            "message": { "type": "string" },
            "name": { "type": "string" },
            "file": { "type": "string" },
            "line": { "type": "integer", "minimum": 0 }
        }
    })
}
