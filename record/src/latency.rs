//! Control-loop latency: HdrHistograms per stage and per agent, recorded in O(1) on the
//! clock's hot path, reported only at the end.
//!
//! Stages of one step k (all CLOCK_MONOTONIC, shared by every process): the parts of
//! each state's way (`wake`, `compute`, `send`, `collect`), the agent's own `response`
//! (wake + compute + send), the whole loop (`step`: tick k published → the last live
//! agent's state is in, set against the budget) and, in realtime, `tick_jitter`. Each is
//! described by [`Stage::describe`].
//!
//! Per agent: its own response, wake and compute, from its own stamps, so a slow or
//! frozen agent stands out from the agents that only waited for it.

use std::io::Write;
use std::path::Path;

use hdrhistogram::Histogram;

pub use swarmrt_protocol::miss::Breakdown;
pub use swarmrt_protocol::report::{AgentTiming, LatencyReport, Stage, StageStats, WorstAgents};
pub use swarmrt_protocol::Measure;

use crate::hlog::Intervals;

/// 1 ns to 100 s at 3 significant digits.
fn histogram(sigfig: u8) -> Histogram<u64> {
    // Bounds are constants that Histogram accepts.
    Histogram::new_with_bounds(1, 100_000_000_000, sigfig)
        .unwrap_or_else(|_| Histogram::new(sigfig).unwrap())
}

/// The figures of histogram `h`, in µs.
pub fn stage_stats(h: &Histogram<u64>) -> StageStats {
    let us = |ns: u64| ns as f64 / 1000.0;
    if h.is_empty() {
        return StageStats::default();
    }
    StageStats {
        count: h.len(),
        p50_us: us(h.value_at_quantile(0.50)),
        p90_us: us(h.value_at_quantile(0.90)),
        p99_us: us(h.value_at_quantile(0.99)),
        p999_us: us(h.value_at_quantile(0.999)),
        max_us: us(h.max()),
    }
}

/// One agent's own timing.
struct AgentHistograms {
    response: Histogram<u32>,
    wake: Histogram<u32>,
    compute: Histogram<u32>,
}

impl AgentHistograms {
    fn new() -> Self {
        // Two digits, 100 ns to 100 s, 32-bit counts: 500 agents' histograms stay small.
        let h = || {
            Histogram::new_with_bounds(100, 100_000_000_000, 2)
                .unwrap_or_else(|_| Histogram::new(2).unwrap())
        };
        AgentHistograms {
            response: h(),
            wake: h(),
            compute: h(),
        }
    }
}

fn p99_us(h: &Histogram<u32>) -> f64 {
    if h.is_empty() {
        0.0
    } else {
        h.value_at_quantile(0.99) as f64 / 1000.0
    }
}

/// All latency data of one run.
pub struct Latency {
    stages: Vec<Histogram<u64>>,
    per_agent: Vec<AgentHistograms>,
    stale: u64,
    budget_ns: u64,
    intervals: Intervals,
}

impl Measure for Latency {
    fn new(agents: usize, budget_ns: u64) -> Self {
        Latency {
            stages: Stage::ALL.iter().map(|_| histogram(3)).collect(),
            per_agent: (0..agents).map(|_| AgentHistograms::new()).collect(),
            stale: 0,
            budget_ns,
            intervals: Intervals::new(|| histogram(3)),
        }
    }

    fn record(&mut self, stage: Stage, ns: u64) {
        self.stages[stage as usize].saturating_record(ns.max(1));
        self.intervals.record(stage, ns.max(1));
    }

    /// The interval logs begin: the run's first tick is out at `now_ns`.
    fn begin_intervals(&mut self, now_ns: u64) {
        self.intervals.begin(now_ns);
    }

    /// Closes an interval of the `.hlog` files if one is due at `now_ns` (once a step),
    /// or the last one (`last`: the run is over).
    fn roll_interval(&mut self, now_ns: u64, last: bool) {
        self.intervals.roll(now_ns, last);
    }

    fn record_agent(&mut self, id: usize, parts: &Breakdown) {
        if let Some(h) = self.per_agent.get_mut(id) {
            h.response.saturating_record(parts.response_ns().max(100));
            h.wake.saturating_record(parts.wake_ns.max(100));
            h.compute.saturating_record(parts.compute_ns.max(100));
        }
    }

    fn record_skipped(&mut self, id: usize, parts: &Breakdown) {
        self.record(Stage::Wake, parts.wake_ns);
        self.record(Stage::Compute, parts.compute_ns);
        self.record(Stage::Send, parts.send_ns);
        self.record(Stage::Collect, parts.collect_ns);
        self.record(Stage::Response, parts.response_ns());
        self.record_agent(id, parts);
    }

    /// `count` live agents' states missed the next tick (realtime): it carries their
    /// previous sample.
    fn stale(&mut self, count: u64) {
        self.stale += count;
    }

    fn worst_step_ns(&self) -> u64 {
        self.stage(Stage::Step).max()
    }

    /// The summary.json `latency` object.
    fn report(&self, late_states: &[u64]) -> LatencyReport {
        let step_h = self.stage(Stage::Step);
        let step = stage_stats(step_h);
        let over = if step_h.max() > self.budget_ns {
            step_h.count_between(self.budget_ns + 1, step_h.max())
        } else {
            0
        };
        LatencyReport {
            budget_us: self.budget_ns as f64 / 1000.0,
            step_p99_budget_share: step.p99_us * 1000.0 / self.budget_ns as f64,
            deadline_misses: late_states.iter().sum(),
            steps_over_budget: over,
            stale_samples: self.stale,
            stages: Stage::ALL
                .iter()
                .map(|s| (s.name().to_string(), stage_stats(self.stage(*s))))
                .filter(|(_, st)| st.count > 0)
                .collect(),
            worst_agents: self.worst_agents(late_states),
        }
    }
}

impl Latency {
    pub fn stage(&self, stage: Stage) -> &Histogram<u64> {
        &self.stages[stage as usize]
    }

    /// Agent `id`'s own timing, beside its `misses` (late states).
    pub fn agent(&self, id: usize, misses: u64) -> AgentTiming {
        let h = &self.per_agent[id];
        AgentTiming {
            agent: id,
            misses,
            response_p99_us: p99_us(&h.response),
            wake_p99_us: p99_us(&h.wake),
            compute_p99_us: p99_us(&h.compute),
        }
    }

    /// The agents that stand out, by misses and by their own response p99.
    fn worst_agents(&self, late_states: &[u64]) -> WorstAgents {
        let late = |j: usize| late_states.get(j).copied().unwrap_or(0);
        let all: Vec<AgentTiming> = (0..self.per_agent.len())
            .filter(|&j| !self.per_agent[j].response.is_empty() || late(j) > 0)
            .map(|j| self.agent(j, late(j)))
            .collect();
        let mut by_misses: Vec<AgentTiming> =
            all.iter().filter(|a| a.misses > 0).cloned().collect();
        by_misses.sort_by(|a, b| b.misses.cmp(&a.misses).then(a.agent.cmp(&b.agent)));
        by_misses.truncate(5);
        let mut by_p99 = all.clone();
        by_p99.sort_by(|a, b| b.response_p99_us.total_cmp(&a.response_p99_us));
        let mut p99s: Vec<f64> = all.iter().map(|a| a.response_p99_us).collect();
        p99s.sort_by(f64::total_cmp);
        by_p99.truncate(5);
        WorstAgents {
            by_misses,
            by_p99,
            median_response_p99_us: p99s.get(p99s.len() / 2).copied().unwrap_or(0.0),
        }
    }

    /// Writes `latency/<stage>.hgrm`, `latency/<stage>.hlog` and `latency/agents.csv`
    /// (with each agent's `late_states`) into the run directory.
    pub fn write(&self, dir: &Path, late_states: &[u64]) -> std::io::Result<()> {
        let dir = dir.join("latency");
        crate::safe::create_dir(&dir)?;
        self.intervals.write(&dir, std::time::SystemTime::now())?;
        for s in Stage::ALL {
            let h = self.stage(s);
            if h.is_empty() {
                continue;
            }
            let mut f = std::io::BufWriter::new(crate::safe::create(
                &dir.join(format!("{}.hgrm", s.name())),
            )?);
            write_percentile_distribution(&mut f, h, 1000.0)?;
            f.flush()?;
        }
        let mut f = std::io::BufWriter::new(crate::safe::create(&dir.join("agents.csv"))?);
        writeln!(
            f,
            "id,count,response_p50_us,response_p99_us,response_max_us,wake_p99_us,compute_p99_us,misses"
        )?;
        for (id, h) in self.per_agent.iter().enumerate() {
            let r = &h.response;
            let us = |ns: u64| ns as f64 / 1000.0;
            let (p50, max) = if r.is_empty() {
                (0.0, 0.0)
            } else {
                (us(r.value_at_quantile(0.5)), us(r.max()))
            };
            let a = self.agent(id, late_states.get(id).copied().unwrap_or(0));
            writeln!(
                f,
                "{id},{},{p50},{},{max},{},{},{}",
                r.len(),
                a.response_p99_us,
                a.wake_p99_us,
                a.compute_p99_us,
                a.misses
            )?;
        }
        f.flush()
    }
}

/// HdrHistogram's percentile-distribution text format (what `outputPercentileDistribution`
/// prints and the HdrHistogram plotter reads), values scaled by `1/scale` (ns → µs).
pub fn write_percentile_distribution(
    w: &mut impl Write,
    h: &Histogram<u64>,
    scale: f64,
) -> std::io::Result<()> {
    writeln!(
        w,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    )?;
    let mut total = 0u64;
    for v in h.iter_quantiles(5) {
        total += v.count_since_last_iteration();
        let value = v.value_iterated_to() as f64 / scale;
        let q = v.quantile_iterated_to();
        if q < 1.0 {
            writeln!(
                w,
                "{value:12.3} {q:2.12} {total:10} {:14.2}",
                1.0 / (1.0 - q)
            )?;
        } else {
            writeln!(w, "{value:12.3} {q:2.12} {total:10}")?;
        }
    }
    let mean = h.mean() / scale;
    let stddev = h.stdev() / scale;
    writeln!(
        w,
        "#[Mean    = {mean:12.3}, StdDeviation   = {stddev:12.3}]"
    )?;
    writeln!(
        w,
        "#[Max     = {:12.3}, Total count    = {:12}]",
        h.max() as f64 / scale,
        h.len()
    )?;
    // HdrHistogram's sub-bucket count: the power of two above 2·10^digits.
    let sub_buckets = (2 * 10u64.pow(u32::from(h.sigfig()))).next_power_of_two();
    writeln!(
        w,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_buckets
    )?;
    // The unit, stated where HdrHistogram's readers skip comments.
    let unit = if scale == 1000.0 {
        "microseconds"
    } else {
        "nanoseconds / scale"
    };
    writeln!(w, "#[Unit    = {unit}, recorded in nanoseconds]")?;
    Ok(())
}

/// Reads a percentile-distribution file back: (value, percentile, total count) rows.
pub fn parse_percentile_distribution(text: &str) -> Result<Vec<(f64, f64, u64)>, String> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("Value") {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 3 {
            return Err(format!("line {}: expected value, percentile, count", i + 1));
        }
        let parse = |s: &str| {
            s.parse::<f64>()
                .map_err(|_| format!("line {}: `{s}` is not a number", i + 1))
        };
        rows.push((
            parse(f[0])?,
            parse(f[1])?,
            f[2].parse::<u64>()
                .map_err(|_| format!("line {}: bad count", i + 1))?,
        ));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_files_round_trip_and_report_counts() {
        let mut l = Latency::new(3, 20_000_000);
        for i in 1..=1000u64 {
            l.record(Stage::Step, i * 1000); // 1 µs .. 1 ms
            let parts = Breakdown {
                wake_ns: i * 1000,
                ..Breakdown::default()
            };
            l.record_agent((i % 3) as usize, &parts);
        }
        // Agent 1 was late once (the clock core counts it).
        let late = [0, 1, 0];
        let dir = tempfile::tempdir().unwrap();
        l.write(dir.path(), &late).unwrap();
        let text = std::fs::read_to_string(dir.path().join("latency/step.hgrm")).unwrap();
        let rows = parse_percentile_distribution(&text).unwrap();
        let (max_value, last_q, total) = *rows.last().unwrap();
        assert_eq!(total, 1000);
        assert_eq!(last_q, 1.0);
        assert!((max_value - 1000.0).abs() < 1.0, "max {max_value} µs");
        // Percentiles rise, counts accumulate.
        assert!(rows
            .windows(2)
            .all(|w| w[0].1 <= w[1].1 && w[0].2 <= w[1].2));
        let p50 = rows.iter().find(|r| r.1 >= 0.5).unwrap().0;
        assert!((p50 - 500.0).abs() < 2.0, "p50 {p50}");
        assert!(text.contains("#[Max") && text.contains("SubBuckets     =         2048"));
        let report = l.report(&late);
        assert_eq!(report.deadline_misses, 1);
        assert_eq!(report.stages["step"].count, 1000);
        assert!((report.step_p99_budget_share - 990.0 / 20_000.0).abs() < 0.001);
        let agents = std::fs::read_to_string(dir.path().join("latency/agents.csv")).unwrap();
        assert_eq!(agents.lines().count(), 4);
        assert!(agents.lines().nth(2).unwrap().ends_with(",1"), "{agents}");
        let worst = &report.worst_agents;
        assert_eq!(worst.by_misses.len(), 1);
        assert_eq!(worst.by_misses[0].agent, 1);
        assert_eq!(worst.by_p99.len(), 3);
        assert!(
            (worst.median_response_p99_us - 990.0).abs() < 15.0,
            "{worst:?}"
        );
        assert!(
            !dir.path().join("latency/wake.hgrm").exists(),
            "empty stages are not written"
        );
    }

    #[test]
    fn malformed_percentile_files_are_reported_by_line() {
        assert!(parse_percentile_distribution("Value Percentile\n1.0 x 3\n")
            .unwrap_err()
            .contains("line 2"));
        assert!(parse_percentile_distribution("1.0\n")
            .unwrap_err()
            .contains("line 1"));
    }
}
