//! # helictl-study
//!
//! Studies over many helictl runs: parameter sweeps over grids and random draws, run on
//! threads, shards or a cluster array with a journal that resumes ([`sweep`]);
//! identification of the plant's parameters from records ([`identify`]); and gain tuning
//! by CMA-ES ([`tune`]).
#![warn(missing_docs)]

pub mod identify;
pub mod sweep;
pub mod tune;
