//! The tests' pseudo-random sequence (the no_std core keeps its own, `testing::Lcg`, with
//! the same constants).

/// A 64-bit linear congruential generator (Knuth's MMIX constants) from `state`, each call
/// returning its next state: one seed, one sequence, no RNG dependency.
pub fn lcg(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        state
    }
}

/// The top 53 bits of `bits` as a number in [0, 1).
pub fn unit_of(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}
