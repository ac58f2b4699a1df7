//! # helictl-sim
//!
//! The sampled-data simulation of the 2-DOF helicopter under the controllers of
//! `helictl-core` (SPEC §6–9): integrators restarted at every sample, the true plant with
//! parameter scale factors and disturbances, sensors, observers, metrics, scenario files,
//! trace files (CSV and Parquet) and parameter sweeps.
//!
//! The plant, the controller and the loop are separate: [`simulation::Simulation`] owns the
//! order of operations (written in its docs), observers receive the samples, and
//! [`metrics`] are pure functions of a recorded [`trace::Trace`].
#![warn(missing_docs)]

pub mod control;
pub mod csvio;
pub mod identify;
pub mod integrate;
pub mod metrics;
pub mod parquetio;
pub mod run;
pub mod scenario;
pub mod sensor;
pub mod simulation;
pub mod sweep;
pub mod trace;
pub mod tune;
pub mod uncertainty;
