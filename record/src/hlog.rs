//! HdrHistogram interval logs (`latency/<stage>.hlog`): each stage's latency over
//! consecutive intervals of the run, the format HistogramLogAnalyzer and
//! `HistogramLogProcessor` read, so a latency spike can be placed in time.
//!
//! A closed interval is kept as its V2 encoding (no deflate: cheap enough for the step
//! loop), not as a live histogram, so a long run costs bytes per interval. The file is
//! written, compressed, at the end.

use std::io::{self, Write};
use std::path::Path;
use std::time::{Duration, SystemTime};

use hdrhistogram::serialization::interval_log::IntervalLogWriterBuilder;
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer, V2Serializer};
use hdrhistogram::Histogram;

use swarmrt_protocol::report::Stage;

/// How long one interval of the logs is.
pub const INTERVAL_NS: u64 = 1_000_000_000;

/// One closed interval: its span and each stage's encoded histogram (None: empty).
struct Closed {
    start_ns: u64,
    end_ns: u64,
    stages: Vec<Option<Vec<u8>>>,
}

/// The interval histograms of every stage.
pub(crate) struct Intervals {
    current: Vec<Histogram<u64>>,
    first_ns: Option<u64>,
    start_ns: u64,
    closed: Vec<Closed>,
}

impl Intervals {
    pub(crate) fn new(make: impl Fn() -> Histogram<u64>) -> Self {
        Intervals {
            current: Stage::ALL.iter().map(|_| make()).collect(),
            first_ns: None,
            start_ns: 0,
            closed: Vec::new(),
        }
    }

    #[inline]
    pub(crate) fn record(&mut self, stage: Stage, ns: u64) {
        self.current[stage as usize].saturating_record(ns);
    }

    /// The first interval begins (the run's first tick); later calls do nothing.
    pub(crate) fn begin(&mut self, now_ns: u64) {
        if self.first_ns.is_none() {
            self.first_ns = Some(now_ns);
            self.start_ns = now_ns;
        }
    }

    /// Closes the current interval when it is `INTERVAL_NS` old at `now_ns`, or
    /// whatever its age when `last` (the run is over).
    pub(crate) fn roll(&mut self, now_ns: u64, last: bool) {
        if self.first_ns.is_none() {
            return;
        }
        let age = now_ns.saturating_sub(self.start_ns);
        if age < INTERVAL_NS && !(last && age > 0) {
            return;
        }
        let mut serializer = V2Serializer::new();
        let stages = self
            .current
            .iter_mut()
            .map(|h| {
                let mut bytes = Vec::new();
                let encoded = !h.is_empty() && serializer.serialize(h, &mut bytes).is_ok();
                h.reset();
                encoded.then_some(bytes)
            })
            .collect();
        self.closed.push(Closed {
            start_ns: self.start_ns,
            end_ns: now_ns,
            stages,
        });
        self.start_ns = now_ns;
    }

    /// Writes `<stage>.hlog` into `dir` for every stage with a value; `ended` is when
    /// the last interval closed, so the log's StartTime is the wall time of the first.
    pub(crate) fn write(&self, dir: &Path, ended: SystemTime) -> io::Result<()> {
        let (Some(first), Some(last)) = (self.first_ns, self.closed.last()) else {
            return Ok(());
        };
        let start = ended - Duration::from_nanos(last.end_ns.saturating_sub(first));
        for (i, stage) in Stage::ALL.iter().enumerate() {
            if self.closed.iter().all(|c| c.stages[i].is_none()) {
                continue;
            }
            let mut out = io::BufWriter::new(crate::safe::create(
                &dir.join(format!("{}.hlog", stage.name())),
            )?);
            let mut serializer = V2DeflateSerializer::new();
            let mut log = IntervalLogWriterBuilder::new()
                .add_comment(&format!(
                    "swarmrt `{}` latency: {}, per interval of {} s",
                    stage.name(),
                    stage.describe(),
                    INTERVAL_NS as f64 / 1e9
                ))
                .add_comment("[Unit = nanoseconds; the interval max column is in milliseconds (MaxValueDivisor)]")
                .with_start_time(start)
                .with_base_time(start)
                .with_max_value_divisor(1e6)
                .begin_log_with(&mut out, &mut serializer)?;
            let mut deserializer = Deserializer::new();
            for c in &self.closed {
                let Some(bytes) = &c.stages[i] else { continue };
                let h: Histogram<u64> = deserializer
                    .deserialize(&mut bytes.as_slice())
                    .map_err(|e| io::Error::other(format!("{e:?}")))?;
                log.write_histogram(
                    &h,
                    Duration::from_nanos(c.start_ns - first),
                    Duration::from_nanos(c.end_ns - c.start_ns),
                    None,
                )
                .map_err(|e| io::Error::other(e.to_string()))?;
            }
            drop(log);
            out.flush()?;
        }
        Ok(())
    }
}

/// One interval of a `.hlog` file, read back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntervalStats {
    /// From the log's start (s).
    pub start_s: f64,
    pub length_s: f64,
    pub count: u64,
    pub p99_ns: u64,
    pub max_ns: u64,
}

/// Reads the intervals of a `.hlog` file (what latency-time.svg draws).
pub fn read_intervals(path: &Path) -> Result<Vec<IntervalStats>, String> {
    use base64::Engine as _;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let bytes = crate::safe::read(path, crate::safe::LARGE_FILE)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut deserializer = Deserializer::new();
    let mut out = Vec::new();
    for (i, entry) in IntervalLogIterator::new(&bytes).enumerate() {
        let bad = |what: String| format!("{}: interval {}: {what}", path.display(), i + 1);
        let LogEntry::Interval(iv) = entry.map_err(|e| bad(format!("{e:?}")))? else {
            continue;
        };
        let raw = base64::engine::general_purpose::STANDARD
            .decode(iv.encoded_histogram())
            .map_err(|e| bad(e.to_string()))?;
        let h: Histogram<u64> = deserializer
            .deserialize(&mut raw.as_slice())
            .map_err(|e| bad(format!("{e:?}")))?;
        out.push(IntervalStats {
            start_s: iv.start_timestamp().as_secs_f64(),
            length_s: iv.duration().as_secs_f64(),
            count: h.len(),
            p99_ns: h.value_at_quantile(0.99),
            max_ns: h.max(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};

    #[test]
    fn intervals_close_each_second_and_read_back() {
        let mut iv = Intervals::new(|| Histogram::new_with_bounds(1, 100_000_000_000, 3).unwrap());
        iv.roll(5, false); // not begun: nothing
        iv.begin(1_000);
        for k in 0..250u64 {
            // 20 ms steps, a 9 ms step at k = 110, t = 2.2 s (the third interval)
            let now = 1_000 + k * 20_000_000;
            iv.record(Stage::Step, if k == 110 { 9_000_000 } else { 300_000 });
            iv.roll(now, false);
        }
        iv.roll(1_000 + 250 * 20_000_000, true);
        assert_eq!(iv.closed.len(), 5);
        let dir = tempfile::tempdir().unwrap();
        iv.write(dir.path(), SystemTime::now()).unwrap();
        assert!(
            !dir.path().join("wake.hlog").exists(),
            "empty stages have no log"
        );
        let text = std::fs::read(dir.path().join("step.hlog")).unwrap();
        assert!(String::from_utf8_lossy(&text).contains("[Unit = nanoseconds"));
        let intervals: Vec<_> = IntervalLogIterator::new(&text)
            .filter_map(|e| match e.unwrap() {
                LogEntry::Interval(i) => Some((i.start_timestamp(), i.max())),
                _ => None,
            })
            .collect();
        assert_eq!(intervals.len(), 5);
        assert_eq!(intervals[0].0, Duration::ZERO);
        assert_eq!(intervals[1].0, Duration::from_secs(1));
        // The 9 ms step shows in the third interval only (max column in ms).
        let maxes: Vec<f64> = intervals
            .iter()
            .map(|i| (i.1 * 10.0).round() / 10.0)
            .collect();
        assert_eq!(maxes, vec![0.3, 0.3, 9.0, 0.3, 0.3]);
        let back = read_intervals(&dir.path().join("step.hlog")).unwrap();
        assert_eq!(back.len(), 5);
        assert_eq!(back[2].count, 50);
        assert!((back[2].max_ns as f64 - 9e6).abs() < 1e4, "{:?}", back[2]);
        assert_eq!(back[1].start_s, 1.0);
    }
}
