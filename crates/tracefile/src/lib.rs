//! # helictl-tracefile
//!
//! Trace files of helictl runs (SPEC §8): CSV, streamed while a run records and read back
//! with its header and number checks ([`csvio`]), Parquet ([`parquetio`]) and MCAP for
//! Foxglove, Lichtblick and PlotJuggler ([`mcapio`]); the SPEC §8 metrics of any trace with
//! the columns they need ([`anytrace`]); input files bounded in size, their format told by
//! their first bytes ([`input`]).
#![warn(missing_docs)]

pub mod anytrace;
mod columns;
pub mod csvio;
pub mod input;
pub mod mcapio;
pub mod parquetio;

/// The tests' pseudo-random sequence: a 64-bit linear congruential generator (Knuth's MMIX
/// constants) from `state`, each call returning its next state.
#[cfg(test)]
pub(crate) fn lcg(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        state
    }
}
