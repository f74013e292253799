//! The one seeded generator every scene draws from.
//!
//! PCG-64 (via `rand_pcg`) gives the same stream on 32-bit wasm and 64-bit native, which
//! rand's small default generator does not. Uniform floats are built from the raw bits here rather than through
//! `rand`'s distributions so that the stream is pinned by this file alone.

use rand::{RngCore, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Serialisable so a learner's checkpoint carries its stream exactly where it stands.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimRng(Pcg64Mcg);

impl SimRng {
    pub fn new(seed: u64) -> Self {
        SimRng(Pcg64Mcg::seed_from_u64(seed))
    }

    /// Uniform in [0, 1) with 24 bits of precision.
    pub fn unit(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in [lo, hi] (inclusive), unbiased by rejection.
    pub fn int_inclusive(&mut self, lo: i64, hi: i64) -> i64 {
        debug_assert!(lo <= hi);
        let span = (hi - lo) as u64 + 1;
        let zone = u64::MAX - (u64::MAX % span);
        loop {
            let v = self.0.next_u64();
            if v < zone {
                return lo + (v % span) as i64;
            }
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = SimRng::new(7);
        let mut b = SimRng::new(7);
        for _ in 0..100 {
            assert_eq!(a.unit().to_bits(), b.unit().to_bits());
        }
        assert_ne!(SimRng::new(7).next_u64(), SimRng::new(8).next_u64());
    }

    #[test]
    fn uniform_stays_in_range() {
        let mut r = SimRng::new(1);
        for _ in 0..10_000 {
            let u = r.uniform(-1.0, 1.0);
            assert!((-1.0..1.0).contains(&u));
            let k = r.int_inclusive(1, 9);
            assert!((1..=9).contains(&k));
        }
    }
}
