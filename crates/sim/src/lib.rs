//! helictl-sim
#![warn(missing_docs)]
pub mod trace;
