//! helictl-sim
#![warn(missing_docs)]
pub mod csvio;
pub mod integrate;
pub mod metrics;
pub mod trace;
