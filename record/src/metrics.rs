//! Per-step swarm metrics on true current states, and the run summary built from them.

use serde::{Deserialize, Serialize};
use swarmrt_agents::{distances, DVec3, Vec3Column};
pub use swarmrt_protocol::rows::AgentRow;
pub use swarmrt_scenario::step_time;

/// docs/model.md's metrics of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepMetrics {
    /// Alignment; NaN when no agent has a neighbour.
    pub gamma: f64,
    pub dmin: f64,
    pub dmean: f64,
    pub dmax: f64,
    pub centroid: DVec3,
    /// The agents in the step's rows: where it changes (a death, a freeze's lost rows),
    /// the centroid and the distances are of another set of agents.
    pub agents: usize,
}

/// The metrics of the live agents of one step. `radius[id]` is agent id's r.
///
/// One pass over unordered pairs, row by row: the distances of row i (to every j > i)
/// are computed first in a loop that vectorises, then summed and checked in pair
/// order. Agent i's cosine sum still adds its neighbours in ascending order (the
/// contributions of j < i arrive, in order, before i's own row), and the distance sum
/// adds the pairs in the same order as the naive double loop, so the result equals it
/// bit for bit.
pub fn step_metrics(agents: &[AgentRow], radius: &[f64]) -> StepMetrics {
    let n = agents.len();
    let speed: Vec<f64> = agents.iter().map(|a| a.v.length()).collect();
    let r: Vec<f64> = agents.iter().map(|a| radius[a.id as usize]).collect();
    let mut pos = Vec3Column::default();
    for a in agents {
        pos.push(a.p);
    }
    let mut row = Vec::with_capacity(n);
    let mut cos_sum = vec![0.0f64; n];
    let mut neighbors = vec![0usize; n];
    let (mut dmin, mut dmax, mut dsum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for i in 0..n {
        let a = &agents[i];
        let r_i = r[i];
        let rest = i + 1;
        distances(
            &pos.x[rest..],
            &pos.y[rest..],
            &pos.z[rest..],
            a.p,
            &mut row,
        );
        let (lo, hi) = min_max(&row);
        dmin = dmin.min(lo);
        dmax = dmax.max(hi);
        // A loop of its own: beside the neighbour test the sum was kept in memory,
        // a store and a load on its dependency chain at every pair.
        dsum = row.iter().fold(dsum, |s, d| s + d);
        for ((&d, &r_j), j) in row.iter().zip(&r[rest..]).zip(rest..) {
            let (in_i, in_j) = (d <= r_i, d <= r_j);
            if in_i || in_j {
                let c = if speed[i] == 0.0 || speed[j] == 0.0 {
                    0.0
                } else {
                    a.v.dot(agents[j].v) / (speed[i] * speed[j])
                };
                if in_i {
                    cos_sum[i] += c;
                    neighbors[i] += 1;
                }
                if in_j {
                    cos_sum[j] += c;
                    neighbors[j] += 1;
                }
            }
        }
    }
    let mut gamma_sum = 0.0;
    let mut gamma_agents = 0usize;
    for (sum, count) in cos_sum.iter().zip(&neighbors) {
        if *count > 0 {
            gamma_sum += sum / *count as f64;
            gamma_agents += 1;
        }
    }
    let pairs = n * n.saturating_sub(1) / 2;
    let centroid = if n == 0 {
        DVec3::splat(f64::NAN)
    } else {
        agents.iter().fold(DVec3::ZERO, |c, a| c + a.p) / n as f64
    };
    let nan_if_none = |x: f64| if pairs == 0 { f64::NAN } else { x };
    StepMetrics {
        gamma: if gamma_agents == 0 {
            f64::NAN
        } else {
            gamma_sum / gamma_agents as f64
        },
        dmin: nan_if_none(dmin),
        dmean: nan_if_none(dsum / pairs.max(1) as f64),
        dmax: nan_if_none(dmax),
        centroid,
        agents: n,
    }
}

/// The smallest and largest of `xs`, NaNs ignored as `f64::min` and `f64::max` ignore
/// them (∞ and −∞ when empty). Four lanes of compare-and-select, so it vectorises
/// (`f64::min`'s own NaN handling did not, on SSE2): the order changes no min or max.
fn min_max(xs: &[f64]) -> (f64, f64) {
    let mut lo = [f64::INFINITY; 4];
    let mut hi = [f64::NEG_INFINITY; 4];
    let chunks = xs.chunks_exact(4);
    let tail = chunks.remainder();
    // `x < lo` is false for a NaN x: it is skipped, as f64::min skips it.
    let low = |lo: f64, x: f64| if x < lo { x } else { lo };
    let high = |hi: f64, x: f64| if x > hi { x } else { hi };
    for c in chunks {
        for k in 0..4 {
            lo[k] = low(lo[k], c[k]);
            hi[k] = high(hi[k], c[k]);
        }
    }
    let mut l = lo[0].min(lo[1]).min(lo[2].min(lo[3]));
    let mut h = hi[0].max(hi[1]).max(hi[2].max(hi[3]));
    for &x in tail {
        l = low(l, x);
        h = high(h, x);
    }
    (l, h)
}

/// The swarm-level figures of a run (the model part of summary.json).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// gamma at the last recorded step.
    pub final_gamma: Option<f64>,
    /// Mean gamma over the steps with t ≥ T − 5 s.
    pub gamma_last5s_mean: Option<f64>,
    /// Mean gamma over the whole run: higher when alignment comes sooner.
    pub gamma_mean: Option<f64>,
    /// First time gamma ≥ 0.95.
    pub t_gamma95: Option<f64>,
    /// S = Σ ‖c[k+1] − c[k]‖, each step's c over the agents alive at both its ends.
    pub path_length: f64,
    /// The smallest inter-agent distance over the run.
    pub dmin_run: Option<f64>,
}

/// Accumulates an [`Outcome`] step by step, in O(1) memory.
#[derive(Clone, Debug)]
pub struct OutcomeAcc {
    dt: f64,
    last5_from: u64,
    out: Outcome,
    last5: (f64, usize),
    all: (f64, usize),
    prev_centroid: Option<DVec3>,
    /// The previous step's (id, position) of every live agent, by id.
    prev: Vec<(u32, DVec3)>,
}

/// The centroid displacement from `prev` to `now` over the agents in both (each sorted
/// by id): a roster change moves the centroid of the live set, and that jump is no
/// motion of the flock.
fn common_displacement(prev: &[(u32, DVec3)], now: &[AgentRow]) -> Option<DVec3> {
    let (mut a, mut b) = (DVec3::ZERO, DVec3::ZERO);
    let (mut i, mut j, mut n) = (0, 0, 0usize);
    while i < prev.len() && j < now.len() {
        match prev[i].0.cmp(&now[j].id) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                a += prev[i].1;
                b += now[j].p;
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    (n > 0).then(|| b / n as f64 - a / n as f64)
}

impl OutcomeAcc {
    /// For a run of `steps` steps of `dt`.
    pub fn new(steps: u64, dt: f64) -> Self {
        OutcomeAcc {
            dt,
            last5_from: steps.saturating_sub((5.0 / dt).round() as u64),
            out: Outcome::default(),
            last5: (0.0, 0),
            all: (0.0, 0),
            prev_centroid: None,
            prev: Vec::new(),
        }
    }

    /// Step `step`'s metrics `m`, of the live agents `frames` (sorted by id).
    pub fn add(&mut self, step: u64, m: &StepMetrics, frames: &[AgentRow]) {
        self.out.final_gamma = m.gamma.is_finite().then_some(m.gamma);
        if m.gamma.is_finite() {
            self.all.0 += m.gamma;
            self.all.1 += 1;
            if step >= self.last5_from {
                self.last5.0 += m.gamma;
                self.last5.1 += 1;
            }
            if self.out.t_gamma95.is_none() && m.gamma >= 0.95 {
                self.out.t_gamma95 = Some(step_time(step, self.dt));
            }
        }
        if m.centroid.is_finite() {
            let same_roster = self.prev.len() == frames.len()
                && self.prev.iter().zip(frames).all(|(p, f)| p.0 == f.id);
            if let Some(prev) = self.prev_centroid {
                let moved = if same_roster {
                    // The recorded centroids themselves, as the paper's S.
                    Some(m.centroid - prev)
                } else {
                    common_displacement(&self.prev, frames)
                };
                self.out.path_length += moved.map_or(0.0, |d| d.length());
            }
            self.prev_centroid = Some(m.centroid);
            self.prev.clear();
            self.prev.extend(frames.iter().map(|f| (f.id, f.p)));
        }
        if m.dmin.is_finite() {
            self.out.dmin_run = Some(self.out.dmin_run.map_or(m.dmin, |d: f64| d.min(m.dmin)));
        }
    }

    pub fn outcome(&self) -> Outcome {
        let mut o = self.out.clone();
        o.gamma_last5s_mean = (self.last5.1 > 0).then(|| self.last5.0 / self.last5.1 as f64);
        o.gamma_mean = (self.all.1 > 0).then(|| self.all.0 / self.all.1 as f64);
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(id: u32, p: DVec3, v: DVec3) -> AgentRow {
        AgentRow {
            id,
            p,
            v,
            u: DVec3::ZERO,
        }
    }

    #[test]
    fn gamma_distances_and_centroid() {
        let x = DVec3::X;
        let agents = [
            agent(0, DVec3::ZERO, x),
            agent(1, DVec3::new(3.0, 0.0, 0.0), x),
            agent(2, DVec3::new(0.0, 4.0, 0.0), -x),
            agent(3, DVec3::new(100.0, 0.0, 0.0), DVec3::ZERO), // isolated
        ];
        let m = step_metrics(&agents, &[7.5; 4]);
        // agent 0: cos(x,x)=1, cos(x,-x)=-1 -> 0; agent 1: nbrs 0 (1) and 2 (dist 5, -1) -> 0;
        // agent 2: nbrs 0 and 1, both -1 -> -1. Agent 3 has none.
        assert!((m.gamma - (-1.0 / 3.0)).abs() < 1e-12, "{}", m.gamma);
        assert_eq!(m.dmin, 3.0);
        assert!((m.dmax - 10016f64.sqrt()).abs() < 1e-12);
        assert_eq!(m.centroid, DVec3::new(103.0 / 4.0, 1.0, 0.0));
    }

    /// docs/model.md's definition, literally: the fast pass must equal it bit for bit.
    fn naive_gamma(agents: &[AgentRow], radius: &[f64]) -> f64 {
        let cos = |a: DVec3, b: DVec3| {
            let (na, nb) = (a.length(), b.length());
            if na == 0.0 || nb == 0.0 {
                0.0
            } else {
                a.dot(b) / (na * nb)
            }
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for a in agents {
            let nb: Vec<f64> = agents
                .iter()
                .filter(|b| b.id != a.id && (b.p - a.p).length() <= radius[a.id as usize])
                .map(|b| cos(a.v, b.v))
                .collect();
            if !nb.is_empty() {
                sum += nb.iter().fold(0.0, |s, c| s + c) / nb.len() as f64;
                count += 1;
            }
        }
        sum / count as f64
    }

    #[test]
    fn pair_pass_equals_the_naive_definition_bitwise() {
        // Packed (most pairs neighbours), spread out (few), and fewer agents than a
        // vector's lanes.
        for (n, side) in [(60, 10.0), (203, 120.0), (7, 10.0)] {
            pair_pass_equals_the_naive_definition(n, side);
        }
    }

    fn pair_pass_equals_the_naive_definition(n: usize, side: f64) {
        let state = swarmrt_scenario::init::random(n, 11, side, 1.0);
        let agents: Vec<AgentRow> = state
            .iter()
            .enumerate()
            .map(|(i, k)| agent(i as u32, k.p, k.v))
            .collect();
        let radius: Vec<f64> = (0..n).map(|i| 3.0 + (i % 5) as f64).collect();
        let m = step_metrics(&agents, &radius);
        assert_eq!(m.gamma.to_bits(), naive_gamma(&agents, &radius).to_bits());
        // The distances, as a double loop over unordered pairs has them.
        let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for (i, a) in agents.iter().enumerate() {
            for b in &agents[i + 1..] {
                let d = (b.p - a.p).length();
                lo = lo.min(d);
                hi = hi.max(d);
                sum += d;
            }
        }
        assert_eq!(m.dmin.to_bits(), lo.to_bits());
        assert_eq!(m.dmax.to_bits(), hi.to_bits());
        let pairs = (n * (n - 1) / 2) as f64;
        assert_eq!(m.dmean.to_bits(), (sum / pairs).to_bits(), "n = {n}");
        assert!(m.gamma.is_finite(), "n = {n}: some agent has a neighbour");
    }

    #[test]
    fn min_max_skips_nans_as_f64_min_does() {
        for xs in [
            vec![],
            vec![3.0],
            vec![f64::NAN, 2.0, 5.0, -1.0, f64::NAN, 0.5, 7.0],
            vec![f64::NAN; 6],
            (0..23).map(|i| ((i * 7919) % 23) as f64 - 11.0).collect(),
        ] {
            let lo = xs.iter().fold(f64::INFINITY, |a, &x| a.min(x));
            let hi = xs.iter().fold(f64::NEG_INFINITY, |a, &x| a.max(x));
            assert_eq!(min_max(&xs), (lo, hi), "{xs:?}");
        }
    }

    #[test]
    fn zero_velocity_counts_as_zero_cos_and_lonely_swarm_is_nan() {
        let a = [
            agent(0, DVec3::ZERO, DVec3::ZERO),
            agent(1, DVec3::X, DVec3::X),
        ];
        assert_eq!(step_metrics(&a, &[7.5; 2]).gamma, 0.0);
        let far = [
            agent(0, DVec3::ZERO, DVec3::X),
            agent(1, DVec3::splat(50.0), DVec3::X),
        ];
        assert!(step_metrics(&far, &[7.5; 2]).gamma.is_nan());
    }

    #[test]
    fn path_length_counts_only_agents_alive_at_both_ends_of_a_step() {
        // Three agents moving +x by 0.1 a step; agent 2, far off, leaves at step 3.
        let frames = |k: u64, n: u32| -> Vec<AgentRow> {
            (0..n)
                .map(|id| {
                    let x = k as f64 * 0.1 + if id == 2 { 30.0 } else { id as f64 };
                    agent(id, DVec3::new(x, 0.0, 0.0), DVec3::X)
                })
                .collect()
        };
        let radius = [1.0; 3];
        let mut acc = OutcomeAcc::new(5, 0.02);
        for k in 0..=5 {
            let f = frames(k, if k < 3 { 3 } else { 2 });
            acc.add(k, &step_metrics(&f, &radius), &f);
        }
        // Five steps of 0.1: no jump from the centroid of {0,1,2} to that of {0,1}.
        assert!((acc.outcome().path_length - 0.5).abs() < 1e-12);
        // The naive centroid difference would have added about 10 m.
        let (a, b) = (frames(2, 3), frames(3, 2));
        let naive =
            (step_metrics(&b, &radius).centroid - step_metrics(&a, &radius).centroid).length();
        assert!(naive > 9.0, "{naive}");
    }

    #[test]
    fn step_times_are_rounded_to_dt() {
        assert_eq!(step_time(41, 0.02).to_string(), "0.82");
        assert_eq!(step_time(3, 0.1).to_string(), "0.3");
        assert_eq!(step_time(7, 0.005).to_string(), "0.035");
        assert_eq!(step_time(1250, 0.02), 25.0);
    }

    #[test]
    fn outcome_accumulates_path_length_and_thresholds() {
        let mut acc = OutcomeAcc::new(500, 0.02);
        for k in 0..=500u64 {
            let m = StepMetrics {
                gamma: k as f64 / 500.0,
                dmin: 2.0 - k as f64 / 1000.0,
                dmean: 3.0,
                dmax: 4.0,
                centroid: DVec3::new(k as f64 * 0.1, 0.0, 0.0),
                agents: 10,
            };
            acc.add(k, &m, &[]);
        }
        let o = acc.outcome();
        assert!((o.path_length - 50.0).abs() < 1e-9);
        assert_eq!(o.final_gamma, Some(1.0));
        assert_eq!(o.t_gamma95, Some(475.0 * 0.02));
        assert_eq!(o.dmin_run, Some(1.5));
        // mean of k/500 for k in 250..=500
        assert!((o.gamma_last5s_mean.unwrap() - 0.75).abs() < 1e-12);
        assert!((o.gamma_mean.unwrap() - 0.5).abs() < 1e-12);
    }
}
