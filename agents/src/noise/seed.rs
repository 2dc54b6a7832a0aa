//! The run's random streams: one Xoshiro256++ generator per purpose, all from the one
//! run seed.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// A Xoshiro256++ generator on a stream chosen by purpose, so that the initial state,
/// every agent's noise and the random faults are independent yet all derive from the
/// one run seed.
///
/// Stream s is `Xoshiro256PlusPlus::seed_from_u64(seed)` advanced by s `jump()`s
/// (2^128 draws each, so streams never overlap). Stream 0 draws the initial state;
/// stream i + 1 seeds agent i's [`NoiseStream`](super::NoiseStream). Fault streams are
/// `long_jump()`s away (2^192 draws).
#[derive(Clone, Debug)]
pub struct SeedStream(Xoshiro256PlusPlus);

impl SeedStream {
    /// The generator of the initial state.
    pub fn for_init(seed: u64) -> Self {
        SeedStream(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// Stream `id + 1`, the one agent `id`'s noise generator is seeded from.
    pub fn for_agent(seed: u64, id: u32) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..=id {
            rng.jump();
        }
        SeedStream(rng)
    }

    /// Streams 1..=n, those of agents 0..n, in O(n) jumps (for_agent each would be O(n²)).
    pub fn for_agents(seed: u64, n: usize) -> Vec<Self> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                rng.jump();
                SeedStream(rng.clone())
            })
            .collect()
    }

    /// The generator of random fault injection (`--kill-random`): one `long_jump()` from
    /// the seed, 2^192 draws away from every `jump()` stream.
    pub fn for_faults(seed: u64) -> Self {
        Self::for_fault_kind(seed, 0)
    }

    /// The generator of random faults of kind `kind` (0: kills, 1: freezes, 2: slows):
    /// `kind + 1` `long_jump()`s from the seed, so adding one kind never moves another.
    pub fn for_fault_kind(seed: u64, kind: usize) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..=kind {
            rng.long_jump();
        }
        SeedStream(rng)
    }

    /// The underlying generator, for other draws (the initial state, faults).
    pub fn rng(&mut self) -> &mut Xoshiro256PlusPlus {
        &mut self.0
    }

    /// The generator itself.
    pub fn into_rng(self) -> Xoshiro256PlusPlus {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn bulk_streams_equal_single_ones() {
        let all = SeedStream::for_agents(5, 4);
        for (i, mut g) in all.into_iter().enumerate() {
            assert_eq!(
                g.rng().next_u64(),
                SeedStream::for_agent(5, i as u32).rng().next_u64()
            );
        }
    }

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let first = |mut s: SeedStream| s.rng().next_u64();
        assert_eq!(
            first(SeedStream::for_agent(1, 0)),
            first(SeedStream::for_agent(1, 0))
        );
        assert_ne!(
            first(SeedStream::for_agent(1, 0)),
            first(SeedStream::for_agent(1, 1))
        );
        assert_ne!(
            first(SeedStream::for_agent(1, 0)),
            first(SeedStream::for_agent(2, 0))
        );
        assert_ne!(
            first(SeedStream::for_init(1)),
            first(SeedStream::for_agent(1, 0))
        );
        assert_ne!(
            first(SeedStream::for_faults(1)),
            first(SeedStream::for_fault_kind(1, 1))
        );
    }
}
