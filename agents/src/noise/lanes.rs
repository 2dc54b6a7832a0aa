//! Four Xoshiro256++ generators stepped side by side, making the ziggurat's fast test
//! for a block of normals: what lets the noise run in vector registers.
//!
//! The portable path and the AVX2 path give the same bits (integer operations, and IEEE
//! multiplication and comparison, are exact in both), so the build target and the
//! machine never change a run. The AVX2 path is chosen at run time.

use super::xoshiro::Xoshiro;
use super::ziggurat::{first_try, PAIRS};

/// Four generators; `s[w][l]` is state word w of lane l (the layout of the vector path).
#[derive(Clone, Debug)]
pub(super) struct Lanes {
    s: [[u64; 4]; 4],
}

impl Lanes {
    pub(super) fn new(lanes: [Xoshiro; 4]) -> Self {
        let mut s = [[0; 4]; 4];
        for (l, g) in lanes.iter().enumerate() {
            for (word, &v) in s.iter_mut().zip(&g.0) {
                word[l] = v;
            }
        }
        Lanes { s }
    }

    /// Makes the fast test for every slot of `out`: slot 4r + l from lane l's r-th word
    /// of this call. An accepted slot holds its normal; a rejected one holds its word
    /// (as the bits of an f64), and its index is pushed to `rejected`, in slot order.
    /// Every lane makes ⌈len/4⌉ words; those of slots past the end are thrown away.
    pub(super) fn first_tries(&mut self, out: &mut [f64], rejected: &mut Vec<u32>) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { avx2::first_tries(&mut self.s, out, rejected) };
            return;
        }
        portable_first_tries(&mut self.s, out, rejected);
    }
}

fn portable_first_tries(s: &mut [[u64; 4]; 4], out: &mut [f64], rejected: &mut Vec<u32>) {
    for (r, chunk) in out.chunks_mut(4).enumerate() {
        let mut words = [0u64; 4];
        for (l, word) in words.iter_mut().enumerate() {
            let mut g = Xoshiro([s[0][l], s[1][l], s[2][l], s[3][l]]);
            *word = g.next_u64();
            for (w, v) in g.0.into_iter().enumerate() {
                s[w][l] = v;
            }
        }
        for (l, slot) in chunk.iter_mut().enumerate() {
            let (x, ok) = first_try(words[l]);
            *slot = if ok { x } else { f64::from_bits(words[l]) };
            if !ok {
                rejected.push((4 * r + l) as u32);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::*;
    use std::arch::x86_64::*;

    /// The four lanes' Xoshiro256++ states in 256-bit registers: register w holds word
    /// w of every lane's state.
    struct Lanes([__m256i; 4]);

    impl Lanes {
        #[target_feature(enable = "avx2")]
        #[inline]
        fn load(st: &[[u64; 4]; 4]) -> Lanes {
            // SAFETY: each row is 4 u64s, 32 bytes, read unaligned.
            let load = |w: &[u64; 4]| unsafe { _mm256_loadu_si256(w.as_ptr().cast()) };
            Lanes([load(&st[0]), load(&st[1]), load(&st[2]), load(&st[3])])
        }

        #[target_feature(enable = "avx2")]
        #[inline]
        fn store(&self, st: &mut [[u64; 4]; 4]) {
            for (w, v) in st.iter_mut().zip(self.0) {
                // SAFETY: as in `load`, written unaligned.
                unsafe { _mm256_storeu_si256(w.as_mut_ptr().cast(), v) };
            }
        }

        /// Each lane's next word: Xoshiro256++, four at a time (AVX2 has no 64-bit
        /// rotate: two shifts).
        #[target_feature(enable = "avx2")]
        #[inline]
        fn next(&mut self) -> __m256i {
            let [s0, s1, s2, s3] = &mut self.0;
            let sum = _mm256_add_epi64(*s0, *s3);
            let rot = _mm256_or_si256(_mm256_slli_epi64::<23>(sum), _mm256_srli_epi64::<41>(sum));
            let words = _mm256_add_epi64(rot, *s0);
            let t = _mm256_slli_epi64::<17>(*s1);
            *s2 = _mm256_xor_si256(*s2, *s0);
            *s3 = _mm256_xor_si256(*s3, *s1);
            *s1 = _mm256_xor_si256(*s1, *s2);
            *s0 = _mm256_xor_si256(*s0, *s3);
            *s2 = _mm256_xor_si256(*s2, t);
            *s3 = _mm256_or_si256(_mm256_slli_epi64::<45>(*s3), _mm256_srli_epi64::<19>(*s3));
            words
        }
    }

    /// The fast test of one round in place: the four words at `at_r` become their
    /// normals where they pass (and stay where they fail, as f64 bits). Returns the
    /// lanes that failed, as bits 0 to 3.
    ///
    /// # Safety
    /// `at_r` must point at 4 writable f64s that hold the round's words.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn test_round(at_r: *mut f64) -> u64 {
        let exponent = _mm256_set1_epi64x(0x4000_0000_0000_0000);
        let three = _mm256_set1_pd(3.0);
        let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
        let pairs = PAIRS.0.as_ptr().cast::<u8>();
        let words = _mm256_loadu_si256(at_r.cast());
        // The layer's [x_i, x_{i+1}], one 16-byte load per lane, where AVX2 would need
        // two gathers (slower on the CPU measured). The layer is the word's low byte,
        // read back from memory, which moves nothing out of the vector register.
        let layer = |l: usize| *at_r.cast::<u8>().add(8 * l) as usize;
        let at = |l: usize| _mm_load_pd(pairs.add(16 * layer(l)).cast::<f64>());
        let p02 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(at(0)), at(2));
        let p13 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(at(1)), at(3));
        let (x_i, x_next) = (_mm256_unpacklo_pd(p02, p13), _mm256_unpackhi_pd(p02, p13));
        // signed_uniform, then the fast test, as in first_try.
        let fraction = _mm256_or_si256(_mm256_srli_epi64::<12>(words), exponent);
        let u = _mm256_sub_pd(_mm256_castsi256_pd(fraction), three);
        let x = _mm256_mul_pd(u, x_i);
        let ok = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_and_pd(x, abs), x_next);
        _mm256_storeu_pd(at_r, _mm256_blendv_pd(_mm256_castsi256_pd(words), x, ok));
        (!_mm256_movemask_pd(ok) & 0b1111) as u64
    }

    /// [`portable_first_tries`] in 256-bit registers, one lane a 64-bit element.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn first_tries(
        st: &mut [[u64; 4]; 4],
        out: &mut [f64],
        rejected: &mut Vec<u32>,
    ) {
        let n = out.len();
        let whole = n / 4;
        let mut lanes = Lanes::load(st);
        let base = out.as_mut_ptr();
        // Groups of 16 rounds (512 bytes, in L1): the lanes' words first, then the
        // fast test. The words have a short dependency chain from round to round; the
        // tests are independent of each other and so can overlap in the CPU. Rejections
        // are gathered as bits in a register, with no branch per round (one taken about
        // once in 17 rounds would mispredict).
        let mut first = 0;
        while first < whole {
            let end = (first + 16).min(whole);
            for r in first..end {
                _mm256_storeu_si256(base.add(4 * r).cast(), lanes.next());
            }
            // Bit 4(r - first) + l set: slot 4r + l failed the test.
            let mut failed = 0u64;
            for r in first..end {
                failed |= test_round(base.add(4 * r)) << (4 * (r - first));
            }
            while failed != 0 {
                rejected.push((4 * first) as u32 + failed.trailing_zeros());
                failed &= failed - 1;
            }
            first = end;
        }
        // The last, partial round: its words past the end are thrown away.
        let mut last = [0u64; 4];
        if whole * 4 < n {
            _mm256_storeu_si256(last.as_mut_ptr().cast(), lanes.next());
        }
        lanes.store(st);
        for (l, &w) in last.iter().enumerate().take(n - 4 * whole) {
            let (x, ok) = first_try(w);
            out[4 * whole + l] = if ok { x } else { f64::from_bits(w) };
            if !ok {
                rejected.push((4 * whole + l) as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes() -> Lanes {
        Lanes::new([
            Xoshiro::new([1, 2, 3, 4]),
            Xoshiro::new([5, 6, 7, 8]),
            Xoshiro::new([9, 10, 11, 12]),
            Xoshiro::new([13, 14, 15, 16]),
        ])
    }

    #[test]
    fn slot_4r_plus_l_is_lane_l_word_r() {
        let mut block = vec![0.0; 10];
        let mut rejected = Vec::new();
        lanes().first_tries(&mut block, &mut rejected);
        let mut gens = [
            Xoshiro::new([1, 2, 3, 4]),
            Xoshiro::new([5, 6, 7, 8]),
            Xoshiro::new([9, 10, 11, 12]),
            Xoshiro::new([13, 14, 15, 16]),
        ];
        for r in 0..3 {
            for (l, g) in gens.iter_mut().enumerate() {
                let w = g.next_u64();
                let Some(&slot) = block.get(4 * r + l) else {
                    continue;
                };
                let (x, ok) = first_try(w);
                assert_eq!(
                    slot.to_bits(),
                    if ok { x.to_bits() } else { w },
                    "slot {}",
                    4 * r + l
                );
                assert_eq!(rejected.contains(&((4 * r + l) as u32)), !ok);
            }
        }
    }

    #[test]
    fn every_path_gives_the_same_bits() {
        // Lengths that end mid-round, blocks long enough to hold rejections, and the
        // state carried from one call to the next.
        let (mut a, mut b) = (lanes(), lanes());
        for len in [0usize, 1, 3, 4, 5, 81, 1000, 8991] {
            let (mut xa, mut xb) = (vec![0.0; len], vec![0.0; len]);
            let (mut ra, mut rb) = (Vec::new(), Vec::new());
            a.first_tries(&mut xa, &mut ra);
            portable_first_tries(&mut b.s, &mut xb, &mut rb);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&xa), bits(&xb), "len {len}");
            assert_eq!(ra, rb, "len {len}");
            assert_eq!(a.s, b.s, "state after len {len}");
            if len == 8991 {
                assert!(!ra.is_empty(), "1.5 % of slots fail the fast test");
            }
        }
    }
}
