//! Helpers of the unit tests.

use crate::Real;

/// A fixed 64-bit linear congruential generator (Knuth's MMIX constants), so that this
/// no_std crate's tests need no RNG dependency: one seed, one sequence.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// Advances the state, `s ← s·6364136223846793005 + 1442695040888963407` (wrapping),
    /// and returns it.
    pub(crate) fn next_bits(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0
    }

    /// The next state as a number in [0, 1) ([`unit_of`]).
    pub(crate) fn unit(&mut self) -> Real {
        unit_of(self.next_bits())
    }
}

/// The top 53 bits of `bits` as a number in [0, 1).
pub(crate) fn unit_of(bits: u64) -> Real {
    (bits >> 11) as Real / (1u64 << 53) as Real
}
