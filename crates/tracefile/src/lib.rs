//! # helictl-tracefile
//!
//! Trace files of helictl runs (SPEC §8): CSV, streamed while a run records and read back
//! with its header and number checks ([`csvio`]), Parquet ([`parquetio`]) and MCAP for
//! Foxglove, Lichtblick and PlotJuggler ([`mcapio`]).
#![warn(missing_docs)]

pub mod csvio;
pub mod mcapio;
pub mod parquetio;
