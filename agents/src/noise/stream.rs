//! Agent i's generator of standard normals.

use super::lanes::Lanes;
use super::seed::SeedStream;
use super::xoshiro::Xoshiro;
use super::ziggurat::draw;
use rand::RngCore;

/// Agent i's noise generator: four Xoshiro256++ lanes that make the ziggurat's fast
/// test for a whole block side by side, and a fifth generator, the tail, that finishes
/// the few slots (1.5 %) the fast test rejects, in slot order.
///
/// Its five states are the first 20 words of [`SeedStream::for_agent`]`(seed, i)`:
/// words 4l..4l+3 are lane l's s0..s3, words 16..19 the tail's (docs/model.md, "Random
/// streams").
#[derive(Clone, Debug)]
pub struct NoiseStream {
    lanes: Lanes,
    tail: Xoshiro,
    rejected: Vec<u32>,
}

impl NoiseStream {
    /// Agent `id`'s generator.
    pub fn for_agent(seed: u64, id: u32) -> Self {
        Self::from_seed_stream(SeedStream::for_agent(seed, id))
    }

    /// The generators of agents 0..n, in O(n) jumps.
    pub fn for_agents(seed: u64, n: usize) -> Vec<Self> {
        SeedStream::for_agents(seed, n)
            .into_iter()
            .map(Self::from_seed_stream)
            .collect()
    }

    fn from_seed_stream(stream: SeedStream) -> Self {
        let mut rng = stream.into_rng();
        let mut state = || {
            Xoshiro::new([
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
                rng.next_u64(),
            ])
        };
        let lanes = Lanes::new([state(), state(), state(), state()]);
        NoiseStream {
            lanes,
            tail: state(),
            rejected: Vec::new(),
        }
    }

    /// Fills `block` with the stream's next standard normals: slot 4r + l starts from
    /// lane l's r-th word of this call, and every lane makes ⌈len/4⌉ words.
    pub fn fill(&mut self, block: &mut [f64]) {
        self.rejected.clear();
        self.lanes.first_tries(block, &mut self.rejected);
        for &k in &self.rejected {
            let slot = &mut block[k as usize];
            *slot = draw(slot.to_bits(), &mut self.tail);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(mut g: NoiseStream, len: usize) -> Vec<f64> {
        let mut b = vec![0.0; len];
        g.fill(&mut b);
        b
    }

    #[test]
    fn bulk_streams_equal_single_ones() {
        for (i, g) in NoiseStream::for_agents(5, 4).into_iter().enumerate() {
            assert_eq!(block(g, 9), block(NoiseStream::for_agent(5, i as u32), 9));
        }
    }

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let b = |seed, id| block(NoiseStream::for_agent(seed, id), 9);
        assert_eq!(b(1, 0), b(1, 0));
        assert_ne!(b(1, 0), b(1, 1));
        assert_ne!(b(1, 0), b(2, 0));
    }

    #[test]
    fn a_block_is_the_lanes_words_drawn_in_slot_order() {
        // By hand from the definition: seed words, lane l's r-th word for slot 4r + l,
        // rejected slots finished from the tail in slot order.
        let mut seed = SeedStream::for_agent(3, 2).into_rng();
        let mut words = || [0; 4].map(|_: u64| seed.next_u64());
        let mut lanes: Vec<Xoshiro> = (0..4).map(|_| Xoshiro::new(words())).collect();
        let mut tail = Xoshiro::new(words());
        let mut g = NoiseStream::for_agent(3, 2);
        let mut rejected = 0;
        for len in [7usize, 900, 2000] {
            let mut got = vec![0.0; len];
            g.fill(&mut got);
            let rounds = len.div_ceil(4);
            let firsts: Vec<u64> = (0..rounds)
                .flat_map(|_| lanes.iter_mut().map(|l| l.next_u64()).collect::<Vec<_>>())
                .collect();
            for (k, &w) in firsts.iter().take(len).enumerate() {
                let (x, ok) = super::super::ziggurat::first_try(w);
                let want = if ok {
                    x
                } else {
                    rejected += 1;
                    draw(w, &mut tail)
                };
                assert_eq!(got[k].to_bits(), want.to_bits(), "len {len} slot {k}");
            }
        }
        assert!(rejected > 0, "the test must cover the tail");
    }

    #[test]
    fn fills_of_whole_rounds_make_one_block() {
        // Fills of 576 normals (whole rounds), then the rest.
        let (mut a, mut b) = (NoiseStream::for_agent(6, 5), NoiseStream::for_agent(6, 5));
        let len = 3 * 576 + 101;
        let mut whole = vec![0.0; len];
        a.fill(&mut whole);
        assert!(!a.rejected.is_empty(), "the block must hold rejections");
        let mut parts = vec![0.0; len];
        for part in parts.chunks_mut(576) {
            b.fill(part);
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&whole), bits(&parts));
    }

    #[test]
    fn blocks_continue_the_stream() {
        // Blocks of 8 are whole rounds, so two fills of 8 are one fill of 16.
        let (mut a, mut b) = (NoiseStream::for_agent(4, 1), NoiseStream::for_agent(4, 1));
        let (mut x, mut y) = (vec![0.0; 16], vec![0.0; 8]);
        a.fill(&mut x);
        b.fill(&mut y);
        assert_eq!(x[..8], y[..]);
        b.fill(&mut y);
        assert_eq!(x[8..], y[..]);
    }
}
