//! A tiny deterministic generator (xorshift), so the tests that draw pages, volumes or rays at
//! random need no dependency and repeat exactly from a seed. Shared by the integration tests
//! (`#[path]`) and the octree's unit tests.

/// Xorshift from a nonzero seed.
pub struct Rng(pub u64);

#[allow(dead_code)] // each user draws what it needs
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}
