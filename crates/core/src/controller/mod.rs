//! Controllers behind one trait (SPEC §4–5).
//!
//! A controller owns its internal adaptive state, so the same value runs in the simulator
//! and on a rig: each [`Controller::step`] takes the sample time, the measurement and the
//! reference sample, returns `u_cmd`, and advances the adaptive laws by one sample period
//! (the controller is digital: one explicit step per sample, SPEC §4).

mod finite_time;
mod open_loop;
mod pd;
mod proposed;
mod weights;

pub use finite_time::{FiniteTime, FiniteTimeParams};
pub use open_loop::{OpenLoop, OpenLoopParams};
pub use pd::{Pd, PdParams};
pub use proposed::{Proposed, ProposedParams};

use crate::constraint::Constraint;
use crate::error::{ParamError, positive};
use crate::plant::{PlantParams, State};
use crate::reference::RefSample;
use crate::{Mat2, Real, Vec2};

/// What every controller reports about its internal state after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// Frobenius norm ‖Θ̂‖ of the NN weights (0 without a network).
    pub theta_hat_norm: Real,
    /// δ̂ of Eq. 39 (0 for controllers without it).
    pub delta_hat: Real,
    /// The first Lyapunov term V1: Eq. 27 (barrier) or ½ z1ᵀz1 (unconstrained, PD, FT).
    pub v1: Real,
    /// `c(t) − ‖z1‖` at the last step (negative when the constraint is violated).
    pub barrier_gap: Real,
    /// The bound `c(t)` of Eq. 28 at the last step's time, as the controller evaluated it
    /// (bitwise [`Constraint::c`] of its context's constraint); `None` for a controller that
    /// does not evaluate it (open loop) and before the first step. The simulator's control
    /// path hands it on with the command (`helictl_control::path::Command::c`), so that the
    /// offline loop and the rig runtime record it without evaluating `e^(−ρt)` a second time.
    pub c: Option<Real>,
    /// Steps so far at which ‖z1‖ ≥ c(t), so that the barrier's log was undefined and g was
    /// clamped to its floor (constrained controller only).
    pub violations: u64,
    /// The second error `z2 = q2 − α` (Eq. 25) at the last step (0 for PD / open loop).
    pub z2: Vec2,
    /// α̇ at the last step (0 for PD / open loop).
    pub alpha_dot: Vec2,
}

impl Diagnostics {
    /// The diagnostics of a controller that reports none (a user's controller, a C
    /// plugin): NaN for every value, no `c(t)` (a driver then records the constraint's
    /// own), no violations. A trace's diagnostic columns are NaN for such a controller.
    pub const fn unavailable() -> Diagnostics {
        Diagnostics {
            theta_hat_norm: Real::NAN,
            delta_hat: Real::NAN,
            v1: Real::NAN,
            barrier_gap: Real::NAN,
            c: None,
            violations: 0,
            z2: Vec2::new(Real::NAN, Real::NAN),
            alpha_dot: Vec2::new(Real::NAN, Real::NAN),
        }
    }
}

/// The interface of every controller: the built-ins, and a user's own law (a Rust type, a C
/// plugin, a Python object behind a binding), which every driver runs through the same
/// control path as a built-in.
///
/// `y` is the measurement after the scenario's sensor model, `[θ, ψ]` in `y.q1` and
/// `[θ̇, ψ̇]` in `y.q2`; `r` the reference sample (`q_d`, `q̇_d`, `q̈_d`, `q⃛_d`). The command
/// returned goes through the scenario's actuator chain (saturation, quantizer) as a
/// built-in's does.
pub trait Controller {
    /// One control step at time `t` with measurement `y` and reference `r`: returns `u_cmd`
    /// (V) and advances the adaptive states by the sample period. Allocates nothing.
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2;
    /// Returns every internal state to its initial value.
    fn reset(&mut self);
    /// Diagnostics of the last step; by default [`Diagnostics::unavailable`] (NaN), for a
    /// controller that has none of the built-ins' quantities.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::unavailable()
    }
    /// Why the last [`step`](Self::step) failed, if it did (a plugin's non-zero return, an
    /// exception of a foreign callback); `None` by default. The control path asks a
    /// controller that is not built in after every step: a fault ends the run with this
    /// message, the controller's name and the sample time, and the step's command is
    /// discarded.
    fn fault(&self) -> Option<&str> {
        None
    }
}

/// What a controller needs besides its own gains: the nominal plant model (G, H of Eq. 6–7),
/// the constraint c(t) of Eq. 28 and the sample period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerContext {
    /// The controller's nominal model.
    pub plant: PlantParams,
    /// The output constraint (used by the constrained controller and for diagnostics).
    pub constraint: Constraint,
    /// Sample period Ts (s) by which the adaptive laws advance per step.
    pub sample_period: Real,
}

impl ControllerContext {
    /// Validates the plant, the constraint and `sample_period > 0`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.plant.validate()?;
        self.constraint.validate()?;
        positive("sample_period", self.sample_period)?;
        Ok(())
    }
}

/// The kinds of controller (scenario key `controller.kind`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "kind", rename_all = "kebab-case"))]
pub enum ControllerParams {
    /// The proposed fixed-time NN controller with the log-barrier (Eq. 30, 37–39).
    Proposed(ProposedParams),
    /// The proposed controller without output constraint (paper Sec. V-B).
    ProposedUnconstrained(ProposedParams),
    /// PD of Eq. 62, no gravity compensation.
    Pd(PdParams),
    /// PD of Eq. 62 plus the nominal gravity feed-forward.
    PdGravity(PdParams),
    /// Adaptive NN finite-time controller (SPEC §5 reconstruction).
    FiniteTime(FiniteTimeParams),
    /// Constant voltages or a step schedule.
    OpenLoop(OpenLoopParams),
}

impl ControllerParams {
    /// The scenario name of this kind.
    pub fn kind_name(&self) -> &'static str {
        match self {
            ControllerParams::Proposed(_) => "proposed",
            ControllerParams::ProposedUnconstrained(_) => "proposed-unconstrained",
            ControllerParams::Pd(_) => "pd",
            ControllerParams::PdGravity(_) => "pd-gravity",
            ControllerParams::FiniteTime(_) => "finite-time",
            ControllerParams::OpenLoop(_) => "open-loop",
        }
    }
    /// Whether the controller enforces the output constraint (and so needs ‖z1(0)‖ < c(0)).
    pub fn is_constrained(&self) -> bool {
        matches!(self, ControllerParams::Proposed(_))
    }
    /// All kind names, for error messages and listings.
    pub const KINDS: [&'static str; 6] = [
        "proposed",
        "proposed-unconstrained",
        "pd",
        "pd-gravity",
        "finite-time",
        "open-loop",
    ];
}

/// Any controller, chosen at run time (static dispatch; the NN controllers are large, so
/// keep this behind a `Box` when moving it around).
#[derive(Debug, Clone)]
pub enum AnyController {
    /// See [`Proposed`].
    Proposed(Proposed),
    /// See [`Pd`].
    Pd(Pd),
    /// See [`FiniteTime`].
    FiniteTime(FiniteTime),
    /// See [`OpenLoop`].
    OpenLoop(OpenLoop),
}

impl AnyController {
    /// Builds the controller described by `params` in context `ctx`.
    pub fn new(params: &ControllerParams, ctx: &ControllerContext) -> Result<Self, ParamError> {
        ctx.validate()?;
        Ok(match params {
            ControllerParams::Proposed(p) => AnyController::Proposed(Proposed::new(p, ctx, true)?),
            ControllerParams::ProposedUnconstrained(p) => {
                AnyController::Proposed(Proposed::new(p, ctx, false)?)
            }
            ControllerParams::Pd(p) => AnyController::Pd(Pd::new(p, ctx, false)?),
            ControllerParams::PdGravity(p) => AnyController::Pd(Pd::new(p, ctx, true)?),
            ControllerParams::FiniteTime(p) => AnyController::FiniteTime(FiniteTime::new(p, ctx)?),
            ControllerParams::OpenLoop(p) => AnyController::OpenLoop(OpenLoop::new(p)?),
        })
    }
}

impl Controller for AnyController {
    #[inline]
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        match self {
            AnyController::Proposed(c) => c.step(t, y, r),
            AnyController::Pd(c) => c.step(t, y, r),
            AnyController::FiniteTime(c) => c.step(t, y, r),
            AnyController::OpenLoop(c) => c.step(t, y, r),
        }
    }
    fn reset(&mut self) {
        match self {
            AnyController::Proposed(c) => c.reset(),
            AnyController::Pd(c) => c.reset(),
            AnyController::FiniteTime(c) => c.reset(),
            AnyController::OpenLoop(c) => c.reset(),
        }
    }
    fn diagnostics(&self) -> Diagnostics {
        match self {
            AnyController::Proposed(c) => c.diagnostics(),
            AnyController::Pd(c) => c.diagnostics(),
            AnyController::FiniteTime(c) => c.diagnostics(),
            AnyController::OpenLoop(c) => c.diagnostics(),
        }
    }
}

/// The command a controller returns, made finite: a NaN component (no information, e.g.
/// ∞ − ∞ from a gain and a state that overflow) becomes 0 V, ±∞ becomes ±`Real::MAX` (the
/// actuator chain saturates it to ±V_max). Finite commands pass unchanged, bit for bit.
#[inline]
pub fn finite_command(u: Vec2) -> Vec2 {
    u.map(|v| {
        if v.is_finite() {
            v
        } else if v.is_nan() {
            0.0
        } else {
            v.signum() * Real::MAX
        }
    })
}

/// The command `u = H⁻¹·bracket` of a law that cancels the input gain H (Eq. 37 and the
/// finite-time law); 0 V where H has no inverse.
#[inline]
pub(crate) fn cancel_input_gain(h_inv: Option<Mat2>, bracket: Vec2) -> Vec2 {
    match h_inv {
        Some(hi) => hi * bracket,
        None => Vec2::zeros(),
    }
}

/// The RBF input `Z = [q1, q2, q̇_d, q̈_d]` of Eq. 32.
#[inline]
pub(crate) fn nn_input(y: &State, r: &RefSample) -> [Real; 8] {
    [
        y.q1[0],
        y.q1[1],
        y.q2[0],
        y.q2[1],
        r.qd_dot[0],
        r.qd_dot[1],
        r.qd_ddot[0],
        r.qd_ddot[1],
    ]
}

/// `c − ‖z1‖`.
#[inline]
pub(crate) fn gap(c: Real, z1: &Vec2) -> Real {
    c - z1.norm()
}
