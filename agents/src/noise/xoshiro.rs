//! One Xoshiro256++ generator (Blackman and Vigna): the noise's lanes are four of them
//! side by side, and the ziggurat's rare tail draws from one.

/// One Xoshiro256++ generator (Blackman and Vigna), state words s0..s3.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Xoshiro(pub(super) [u64; 4]);

impl Xoshiro {
    /// The generator with state `s`; four zero words, which Xoshiro cannot leave, are
    /// replaced by [1, 0, 0, 0].
    pub(super) fn new(s: [u64; 4]) -> Self {
        Xoshiro(if s == [0; 4] { [1, 0, 0, 0] } else { s })
    }

    #[inline(always)]
    pub(super) fn next_u64(&mut self) -> u64 {
        let s = &mut self.0;
        let out = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_rand_xoshiro() {
        use rand::{RngCore, SeedableRng};
        let mut seed = [0u8; 32];
        for (w, chunk) in [1u64, 2, 3, 4].iter().zip(seed.chunks_mut(8)) {
            chunk.copy_from_slice(&w.to_le_bytes());
        }
        let mut theirs = rand_xoshiro::Xoshiro256PlusPlus::from_seed(seed);
        let mut ours = Xoshiro::new([1, 2, 3, 4]);
        for _ in 0..100 {
            assert_eq!(ours.next_u64(), theirs.next_u64());
        }
    }
}
