//! A trajectory hash for golden tests: FNV-1a over the exact bits of every value.
//!
//! Floats are hashed by their bit patterns, so any change in the last bit of any observation
//! or reward changes the hash. That is the point: determinism is a feature we guard.

#[derive(Clone, Copy, Debug)]
pub struct TrajectoryHash(u64);

impl Default for TrajectoryHash {
    fn default() -> Self {
        TrajectoryHash(0xcbf2_9ce4_8422_2325)
    }
}

impl TrajectoryHash {
    pub fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub fn f32(&mut self, v: f32) {
        self.bytes(&v.to_bits().to_le_bytes());
    }

    pub fn f32s(&mut self, vs: &[f32]) {
        for &v in vs {
            self.f32(v);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}
