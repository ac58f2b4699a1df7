//! The one control path (SPEC §6 steps 1–3): measurement → reference → controller →
//! actuator chain, shared by the offline loop ([`helictl_sim::simulation`]), the real-time rig
//! runtime and the bindings, so that a number is computed in one place only.
//!
//! A step is three calls, so that a driver may put a stage of its own between the
//! controller and the actuator chain (the rig runtime's safety supervisor clamps and
//! slew-limits `u_cmd` there):
//!
//! 1. a measurement: [`ControlPath::measure_true`] (offline: the sensor of the scenario
//!    applied to the true state) or [`ControlPath::measure_counts`] (a rig's encoder counts
//!    through the same [`EncoderModel`] the offline encoder sensor uses);
//! 2. [`ControlPath::command`]: the reference at `t_k` and `u_cmd` from the controller,
//!    which advances its adaptive states by one sample period; a non-finite `u_cmd` is an
//!    error naming the channel;
//! 3. [`ControlPath::actuate`]: `v_app = clamp(Q(clamp(u)))` (Eq. 8, SPEC §2).
//!
//! Between 2 and 3 sits the optional dither of the scenario's `[excitation]`
//! ([`ControlPath::excite`]: `u = u_cmd + d(t_k)`, for identification records); without
//! one it returns `u_cmd` unchanged, bit for bit.
//!
//! [`ControlPath::step_true`] is the offline composition of the three (with the dither).

use helictl_core::constraint::Constraint;
use helictl_core::controller::{AnyController, Controller, Diagnostics};
use helictl_core::plant::State;
use helictl_core::quantizer::{ActuatorChain, LevelCodec};
use helictl_core::reference::{RefSample, Reference};
use helictl_core::{Real, Vec2};

use crate::excitation::Excitation;
use crate::sensor::{EncoderModel, Sensor};

/// A non-finite controller output: which channel of `u_cmd` (0: V_f, 1: V_d).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFiniteCommand {
    /// The channel index (of `u_cmd`, or of the measurement `[θ, ψ, θ̇, ψ̇]`).
    pub channel: usize,
    /// Whether the measurement, not the command, was non-finite.
    pub in_measurement: bool,
}

impl NonFiniteCommand {
    /// `u_cmd[i]` or `measurement[i]`, the variable's name in traces and errors.
    pub fn variable(&self) -> String {
        let what = if self.in_measurement {
            "measurement"
        } else {
            "u_cmd"
        };
        format!("{what}[{}]", self.channel)
    }
}

/// The controller's output at one sample, before the actuator chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The reference sample at `t_k`.
    pub r: RefSample,
    /// `u_cmd` (V), finite.
    pub u_cmd: Vec2,
    /// The bound `c(t_k)` of Eq. 28, as a trace records it: the controller's own value
    /// ([`Diagnostics::c`], bitwise [`Constraint::c`]) where its step evaluated one, so that
    /// `e^(−ρt)` is taken once per sample; otherwise (open loop) `Constraint::c(t_k)`.
    pub c: Real,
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
    /// Step 1 offline: the scenario's sensor applied to the true state `x`.
    #[inline]
    pub fn measure_true(&mut self, x: &[Real; 4]) -> State {
        self.sensor.measure(x)
    }

    /// Step 1 on a rig: encoder `counts` taken `periods` sample periods after the previous
    /// measurement (see [`EncoderModel::measure`]).
    #[inline]
    pub fn measure_counts(&mut self, counts: [i64; 2], periods: u32) -> State {
        self.encoder_model.measure(counts, periods)
    }

    /// Step 2: the reference at `t` and the controller's `u_cmd` for measurement `y`
    /// ([`command_with_reference`](Self::command_with_reference) with the scenario's
    /// reference sampled at `t`).
    #[inline]
    pub fn command(&mut self, t: Real, y: &State) -> Result<Command, NonFiniteCommand> {
        let r = self.reference.sample(t);
        self.command_with_reference(t, y, &r)
    }

    /// Step 2 with a reference sample supplied by the driver (a rig or a binding that
    /// computes `q_d` and its derivatives itself): the controller's `u_cmd` for measurement
    /// `y` and reference `r` at `t`; a non-finite `u_cmd` is an error naming the channel.
    /// [`command`](Self::command) is this call with the scenario's reference.
    #[inline]
    pub fn command_with_reference(
        &mut self,
        t: Real,
        y: &State,
        r: &RefSample,
    ) -> Result<Command, NonFiniteCommand> {
        // A measurement is checked where it enters: the controllers map non-finite values to
        // finite commands, which must not hide a broken sensor.
        let m = [y.q1[0], y.q1[1], y.q2[0], y.q2[1]];
        if let Some(channel) = (0..4).find(|&i| !m[i].is_finite()) {
            return Err(NonFiniteCommand {
                channel,
                in_measurement: true,
            });
        }
        let u = self.controller.step(t, y, r);
        if let Some(channel) = (0..2).find(|&i| !u[i].is_finite()) {
            return Err(NonFiniteCommand {
                channel,
                in_measurement: false,
            });
        }
        let c = self
            .controller
            .diagnostics()
            .c
            .unwrap_or_else(|| self.constraint.c(t));
        Ok(Command { r: *r, u_cmd: u, c })
    }

    /// The stage between steps 2 and 3: `u_cmd + d(t)` with the dither `d` of the
    /// scenario's `[excitation]`; `u` itself (the same bits) without one.
    #[inline]
    pub fn excite(&self, t: Real, u: [Real; 2]) -> [Real; 2] {
        if self.excitation.is_none() {
            return u;
        }
        let d = self.excitation.at(t);
        [u[0] + d[0], u[1] + d[1]]
    }

    /// Step 3: the actuator chain, `v_app = clamp(Q(clamp(u)))`.
    #[inline]
    pub fn actuate(&mut self, u: [Real; 2]) -> [Real; 2] {
        self.actuator.apply(u)
    }

    /// The quantizers' level indices after the last [`actuate`](Self::actuate): what the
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

    /// Steps 1–3 offline, from the true state `x` at `t`: measurement, command, dither,
    /// `v_app`. The returned command's `u_cmd` is what entered the actuator chain (the
    /// controller's output plus the dither, if any).
    #[inline]
    pub fn step_true(
        &mut self,
        t: Real,
        x: &[Real; 4],
    ) -> Result<(Command, [Real; 2]), NonFiniteCommand> {
        let y = self.measure_true(x);
        let mut c = self.command(t, &y)?;
        let u = self.excite(t, [c.u_cmd[0], c.u_cmd[1]]);
        c.u_cmd = Vec2::new(u[0], u[1]);
        let v = self.actuate(u);
        Ok((c, v))
    }

    /// Every internal state back to its start (controller, quantizers, sensor models).
    pub fn reset(&mut self) {
        self.controller.reset();
        self.actuator.reset();
        self.sensor.reset();
        self.encoder_model.reset();
    }
}
