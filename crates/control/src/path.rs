//! The one control step (SPEC §6 steps 2–3) every driver takes: the offline loop, the
//! real-time rig runtime, the Python and C bindings. [`ControlPath::step`] samples the
//! reference and the funnel c(t) once, runs the controller on a measurement, adds the
//! scenario's dither, passes the command through a stage the caller provides (the rig's
//! safety supervisor clamps and slew-limits there; offline it is [`Unchanged`]), then the
//! actuator chain `v_app = clamp(Q(clamp(u)))` (Eq. 8, SPEC §2). It returns one [`Step`],
//! from which a trace row is built ([`Sample::new`](crate::trace::Sample::new)).
//!
//! A measurement comes from [`ControlPath::measure_true`] (offline: the scenario's sensor
//! applied to the true state) or [`ControlPath::measure_counts`] (a rig's encoder counts
//! through the same [`EncoderModel`] the offline encoder sensor uses). A non-finite
//! measurement or command is reported ([`NonFinite`], with its variable and time) where it
//! arises, never repaired, and the controller is not stepped on a broken measurement.
//!
//! The controller is a [`LoopController`]: a built-in (static dispatch, the hot path
//! unchanged) or a user's own `Box<dyn Controller + Send>` (a Rust type, a C plugin, a
//! binding's object), which takes the same step: the same measurement, reference, dither,
//! stage and actuator chain. A user's controller that reports a fault or returns a
//! non-finite command ends the run with a [`ControllerFault`] naming it and `t`.
//!
//! Where no command is computed at a sample (a flight's stop ramp), [`ControlPath::hold`]
//! sends the stage's voltage through the actuator chain and samples the reference and c(t)
//! as a step does.

use helictl_core::Real;
use helictl_core::Vec2;
use helictl_core::constraint::Constraint;
use helictl_core::controller::{AnyController, Controller, Diagnostics};
use helictl_core::plant::State;
use helictl_core::quantizer::{ActuatorChain, LevelCodec};
use helictl_core::reference::{RefSample, Reference};

use crate::ending::{ControllerFault, NonFinite, StepError};
use crate::excitation::Excitation;
use crate::sensor::{EncoderModel, Sensor};

/// The stage between the controller's command and the actuator chain (SPEC §6 step 3):
/// the rig's safety supervisor; offline, [`Unchanged`].
pub trait CommandStage {
    /// The command the actuator chain receives at `t` in place of `u` (the controller's
    /// command plus the dither), V.
    fn apply(&mut self, t: Real, u: [Real; 2]) -> [Real; 2];
    /// How much the stage has changed the commands so far, for a stage that changes them
    /// (a safety supervisor's clamp and slew limit); `None` for one that never does.
    fn changes(&self) -> Option<StageChanges> {
        None
    }
}

/// How much a [`CommandStage`] changed the controller's commands (`summary.json` →
/// `supervisor`).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct StageChanges {
    /// Samples where the stage changed the command.
    pub samples: u64,
    /// The largest change of one channel's command (V).
    pub largest: Real,
}

/// The identity stage: the command reaches the actuator chain unchanged, bit for bit.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unchanged;

impl CommandStage for Unchanged {
    #[inline]
    fn apply(&mut self, _t: Real, u: [Real; 2]) -> [Real; 2] {
        u
    }
}

/// One control step's outcome: everything a trace row holds but the plant's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    r: RefSample,
    c: Real,
    u_cmd: [Real; 2],
    v_app: [Real; 2],
    diagnostics: Diagnostics,
}

impl Step {
    /// The reference sample at `t_k` (q_d and its derivatives).
    #[inline]
    pub fn reference(&self) -> &RefSample {
        &self.r
    }

    /// The bound `c(t_k)` of Eq. 28, as a trace records it: the controller's own value
    /// ([`Diagnostics::c`], bitwise [`Constraint::c`]) where its step evaluated one, so that
    /// `e^(−ρt)` is taken once per sample; otherwise `Constraint::c(t_k)`.
    #[inline]
    pub fn c(&self) -> Real {
        self.c
    }

    /// `u_cmd` (V): the controller's output plus the dither, before the stage; for
    /// [`ControlPath::hold`], the stage's voltage.
    #[inline]
    pub fn u_cmd(&self) -> [Real; 2] {
        self.u_cmd
    }

    /// `v_app = clamp(Q(clamp(u)))` (V) of the stage's output: the voltages to apply over
    /// `[t_k, t_{k+1})`.
    #[inline]
    pub fn v_app(&self) -> [Real; 2] {
        self.v_app
    }

    /// The controller's diagnostics after the step.
    #[inline]
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diagnostics
    }
}

/// The controller of a control path: one of the built-ins, or a user's.
pub enum LoopController {
    /// A built-in, statically dispatched (boxed: the NN controllers hold fixed-size
    /// buffers).
    BuiltIn(Box<AnyController>),
    /// A user's controller: any [`Controller`] that may move between threads.
    Custom {
        /// How errors name it, e.g. `` `my-pd` (plugin mypd, /path/libmypd.so) ``.
        label: String,
        /// The controller.
        controller: Box<dyn Controller + Send>,
    },
}

impl LoopController {
    /// A user's controller, named `label` in errors.
    pub fn custom(label: impl Into<String>, controller: Box<dyn Controller + Send>) -> Self {
        LoopController::Custom {
            label: label.into(),
            controller,
        }
    }

    /// The built-in controller, if it is one.
    pub fn built_in(&self) -> Option<&AnyController> {
        match self {
            LoopController::BuiltIn(c) => Some(c),
            LoopController::Custom { .. } => None,
        }
    }

    /// The controller's diagnostics after its last step ([`Diagnostics::unavailable`] for a
    /// user's controller that has none).
    #[inline]
    pub fn diagnostics(&self) -> Diagnostics {
        match self {
            LoopController::BuiltIn(c) => c.diagnostics(),
            LoopController::Custom { controller, .. } => controller.diagnostics(),
        }
    }

    /// Back to the initial state.
    pub fn reset(&mut self) {
        match self {
            LoopController::BuiltIn(c) => c.reset(),
            LoopController::Custom { controller, .. } => controller.reset(),
        }
    }
}

impl core::fmt::Debug for LoopController {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LoopController::BuiltIn(c) => f.debug_tuple("BuiltIn").field(c).finish(),
            LoopController::Custom { label, .. } => {
                f.debug_struct("Custom").field("label", label).finish()
            }
        }
    }
}

impl From<AnyController> for LoopController {
    fn from(c: AnyController) -> Self {
        LoopController::BuiltIn(Box::new(c))
    }
}

/// A user's controller's step, its fault and a non-finite command reported with its label.
#[inline]
fn custom_step(
    label: &str,
    controller: &mut (dyn Controller + Send),
    t: Real,
    y: &State,
    r: &RefSample,
) -> Result<Vec2, ControllerFault> {
    let u = controller.step(t, y, r);
    let fault = |message: String| ControllerFault {
        t,
        controller: label.to_string(),
        message,
    };
    if let Some(m) = controller.fault() {
        return Err(fault(m.to_string()));
    }
    if let Some(i) = (0..2).find(|&i| !u[i].is_finite()) {
        return Err(fault(format!(
            "it returned a non-finite command u[{i}] = {}",
            u[i]
        )));
    }
    Ok(u)
}

/// The controller side of one closed loop: sensor model, reference, controller and
/// actuator chain of one scenario's controller.
#[derive(Debug)]
pub struct ControlPath {
    /// The offline sensor (ideal, or the simulated encoder with its model).
    pub sensor: Sensor,
    /// The encoder model used when a rig supplies counts.
    pub encoder_model: EncoderModel,
    /// q_d(t).
    pub reference: Reference,
    /// The controller: a built-in or a user's.
    pub controller: LoopController,
    /// Saturation and quantizers.
    pub actuator: ActuatorChain,
    /// c(t) of Eq. 28, recorded in traces.
    pub constraint: Constraint,
    /// The quantizer's level set, for the level channel of the wire protocol.
    pub codec: LevelCodec,
    /// Sample period Ts (s) of the controller.
    pub sample_period: Real,
    /// The dither of `[excitation]` added to `u_cmd` (zero without the section).
    pub excitation: Excitation,
}

impl ControlPath {
    /// The measurement offline: the scenario's sensor applied to the true state `x`.
    #[inline]
    pub fn measure_true(&mut self, x: &[Real; 4]) -> State {
        self.sensor.measure(x)
    }

    /// The measurement on a rig: encoder `counts` taken `periods` sample periods after the previous
    /// measurement (see [`EncoderModel::measure`]).
    #[inline]
    pub fn measure_counts(&mut self, counts: [i64; 2], periods: u32) -> State {
        self.encoder_model.measure(counts, periods)
    }

    /// The one control step at `t` for measurement `y`: the reference (the scenario's at
    /// `t`, or `reference` from a driver that computes `q_d` itself), the controller's
    /// `u_cmd` (its adaptive states advance by one sample period), the dither, `stage`, and
    /// the actuator chain. A non-finite measurement is reported before the controller
    /// runs, a non-finite `u_cmd` after it; neither reaches the actuator chain. A user's
    /// controller's fault or non-finite command is a [`StepError::Controller`].
    #[inline]
    pub fn step<S: CommandStage + ?Sized>(
        &mut self,
        t: Real,
        y: &State,
        reference: Option<&RefSample>,
        stage: &mut S,
    ) -> Result<Step, StepError> {
        // A measurement is checked where it enters: the controllers map non-finite values to
        // finite commands, which must not hide a broken sensor.
        let m = [y.q1[0], y.q1[1], y.q2[0], y.q2[1]];
        if let Some(i) = (0..4).find(|&i| !m[i].is_finite()) {
            return Err(NonFinite {
                t,
                variable: format!("measurement[{i}]"),
            }
            .into());
        }
        let r = match reference {
            Some(r) => *r,
            None => self.reference.sample(t),
        };
        let (u, diagnostics) = match &mut self.controller {
            LoopController::BuiltIn(c) => {
                let u = c.step(t, y, &r);
                if let Some(i) = (0..2).find(|&i| !u[i].is_finite()) {
                    return Err(NonFinite {
                        t,
                        variable: format!("u_cmd[{i}]"),
                    }
                    .into());
                }
                (u, c.diagnostics())
            }
            LoopController::Custom { label, controller } => {
                let u = custom_step(label, controller.as_mut(), t, y, &r)?;
                (u, controller.diagnostics())
            }
        };
        let c = diagnostics.c.unwrap_or_else(|| self.constraint.c(t));
        let u_cmd = self.excite(t, [u[0], u[1]]);
        let v_app = self.actuate(stage.apply(t, u_cmd));
        Ok(Step {
            r,
            c,
            u_cmd,
            v_app,
            diagnostics,
        })
    }

    /// A sample without a command (a stop ramp): `u` (the stage's voltage) through the
    /// actuator chain, with the reference and `c(t)` sampled as [`step`](Self::step) does.
    pub fn hold(&mut self, t: Real, u: [Real; 2]) -> Step {
        Step {
            r: self.reference.sample(t),
            c: self.constraint.c(t),
            u_cmd: u,
            v_app: self.actuate(u),
            diagnostics: self.controller.diagnostics(),
        }
    }

    /// The dither of the scenario's `[excitation]` added to `u`: `u + d(t)`; `u` itself
    /// (the same bits) without one.
    #[inline]
    fn excite(&self, t: Real, u: [Real; 2]) -> [Real; 2] {
        if self.excitation.is_none() {
            return u;
        }
        let d = self.excitation.at(t);
        [u[0] + d[0], u[1] + d[1]]
    }

    /// The actuator chain, `v_app = clamp(Q(clamp(u)))`.
    #[inline]
    fn actuate(&mut self, u: [Real; 2]) -> [Real; 2] {
        self.actuator.apply(u)
    }

    /// The quantizers' level indices after the last actuator-chain pass: what the
    /// level channel sends; `None` for a channel whose output is not a level (quantizer
    /// `none`).
    pub fn level_indices(&self) -> [Option<i64>; 2] {
        let q = self.actuator.quantizer_outputs();
        [self.codec.index_of(q[0]), self.codec.index_of(q[1])]
    }

    /// The controller's diagnostics after the last step.
    #[inline]
    pub fn diagnostics(&self) -> Diagnostics {
        self.controller.diagnostics()
    }

    /// Every internal state back to its start (controller, quantizers, sensor models).
    pub fn reset(&mut self) {
        self.controller.reset();
        self.actuator.reset();
        self.sensor.reset();
        self.encoder_model.reset();
    }
}
