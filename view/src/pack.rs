//! The page's binary block: every agent's position and speed at every step, quantised to
//! 16 bits against the run's bounds, each step stored as its difference from the step
//! before (small numbers, which gzip packs well), then the status bytes; gzip, then
//! base64 into the HTML. The page unpacks it with the browser's own
//! `DecompressionStream`, so it needs no library and no network.

use std::io::Write;

use base64::Engine as _;
use serde::Serialize;

/// One step: each agent's position and speed, `None` where the step has no row of it.
pub type Frame = Vec<Option<([f64; 3], f64)>>;

/// How to turn the 16-bit numbers back into metres and metres per second.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scale {
    /// The smallest coordinate on each axis (m).
    pub min: [f64; 3],
    /// Metres per unit on each axis.
    pub step: [f64; 3],
    /// Metres per second per unit of speed.
    pub speed_step: f64,
}

/// The packed block and how to read it.
#[derive(Clone, Debug)]
pub struct Packed {
    pub scale: Scale,
    /// gzip of positions (steps × agents × 3 differences, [`Planes`]: low bytes, then
    /// high bytes), speeds (steps × agents, the same), then statuses (steps × agents
    /// bytes).
    pub gzip: Vec<u8>,
}

impl Packed {
    pub fn base64(&self) -> String {
        base64::engine::general_purpose::STANDARD.encode(&self.gzip)
    }
}

const LEVELS: f64 = 65_535.0;

/// 16-bit differences, zigzag-coded (a small step back is a small number too) and split
/// into a plane of low bytes and one of high bytes: the high bytes are nearly all zero,
/// which gzip packs to almost nothing (smaller than the bytes interleaved).
struct Planes {
    low: Vec<u8>,
    high: Vec<u8>,
}

impl Planes {
    fn with_capacity(n: usize) -> Self {
        Planes {
            low: Vec::with_capacity(n),
            high: Vec::with_capacity(n),
        }
    }

    fn push(&mut self, delta: u16) {
        let d = delta as i16;
        let zz = ((d << 1) ^ (d >> 15)) as u16;
        self.low.push(zz as u8);
        self.high.push((zz >> 8) as u8);
    }
}

/// Undoes [`Planes::push`]'s zigzag: the signed difference as a wrapping u16.
#[cfg(test)]
fn unzigzag(zz: u16) -> u16 {
    (zz >> 1) ^ (zz & 1).wrapping_neg()
}

/// Packs `frames` (one per step, each of `agents` entries) and `status` (one byte per
/// agent per step). An agent without a row keeps the position it had last (the page
/// draws it there, in its status's colour).
pub fn pack(frames: &[Frame], status: &[Vec<u8>], agents: usize) -> Packed {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut vmax = 0.0f64;
    for (p, s) in frames.iter().flatten().flatten() {
        for a in 0..3 {
            if p[a].is_finite() {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if s.is_finite() {
            vmax = vmax.max(*s);
        }
    }
    let mut step = [1.0; 3];
    for a in 0..3 {
        if !lo[a].is_finite() {
            (lo[a], hi[a]) = (0.0, 0.0);
        }
        let span = hi[a] - lo[a];
        step[a] = if span > 0.0 { span / LEVELS } else { 1.0 };
    }
    let speed_step = if vmax > 0.0 { vmax / LEVELS } else { 1.0 };
    let quant = |x: f64, min: f64, unit: f64| -> u16 {
        if x.is_finite() {
            ((x - min) / unit).round().clamp(0.0, LEVELS) as u16
        } else {
            0
        }
    };
    let steps = frames.len();
    let mut pos = Planes::with_capacity(steps * agents * 3);
    let mut speed = Planes::with_capacity(steps * agents);
    let mut last = vec![([0u16; 3], 0u16); agents];
    for frame in frames {
        for (i, prev) in last.iter_mut().enumerate() {
            let now = match frame.get(i).copied().flatten() {
                Some((p, s)) => (
                    [
                        quant(p[0], lo[0], step[0]),
                        quant(p[1], lo[1], step[1]),
                        quant(p[2], lo[2], step[2]),
                    ],
                    quant(s, 0.0, speed_step),
                ),
                None => *prev,
            };
            for a in 0..3 {
                pos.push(now.0[a].wrapping_sub(prev.0[a]));
            }
            speed.push(now.1.wrapping_sub(prev.1));
            *prev = now;
        }
    }
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    // Writing into a Vec cannot fail.
    for plane in [&pos.low, &pos.high, &speed.low, &speed.high] {
        let _ = gz.write_all(plane);
    }
    for row in status {
        let mut row = row.clone();
        row.resize(agents, 0);
        let _ = gz.write_all(&row);
    }
    Packed {
        scale: Scale {
            min: lo,
            step,
            speed_step,
        },
        gzip: gz.finish().unwrap_or_default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// The page's decoder, in Rust: what a test of the format checks against.
    fn unpack(p: &Packed, steps: usize, agents: usize) -> (Vec<[f64; 3]>, Vec<u8>) {
        let mut raw = Vec::new();
        flate2::read::GzDecoder::new(&p.gzip[..])
            .read_to_end(&mut raw)
            .unwrap();
        let mut acc = vec![[0u16; 3]; agents];
        let mut out = Vec::new();
        let plane = steps * agents * 3;
        for k in 0..steps {
            for (i, a) in acc.iter_mut().enumerate() {
                for (x, ax) in a.iter_mut().enumerate() {
                    let o = (k * agents + i) * 3 + x;
                    let d = unzigzag(u16::from_le_bytes([raw[o], raw[plane + o]]));
                    *ax = ax.wrapping_add(d);
                }
                let s = &p.scale;
                out.push([0, 1, 2].map(|x| s.min[x] + a[x] as f64 * s.step[x]));
            }
        }
        let status = raw[steps * agents * 8..].to_vec();
        (out, status)
    }

    #[test]
    fn positions_come_back_within_half_a_unit_and_a_missing_row_holds_still() {
        let frames: Vec<Frame> = vec![
            vec![Some(([0.0, -5.0, 2.0], 1.0)), Some(([10.0, 5.0, 2.0], 2.0))],
            vec![Some(([0.3, -4.9, 2.5], 1.5)), None],
            vec![Some(([-1.0, 6.0, 3.0], 0.5)), Some(([9.0, 4.0, 1.0], 2.5))],
        ];
        let status = vec![vec![0, 0], vec![0, 4], vec![1, 5]];
        let p = pack(&frames, &status, 2);
        let (pos, st) = unpack(&p, 3, 2);
        let want = [
            [0.0, -5.0, 2.0],
            [10.0, 5.0, 2.0],
            [0.3, -4.9, 2.5],
            [10.0, 5.0, 2.0],
            [-1.0, 6.0, 3.0],
            [9.0, 4.0, 1.0],
        ];
        for (got, want) in pos.iter().zip(want) {
            for x in 0..3 {
                assert!((got[x] - want[x]).abs() <= p.scale.step[x] / 2.0 + 1e-12);
            }
        }
        assert_eq!(st, vec![0, 0, 0, 4, 1, 5]);
    }
}
