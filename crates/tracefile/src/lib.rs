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
