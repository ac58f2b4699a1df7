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
//! Where no command is computed at a sample (a flight's stop ramp), [`ControlPath::hold`]
//! sends the stage's voltage through the actuator chain and samples the reference and c(t)
//! as a step does.

use helictl_core::Real;
use helictl_core::constraint::Constraint;
use helictl_core::controller::{AnyController, Controller, Diagnostics};
use helictl_core::plant::State;
use helictl_core::quantizer::{ActuatorChain, LevelCodec};
use helictl_core::reference::{RefSample, Reference};

use crate::ending::NonFinite;
use crate::excitation::Excitation;
use crate::sensor::{EncoderModel, Sensor};

/// The stage between the controller's command and the actuator chain (SPEC §6 step 3):
/// the rig's safety supervisor; offline, [`Unchanged`].
pub trait CommandStage {
    /// The command the actuator chain receives at `t` in place of `u` (the controller's
    /// command plus the dither), V.
    fn apply(&mut self, t: Real, u: [Real; 2]) -> [Real; 2];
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

/// The controller side of one closed loop: sensor model, reference, controller and
/// actuator chain of one scenario's controller.
#[derive(Debug, Clone)]
pub struct ControlPath {
    /// The offline sensor (ideal, or the simulated encoder with its model).
    pub sensor: Sensor,
    /// The encoder model used when a rig supplies counts.
    pub encoder_model: EncoderModel,
    /// q_d(t).
    pub reference: Reference,
    /// The controller (boxed: the NN controllers hold fixed-size buffers).
    pub controller: Box<AnyController>,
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
    /// runs, a non-finite `u_cmd` after it; neither reaches the actuator chain.
    #[inline]
    pub fn step<S: CommandStage + ?Sized>(
        &mut self,
        t: Real,
        y: &State,
        reference: Option<&RefSample>,
        stage: &mut S,
    ) -> Result<Step, NonFinite> {
        // A measurement is checked where it enters: the controllers map non-finite values to
        // finite commands, which must not hide a broken sensor.
        let m = [y.q1[0], y.q1[1], y.q2[0], y.q2[1]];
        if let Some(i) = (0..4).find(|&i| !m[i].is_finite()) {
            return Err(NonFinite {
                t,
                variable: format!("measurement[{i}]"),
            });
        }
        let r = match reference {
            Some(r) => *r,
            None => self.reference.sample(t),
        };
        let u = self.controller.step(t, y, &r);
        if let Some(i) = (0..2).find(|&i| !u[i].is_finite()) {
            return Err(NonFinite {
                t,
                variable: format!("u_cmd[{i}]"),
            });
        }
        let diagnostics = self.controller.diagnostics();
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

    /// The quantizers' level indices after the last `actuate`: what the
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
