//! # helictl-sim
//!
//! The offline sampled-data simulation of the 2-DOF helicopter (SPEC §6–8): the loop
//! ([`simulation::Simulation`]), one run of one controller and its `summary.json`
//! ([`run`]), the metrics of a recorded trace ([`metrics`]), and the step-doubling estimate
//! of the integration error ([`accuracy`]).
//!
//! The plant, the controller and the loop are separate: [`simulation::Simulation`] owns the
//! order of operations (written in its docs) and drives the shared control path of
//! `helictl-control`; observers receive the samples, and [`metrics`] are pure functions of
//! a recorded trace. Trace files are in `helictl-tracefile`, studies over many runs in
//! `helictl-study`.
#![warn(missing_docs)]

pub mod accuracy;
pub mod metrics;
pub mod run;
pub mod simulation;
