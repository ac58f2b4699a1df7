//! The safety supervisor of `helictl fly`: it sits between the controller and the actuator
//! chain, clamps and slew-limits the commanded voltages, trips on the measured angles and
//! rates, and ramps the voltages to 0 when the run stops, for whatever reason.
//!
//! States: disarmed → armed → stopping (the ramp) → stopped. Arming needs 0 V commanded
//! (the runtime commands 0 V first), so a rig never jumps from rest to a voltage.

use helictl_core::Real;
use helictl_core::plant::State;
use helictl_scenario::SafetyConfig;

/// The supervisor's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorState {
    /// Outputs held at 0 V.
    Disarmed,
    /// The controller's commands pass (clamped and slew-limited).
    Armed,
    /// The voltages ramp to 0.
    Stopping,
    /// The ramp is over: 0 V.
    Stopped,
}

/// A limit that tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trip {
    /// `safety.pitch_limit`.
    Pitch,
    /// `safety.yaw_limit`.
    Yaw,
    /// `safety.rate_limit`.
    Rate,
}

impl Trip {
    /// The limit's name in stop reasons (`safety:pitch`).
    pub fn name(self) -> &'static str {
        match self {
            Trip::Pitch => "pitch",
            Trip::Yaw => "yaw",
            Trip::Rate => "rate",
        }
    }
}

/// Why arming was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// The last command was not 0 V.
    #[error("arming needs 0 V commanded, the last command was {0:?} V")]
    NotZero([Real; 2]),
    /// The rig is outside a limit already.
    #[error(
        "the rig is outside safety.{limit}_limit before arming: {what}; move it inside or widen the limit"
    )]
    Outside {
        /// The limit.
        limit: &'static str,
        /// The measured value and the limit.
        what: String,
    },
}

/// How much the supervisor changed the controller's commands while armed
/// (`summary.json` → `supervisor`): samples where the clamp or the slew limit changed the
/// command, and the largest change of one channel's command (V).
pub type Changes = helictl_control::path::StageChanges;

/// The supervisor (see the module docs).
#[derive(Debug, Clone)]
pub struct Supervisor {
    changes: Changes,
    cfg: SafetyConfig,
    v_max: [Real; 2],
    max_step: Real,
    ramp_steps: u32,
    state: SupervisorState,
    last: [Real; 2],
    ramp_from: [Real; 2],
    ramp_k: u32,
}

impl Supervisor {
    /// A disarmed supervisor with `cfg`'s limits, `v_max` the actuator's limits (used when
    /// `cfg.v_max` is unset) and `sample_period` the loop period (s).
    pub fn new(cfg: &SafetyConfig, v_max: [Real; 2], sample_period: Real) -> Self {
        let v = cfg.v_max.unwrap_or(v_max);
        Supervisor {
            changes: Changes::default(),
            cfg: *cfg,
            v_max: [v[0].min(v_max[0]), v[1].min(v_max[1])],
            max_step: cfg.slew_rate * sample_period,
            ramp_steps: ((cfg.ramp_ms * 1e-3 / sample_period).ceil() as u32).max(1),
            state: SupervisorState::Disarmed,
            last: [0.0; 2],
            ramp_from: [0.0; 2],
            ramp_k: 0,
        }
    }

    /// The state.
    pub fn state(&self) -> SupervisorState {
        self.state
    }

    /// How much the clamp and the slew limit changed the commands so far.
    pub fn changes(&self) -> Changes {
        self.changes
    }

    /// Samples the stop ramp takes.
    pub fn ramp_steps(&self) -> u32 {
        self.ramp_steps
    }

    /// The limit the measurement `y` violates, if any (pitch, then yaw, then rates).
    pub fn check(&self, y: &State) -> Option<Trip> {
        let c = &self.cfg;
        let outside = |v: Real, r: [Real; 2]| !(v >= r[0] && v <= r[1]);
        if outside(y.q1[0], c.pitch_limit) {
            Some(Trip::Pitch)
        } else if outside(y.q1[1], c.yaw_limit) {
            Some(Trip::Yaw)
        } else if !(y.q2[0].abs() <= c.rate_limit[0] && y.q2[1].abs() <= c.rate_limit[1]) {
            Some(Trip::Rate)
        } else {
            None
        }
    }

    /// Arms, if the last command was 0 V and `y` is inside every limit.
    pub fn arm(&mut self, y: &State) -> Result<(), ArmError> {
        if self.last != [0.0; 2] {
            return Err(ArmError::NotZero(self.last));
        }
        if let Some(t) = self.check(y) {
            let what = match t {
                Trip::Pitch => {
                    format!("pitch {:.4} rad, limit {:?}", y.q1[0], self.cfg.pitch_limit)
                }
                Trip::Yaw => format!("yaw {:.4} rad, limit {:?}", y.q1[1], self.cfg.yaw_limit),
                Trip::Rate => format!(
                    "rates [{:.4}, {:.4}] rad/s, limit {:?}",
                    y.q2[0], y.q2[1], self.cfg.rate_limit
                ),
            };
            return Err(ArmError::Outside {
                limit: t.name(),
                what,
            });
        }
        self.state = SupervisorState::Armed;
        Ok(())
    }

    /// The command to pass to the actuator chain for the controller's `u_cmd`: clamped to
    /// the limits and moved at most `slew_rate · Ts` from the last command. Outside the armed
    /// state the controller has no say: disarmed gives 0 V, stopping the ramp.
    pub fn filter(&mut self, u_cmd: [Real; 2]) -> [Real; 2] {
        let u = match self.state {
            SupervisorState::Armed => {
                let u: [Real; 2] = core::array::from_fn(|i| {
                    let v = u_cmd[i].clamp(-self.v_max[i], self.v_max[i]);
                    v.clamp(self.last[i] - self.max_step, self.last[i] + self.max_step)
                });
                let change = (u[0] - u_cmd[0]).abs().max((u[1] - u_cmd[1]).abs());
                if change > 0.0 {
                    self.changes.samples += 1;
                    self.changes.largest = self.changes.largest.max(change);
                }
                u
            }
            SupervisorState::Stopping => return self.ramp(),
            SupervisorState::Disarmed | SupervisorState::Stopped => [0.0; 2],
        };
        self.last = u;
        u
    }

    /// Starts the ramp to 0 V from the last command (a second call changes nothing).
    pub fn begin_stop(&mut self) {
        match self.state {
            SupervisorState::Armed => {
                self.state = SupervisorState::Stopping;
                self.ramp_from = self.last;
                self.ramp_k = 0;
            }
            SupervisorState::Disarmed => self.state = SupervisorState::Stopped,
            SupervisorState::Stopping | SupervisorState::Stopped => {}
        }
    }

    /// Stops at once, without a ramp: for a rig whose outputs are at 0 V already (its
    /// watchdog expired) and that refuses commands.
    pub fn halt(&mut self) {
        self.state = SupervisorState::Stopped;
        self.last = [0.0; 2];
    }

    /// The next ramp command: linear from the last command to exactly 0 V over
    /// `safety.ramp_ms`, then 0 V and the stopped state.
    pub fn ramp(&mut self) -> [Real; 2] {
        if self.state != SupervisorState::Stopping {
            self.last = [0.0; 2];
            return self.last;
        }
        self.ramp_k += 1;
        let left = self.ramp_steps.saturating_sub(self.ramp_k);
        let f = Real::from(left) / Real::from(self.ramp_steps);
        self.last = [self.ramp_from[0] * f, self.ramp_from[1] * f];
        if left == 0 {
            self.last = [0.0; 2];
            self.state = SupervisorState::Stopped;
        }
        self.last
    }
}

/// The supervisor as the control step's stage (SPEC §6 step 3): the command is clamped and
/// slew-limited ([`Supervisor::filter`]) before the actuator chain.
impl helictl_control::path::CommandStage for Supervisor {
    #[inline]
    fn apply(&mut self, _t: Real, u: [Real; 2]) -> [Real; 2] {
        self.filter(u)
    }

    fn changes(&self) -> Option<Changes> {
        Some(self.changes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use helictl_core::Vec2;

    fn state(q1: [Real; 2], q2: [Real; 2]) -> State {
        State {
            q1: Vec2::new(q1[0], q1[1]),
            q2: Vec2::new(q2[0], q2[1]),
        }
    }

    fn armed() -> Supervisor {
        let mut s = Supervisor::new(&SafetyConfig::default(), [24.0, 24.0], 1e-3);
        s.arm(&state([0.0; 2], [0.0; 2])).unwrap();
        s
    }

    #[test]
    fn disarmed_outputs_zero_and_arming_needs_zero_and_limits() {
        let mut s = Supervisor::new(&SafetyConfig::default(), [24.0, 24.0], 1e-3);
        assert_eq!(s.filter([10.0, -3.0]), [0.0, 0.0]);
        let err = s.arm(&state([0.65, 0.0], [0.0; 2])).unwrap_err();
        assert!(err.to_string().contains("pitch_limit"), "{err}");
        s.arm(&state([-0.7, 0.0], [0.0; 2])).unwrap();
        assert_eq!(s.state(), SupervisorState::Armed);
    }

    #[test]
    fn commands_are_clamped_and_slew_limited() {
        let mut s = armed();
        // 5000 V/s at 1 kHz: 5 V per sample.
        assert_eq!(s.filter([100.0, -100.0]), [5.0, -5.0]);
        assert_eq!(s.filter([100.0, -100.0]), [10.0, -10.0]);
        for _ in 0..10 {
            s.filter([100.0, -100.0]);
        }
        assert_eq!(s.filter([100.0, -100.0]), [24.0, -24.0]);
        assert_eq!(s.filter([23.0, -24.0]), [23.0, -24.0]);
    }

    #[test]
    fn the_ramp_reaches_exactly_zero_in_ramp_ms_and_stays() {
        let mut s = armed();
        for _ in 0..5 {
            s.filter([20.0, -8.0]);
        }
        s.begin_stop();
        let n = s.ramp_steps();
        assert_eq!(n, 200);
        let mut prev: [Real; 2] = [20.0, -8.0];
        for k in 1..=n {
            let v = s.filter([24.0, 24.0]);
            assert!(
                v[0].abs() <= prev[0].abs() && v[1].abs() <= prev[1].abs(),
                "{k}: {v:?}"
            );
            prev = v;
        }
        assert_eq!(prev, [0.0, 0.0]);
        assert_eq!(s.state(), SupervisorState::Stopped);
        assert_eq!(s.filter([24.0, 24.0]), [0.0, 0.0]);
    }

    #[test]
    fn trips_name_their_limit() {
        let s = armed();
        assert_eq!(s.check(&state([0.61, 0.0], [0.0; 2])), Some(Trip::Pitch));
        assert_eq!(s.check(&state([0.0, -3.1], [0.0; 2])), Some(Trip::Yaw));
        assert_eq!(s.check(&state([0.0, 0.0], [0.0, 6.5])), Some(Trip::Rate));
        assert_eq!(
            s.check(&state([f64::NAN, 0.0], [0.0; 2])),
            Some(Trip::Pitch)
        );
        assert_eq!(s.check(&state([0.1, 0.2], [1.0, -1.0])), None);
    }
}
