//! # helictl-py
//!
//! The Python package `helictl` (built with maturin; the extension module is
//! `helictl._helictl`). Every number comes from `helictl-sim` and `helictl-core`: this crate
//! only resolves the arguments a Python caller gives (a preset name, a path, TOML text or a
//! table, `key.path` overrides), calls the same functions as the command line, and lays the
//! results out for NumPy.
//!
//! The logic lives in [`engine`] and [`runs`], plain Rust tested without a Python interpreter; the pyo3
//! glue is in the `python` module, compiled only with the `python` feature that maturin turns
//! on, so that `cargo build --workspace` and `cargo test --workspace` need no Python.
#![warn(missing_docs)]

pub mod engine;
pub mod runs;

#[cfg(feature = "python")]
mod interrupt;
#[cfg(feature = "python")]
mod pycontroller;
#[cfg(feature = "python")]
mod python;
