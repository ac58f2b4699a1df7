//! The built-in controllers, for the tests and benchmarks that go through every one.

use helictl_core::controller::{
    ControllerParams, FiniteTimeParams, OpenLoopParams, PdParams, ProposedParams,
};

/// Every built-in controller kind with its default parameters, in the order of the paper's
/// controllers first (proposed, its unconstrained variant), then PD, PD with gravity
/// compensation, the finite-time baseline and open loop.
pub fn every_default_controller() -> [ControllerParams; 6] {
    [
        ControllerParams::Proposed(ProposedParams::default()),
        ControllerParams::ProposedUnconstrained(ProposedParams::default()),
        ControllerParams::Pd(PdParams::default()),
        ControllerParams::PdGravity(PdParams::default()),
        ControllerParams::FiniteTime(FiniteTimeParams::default()),
        ControllerParams::OpenLoop(OpenLoopParams::default()),
    ]
}
