//! What a perceiver sees of the other agents at one step: [`Others`], the view a
//! controller gets, over records or columns.
//!
//! A law's first pass reads the position of every other agent to find its neighbours;
//! the rest of what it perceives matters for the few it finds. Without noise, every
//! perceiver with the same delay sees the same others, so the in-process engine builds
//! them once a step for all ([`SharedPerception`]), as one column per coordinate: that
//! pass then reads 24 bytes a pair laid out for it, and vectorises. Before, every agent
//! copied each perceived sample into a 104-byte record of its own and scanned those,
//! which dominated the engine's CPU at large N. With noise, each agent's others are its
//! own, and a record per pair, written as the normals are drawn, stays the cheapest:
//! columns written entry by entry made the noisy run slower (the figures are in the
//! commit that chose this, and bench/results).

use glam::DVec3;

use crate::context::StepContext;
use crate::delay::{DelayQueues, StepView};
use crate::params::Neighbors;
use crate::sample::Sample;

/// What agent i perceives of one other roster agent j at step k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observed {
    pub id: u32,
    /// Perceived (delayed, noisy) position p~_j.
    pub p: DVec3,
    /// Perceived velocity v~_j.
    pub v: DVec3,
    /// Perceived acceleration u~_j (the one j applied on the step before its sample).
    pub u: DVec3,
    /// True current position p_j[k], for the `neighbors = "true"` reading only (under
    /// the perceived reading, the sample's position, before any noise).
    pub p_true: DVec3,
    /// The sample's age: steps from the step its state was taken at to the step of
    /// perception (at least the delay; more when samples went missing).
    pub age: u32,
}

/// Steps from a sample's step to the step of perception, as [`Observed::age`] keeps it.
#[inline(always)]
pub(crate) fn age(step: u64, sample_step: u64) -> u32 {
    u32::try_from(step.saturating_sub(sample_step)).unwrap_or(u32::MAX)
}

/// One 3-vector per agent, one column per coordinate.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vec3Column {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
}

impl Vec3Column {
    #[inline]
    pub fn get(&self, i: usize) -> DVec3 {
        DVec3::new(self.x[i], self.y[i], self.z[i])
    }

    #[inline(always)]
    pub fn push(&mut self, v: DVec3) {
        self.x.push(v.x);
        self.y.push(v.y);
        self.z.push(v.z);
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
    }

    /// `out[i] = ‖self[i] − from‖²`, the sum of squares whose square root is
    /// `(self[i] - from).length()`, to the bit. With [`within`] it decides `‖·‖ ≤ r`
    /// exactly without a square root per entry.
    pub fn squared_distances_from(&self, from: DVec3, out: &mut Vec<f64>) {
        squared_distances(&self.x, &self.y, &self.z, from, out);
    }
}

/// The bound `b` for which `s <= b` decides `s.sqrt() <= r` exactly, for every `s`
/// (NaN included): the largest f64 whose correctly rounded square root is at most `r`.
///
/// A neighbour test `‖p_j − p_i‖ ≤ r` then costs a comparison of the sum of squares,
/// not a square root: `sqrt` is monotonic, so the `s` that pass are all those up to one
/// bound, and this finds it from `r²` in a step or two: the pass over all pairs needs
/// no square root at all.
pub fn within(r: f64) -> f64 {
    if r.is_nan() {
        return f64::NAN;
    }
    if r < 0.0 {
        return f64::NEG_INFINITY; // no square root is negative
    }
    if r == f64::INFINITY {
        return f64::INFINITY;
    }
    let mut b = r * r;
    while b > 0.0 && b.sqrt() > r {
        b = b.next_down();
    }
    while b.next_up().sqrt() <= r {
        b = b.next_up();
    }
    b
}

/// `out[i] = ‖(x[i], y[i], z[i]) − from‖` for every i, computed as
/// `(p - from).length()` is, to the bit, so a caller may use either. A loop of its
/// own over columns, which the compiler vectorises (square roots included).
pub fn distances(x: &[f64], y: &[f64], z: &[f64], from: DVec3, out: &mut Vec<f64>) {
    squared_distances(x, y, z, from, out);
    for d in out.iter_mut() {
        *d = d.sqrt();
    }
}

/// `out[i]`: the sum of squares under [`distances`]'s `out[i]`, in a loop of its own
/// that vectorises.
fn squared_distances(x: &[f64], y: &[f64], z: &[f64], from: DVec3, out: &mut Vec<f64>) {
    let n = x.len().min(y.len()).min(z.len());
    out.clear();
    out.resize(n, 0.0);
    let (x, y, z, out) = (&x[..n], &y[..n], &z[..n], &mut out[..n]);
    for i in 0..n {
        let (dx, dy, dz) = (x[i] - from.x, y[i] - from.y, z[i] - from.z);
        out[i] = dx * dx + dy * dy + dz * dz;
    }
}

/// Observed agents, column by column, in ascending id order.
///
/// `p_true` is filled only under the `neighbors = "true"` reading, the one law input
/// that needs it; otherwise it stays empty and [`Observations::get`] reports `p` there,
/// as the model's perceived reading does.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observations {
    pub id: Vec<u32>,
    /// Perceived (delayed, noisy) positions p~_j.
    pub p: Vec3Column,
    /// Perceived velocities v~_j.
    pub v: Vec3Column,
    /// Perceived accelerations u~_j.
    pub u: Vec3Column,
    /// True current positions p_j[k]: empty unless the reading is `neighbors = "true"`.
    pub p_true: Vec3Column,
    /// The samples' ages in steps ([`Observed::age`]).
    pub age: Vec<u32>,
}

impl Observations {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    pub fn clear(&mut self) {
        self.id.clear();
        self.p.clear();
        self.v.clear();
        self.u.clear();
        self.p_true.clear();
        self.age.clear();
    }

    /// Adds one observed agent; its `p_true` is kept only if `with_true`.
    #[inline(always)]
    pub fn push(&mut self, o: Observed, with_true: bool) {
        self.id.push(o.id);
        self.p.push(o.p);
        self.v.push(o.v);
        self.u.push(o.u);
        self.age.push(o.age);
        if with_true {
            self.p_true.push(o.p_true);
        }
    }

    /// Entry `i`, whole.
    #[inline]
    pub fn get(&self, i: usize) -> Observed {
        let p = self.p.get(i);
        Observed {
            id: self.id[i],
            p,
            v: self.v.get(i),
            u: self.u.get(i),
            p_true: if self.p_true.is_empty() {
                p
            } else {
                self.p_true.get(i)
            },
            age: self.age[i],
        }
    }

    /// All of them, as the others of a perceiver that is not among them.
    pub fn view(&self) -> Others<'_> {
        self.view_without(None)
    }

    /// All but entry `skip`, the perceiver's own (a perception shared by the whole
    /// swarm holds every agent).
    pub fn view_without(&self, skip: Option<usize>) -> Others<'_> {
        Others(Layout::Columns {
            all: self,
            skip: skip.unwrap_or(usize::MAX),
        })
    }
}

/// Keeps every `p_true`: for building observations by hand (tests, tools).
impl FromIterator<Observed> for Observations {
    fn from_iter<I: IntoIterator<Item = Observed>>(iter: I) -> Self {
        let mut o = Observations::default();
        for x in iter {
            o.push(x, true);
        }
        o
    }
}

/// The other roster agents as one perceiver sees them: in ascending id order, its own
/// entry left out.
///
/// [`Others::iter`] gives them one [`Observed`] at a time. A law that wants speed asks
/// for the squared distance to every stored entry at once
/// ([`Others::squared_distances`]), picks its neighbours from those, and reads only
/// their entries ([`Others::entry`]), leaving out [`Others::own_index`].
///
/// Two storages behind one view, each the fast one where it is used: one agent's own
/// perception is a slice of records, written once per pair as it is perceived (with
/// noise, the normals are drawn there); the perception the in-process engine shares
/// among noise-free perceivers is [`Observations`] columns, built once a step for all.
#[derive(Clone, Copy, Debug)]
pub struct Others<'a>(Layout<'a>);

#[derive(Clone, Copy, Debug)]
enum Layout<'a> {
    Records(&'a [Observed]),
    Columns {
        all: &'a Observations,
        /// Index in `all` of the perceiver's own entry, or `usize::MAX`.
        skip: usize,
    },
}

impl<'a> From<&'a [Observed]> for Others<'a> {
    fn from(records: &'a [Observed]) -> Self {
        Others(Layout::Records(records))
    }
}

impl<'a> Others<'a> {
    /// How many other agents are perceived.
    pub fn len(&self) -> usize {
        match self.0 {
            Layout::Records(r) => r.len(),
            Layout::Columns { all, skip } => all.len() - usize::from(skip < all.len()),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The others in ascending id order.
    pub fn iter(&self) -> impl Iterator<Item = Observed> + 'a {
        let this = *self;
        (0..this.stored())
            .filter(move |&k| Some(k) != this.own_index())
            .map(move |k| this.entry(k))
    }

    /// How many entries are stored: the others, and the perceiver's own if
    /// [`Self::own_index`] says so.
    pub fn stored(&self) -> usize {
        match self.0 {
            Layout::Records(r) => r.len(),
            Layout::Columns { all, .. } => all.len(),
        }
    }

    /// Stored entry `k` (`k < self.stored()`).
    #[inline]
    pub fn entry(&self, k: usize) -> Observed {
        match self.0 {
            Layout::Records(r) => r[k],
            Layout::Columns { all, .. } => all.get(k),
        }
    }

    /// Index of the perceiver's own stored entry, which is not one of the others
    /// (`None`: not stored).
    pub fn own_index(&self) -> Option<usize> {
        match self.0 {
            Layout::Records(_) => None,
            Layout::Columns { all, skip } => (skip < all.len()).then_some(skip),
        }
    }

    /// `out[k]`: the squared distance from `from` of stored entry k's perceived
    /// position (`Neighbors::Perceived`) or true one (`Neighbors::True`), the sum of
    /// squares whose square root is `(p - from).length()`, to the bit.
    pub fn squared_distances(&self, from: DVec3, of: Neighbors, out: &mut Vec<f64>) {
        match self.0 {
            Layout::Records(r) => {
                out.clear();
                out.extend(r.iter().map(|o| {
                    let d = match of {
                        Neighbors::Perceived => o.p,
                        Neighbors::True => o.p_true,
                    } - from;
                    d.x * d.x + d.y * d.y + d.z * d.z
                }));
            }
            Layout::Columns { all, .. } => match of {
                Neighbors::Perceived => all.p.squared_distances_from(from, out),
                Neighbors::True => all.p_true.squared_distances_from(from, out),
            },
        }
    }
}

/// What every noise-free perceiver with the same delay sees at one step, built once
/// for all of them: without noise, agent i's perception of j depends on i only through
/// the step its delay makes it look at.
///
/// For a queue every perceiver shares (the in-process engine's snapshot rows). It holds
/// every roster agent with a sample, the perceiver's own entry included.
#[derive(Clone, Debug, Default)]
pub struct SharedPerception {
    step: u64,
    seen: u64,
    neighbors: Option<Neighbors>,
    all: Observations,
}

impl SharedPerception {
    /// Fills it for perceivers at `ctx.step` that look at the samples of step `seen`.
    pub fn build(&mut self, ctx: &StepContext<'_>, seen: u64, queues: &impl DelayQueues) {
        let with_true = ctx.reading.neighbors == Neighbors::True;
        self.step = ctx.step;
        self.seen = seen;
        self.neighbors = Some(ctx.reading.neighbors);
        self.all.clear();
        let at_seen = queues.at_step(seen);
        let at_now = queues.at_step(ctx.step);
        for &j in ctx.roster {
            if let Some(sample) = at_seen.get(j) {
                self.all
                    .push(observe(j, &sample, ctx.step, &at_now, with_true), with_true);
            }
        }
    }

    /// Whether it answers for a noise-free perceiver at `ctx` looking at step `seen`.
    pub fn answers(&self, ctx: &StepContext<'_>, seen: u64) -> bool {
        ctx.noise.is_none()
            && self.step == ctx.step
            && self.seen == seen
            && self.neighbors == Some(ctx.reading.neighbors)
    }

    /// The others of agent `id`.
    pub fn others_of(&self, id: u32) -> Others<'_> {
        self.all.view_without(self.all.id.binary_search(&id).ok())
    }
}

/// What is observed at step `step` of agent `j` from its sample, without noise; `p_true` from `at_now`
/// when the reading needs it. (A noisy perception adds the noise as it writes its
/// records: `Agent::perceive`.)
#[inline(always)]
pub(crate) fn observe(
    j: u32,
    sample: &Sample,
    step: u64,
    at_now: &impl StepView,
    with_true: bool,
) -> Observed {
    let p_true = if with_true {
        at_now.get(j).map_or(sample.p, |s| s.p)
    } else {
        sample.p
    };
    Observed {
        id: j,
        p: sample.p,
        v: sample.v,
        u: sample.u,
        p_true,
        age: age(step, sample.step),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(id: u32, x: f64) -> Observed {
        Observed {
            id,
            p: DVec3::new(x, 0.5 * x, -x),
            v: DVec3::splat(x),
            u: DVec3::splat(-x),
            p_true: DVec3::splat(2.0 * x),
            age: 0,
        }
    }

    #[test]
    fn columns_give_back_what_was_pushed() {
        let all: Observations = (0..5).map(|i| obs(i, i as f64 + 0.25)).collect();
        assert_eq!(all.len(), 5);
        for i in 0..5 {
            assert_eq!(all.get(i), obs(i as u32, i as f64 + 0.25));
        }
        // Without the true column, p_true reads as p.
        let mut no_true = Observations::default();
        no_true.push(obs(7, 1.5), false);
        assert_eq!(no_true.get(0).p_true, obs(7, 1.5).p);
        assert!(no_true.p_true.is_empty());
    }

    #[test]
    fn a_view_leaves_out_the_perceivers_own_entry() {
        let all: Observations = (0..4).map(|i| obs(i, i as f64)).collect();
        let ids = |o: Others<'_>| o.iter().map(|o| o.id).collect::<Vec<_>>();
        assert_eq!(ids(all.view()), [0, 1, 2, 3]);
        assert_eq!(all.view().len(), 4);
        assert_eq!(all.view().own_index(), None);
        let without = all.view_without(Some(2));
        assert_eq!(ids(without), [0, 1, 3]);
        assert_eq!(without.len(), 3);
        assert_eq!(without.own_index(), Some(2));
        assert!(Observations::default().view().is_empty());
    }

    #[test]
    fn within_decides_the_square_root_test_exactly() {
        let mut x = 0.377_f64;
        let mut radii = vec![0.0, -0.0, 1.0, 7.5, 2.0f64.sqrt(), 1e-300, 1e200, 3e-5];
        for _ in 0..200 {
            x = (x * 7.13 + 0.291).fract();
            radii.push(x * 20.0);
        }
        for r in radii {
            let b = within(r);
            // Every s within a few hundred ulps of the bound, on both sides, and r².
            let mut s = (r * r).max(0.0);
            for _ in 0..300 {
                s = s.next_down().max(0.0);
            }
            for _ in 0..600 {
                assert_eq!(s.sqrt() <= r, s <= b, "r = {r:e}, s = {s:e}, bound = {b:e}");
                s = s.next_up();
            }
        }
        // What passes `s <= bound`: no NaN, and nothing when the radius is NaN or < 0.
        let passes = |s: f64, r: f64| s <= within(r);
        assert!(!passes(f64::NAN, 7.5));
        assert!(!passes(1.0, f64::NAN));
        assert!(!passes(0.0, -1.0));
        assert_eq!(within(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn squared_distances_are_those_under_glam_lengths() {
        let mut c = Vec3Column::default();
        for i in 0..9 {
            let f = i as f64;
            c.push(DVec3::new(
                f.sin() * 9.0,
                f * 1.1 - 3.0,
                (f * 0.7).cos() / 3.0,
            ));
        }
        let from = DVec3::new(-0.4, 2.25, 0.125);
        let mut sq = Vec::new();
        c.squared_distances_from(from, &mut sq);
        for (i, sq) in sq.iter().enumerate() {
            assert_eq!(sq.sqrt().to_bits(), (c.get(i) - from).length().to_bits());
        }
    }

    #[test]
    fn distances_equal_glam_lengths_bit_for_bit() {
        let mut c = Vec3Column::default();
        let mut x = 0.123_456_789f64;
        for _ in 0..37 {
            // A deterministic spread of magnitudes and signs.
            x = (x * 9.87 + 0.321).fract();
            c.push(DVec3::new(
                x * 40.0 - 20.0,
                (x * 7.0).sin() * 13.0,
                1.0 / (x + 0.01),
            ));
        }
        let from = DVec3::new(0.3, -7.25, 1e-3);
        let mut d = Vec::new();
        distances(&c.x, &c.y, &c.z, from, &mut d);
        for (i, d) in d.iter().enumerate() {
            assert_eq!(d.to_bits(), (c.get(i) - from).length().to_bits());
        }
    }
}
