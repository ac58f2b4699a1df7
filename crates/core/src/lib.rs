//! # helictl-core
//!
//! The mathematics of "Neural-Network-Based Adaptive Fixed-Time Control for a 2-DOF
//! Helicopter System With Input Quantization and Output Constraints" (Zhao, Wu, Mu, Liu,
//! Hong): the plant, the actuator chain with its quantizers, the RBF network, the reference
//! and constraint, and every controller of the paper's comparisons. No I/O; `#![no_std]`
//! when the default `std` feature is off, so the same controller code runs in the simulator
//! (`helictl-sim`) and on a rig.
//!
//! ## Where each equation lives
//!
//! | paper | what | code |
//! |---|---|---|
//! | Eq. 1–7 | plant, G(q), H(q) (Eq. 6's `cos ψ` read as `cos θ`) | [`plant::PlantParams::g_vec`], [`plant::PlantParams::h_mat`], [`plant::PlantParams::derivative`] |
//! | Table II | parameter presets | [`plant::PlantParams::paper`], [`plant::PlantParams::quanser`] |
//! | Eq. 8 | hysteresis quantizer (loop with memory; literal variant) | [`quantizer::Hysteresis`], [`quantizer::HysteresisLiteral`] |
//! | Eq. 9–12, Lemma 1 | quantization error bound | tests of [`quantizer`] |
//! | — | logarithmic / uniform quantizers, saturation | [`quantizer::Logarithmic`], [`quantizer::Uniform`], [`quantizer::ActuatorChain`] |
//! | Eq. 15, 32 | RBF network, input Z = [q1, q2, q̇_d, q̈_d] | [`rbf::RbfNetwork`] |
//! | Eq. 24–25 | errors z1, z2 | [`controller::Proposed`] |
//! | Eq. 27–28 | log-barrier V1, constraint c(t) | [`constraint::Constraint`], [`controller::Proposed`] |
//! | Eq. 30, Remark 3 | virtual control α, floor v1; α̇ exact by dual numbers | [`controller::Proposed`], [`dual`] |
//! | Eq. 37, Remark 4 | control law (SPEC's corrected k22 term), floor v2 | [`controller::Proposed`] |
//! | Eq. 38–39 | adaptive laws of Θ̂ and δ̂ (one explicit step per sample) | [`controller::Proposed`] |
//! | Eq. 57 | fixed-time bound T_max | [`controller::ProposedParams::fixed_time_bound`] |
//! | Sec. V-B | controller without output constraint | [`controller::ControllerParams::ProposedUnconstrained`] |
//! | Eq. 62 | PD baseline (and a gravity-compensated variant) | [`controller::Pd`] |
//! | "\[44\]" | adaptive NN finite-time baseline (reconstruction, SPEC §5) | [`controller::FiniteTime`] |
//!
//! ## A control step
//!
//! ```
//! use helictl_core::controller::{AnyController, Controller, ControllerContext, ControllerParams, ProposedParams};
//! use helictl_core::{constraint::Constraint, plant::{PlantParams, State}, reference::Reference};
//!
//! let ctx = ControllerContext { plant: PlantParams::paper(), constraint: Constraint::default(), sample_period: 1e-3 };
//! let mut ctrl = AnyController::new(&ControllerParams::Proposed(ProposedParams::default()), &ctx).unwrap();
//! let y = State::from_array([0.01, 0.01, 0.01, 0.01]);
//! let u = ctrl.step(0.0, &y, &Reference::default().sample(0.0));
//! assert!(u.iter().all(|v| v.is_finite()));
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

mod codec;
pub mod constraint;
pub mod controller;
pub mod dual;
pub mod error;
mod math;
pub mod plant;
pub mod quantizer;
pub mod rbf;
pub mod reference;
#[cfg(test)]
mod testing;

/// The scalar type of every computation.
pub type Real = f64;
/// A 2-vector (`[θ, ψ]`, `[V_f, V_d]`, …).
pub type Vec2 = nalgebra::Vector2<Real>;
/// A 2×2 matrix (H of Eq. 7).
pub type Mat2 = nalgebra::Matrix2<Real>;

pub use error::ParamError;
