//! Helpers shared by the crate's tests.

/// A small deterministic generator (a 64-bit linear congruential generator with Knuth's MMIX
/// constants) for random test grids, so that the tests need no dependency.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// The next draw in `0..n` (0 when `n` is 0).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % n.max(1)
    }
}
