//! `[safety]`: the limits the real-time runtime's supervisor enforces on a rig (`helictl
//! fly`). Offline runs ignore the section. Defaults are safe for the Quanser 2-DOF
//! helicopter: the helicopter rests nose-down on its stop at −40.5° (−0.707 rad), inside the
//! pitch limits, and a climb past 34° (0.6 rad) trips.

use helictl_core::Real;
use serde::{Deserialize, Serialize};

use super::ScenarioError;

/// `[safety]` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Clamp on the commanded voltages `[V_f, V_d]` (V) before the actuator chain; default
    /// the actuator's limits.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub v_max: Option<[Real; 2]>,
    /// Largest change of each commanded voltage per second (V/s).
    pub slew_rate: Real,
    /// Pitch range `[low, high]` (rad); a measured pitch outside it trips `safety:pitch`.
    pub pitch_limit: [Real; 2],
    /// Yaw range `[low, high]` (rad); outside it trips `safety:yaw`.
    pub yaw_limit: [Real; 2],
    /// Largest |θ̇|, |ψ̇| (rad/s) of the measured rates; beyond it trips `safety:rate`.
    pub rate_limit: [Real; 2],
    /// Consecutive sample periods without a measurement before the run stops `rig-lost`.
    pub max_lost: u32,
    /// Time over which the voltages ramp to 0 when the run stops (ms).
    pub ramp_ms: Real,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            v_max: None,
            slew_rate: 5000.0,
            pitch_limit: [-0.75, 0.6],
            yaw_limit: [-3.0, 3.0],
            rate_limit: [3.0, 6.0],
            max_lost: 50,
            ramp_ms: 200.0,
        }
    }
}

impl SafetyConfig {
    /// Every limit finite and ordered, rates and times positive; field names with their
    /// section (`safety.pitch_limit`).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let err = |field: &str, message: String| ScenarioError::Range {
            field: format!("safety.{field}"),
            message,
        };
        if let Some(v) = self.v_max
            && v.iter().any(|x| !(x.is_finite() && *x > 0.0))
        {
            return Err(err(
                "v_max",
                format!("{v:?} is out of range: each must be finite and > 0"),
            ));
        }
        for (name, v) in [("slew_rate", self.slew_rate), ("ramp_ms", self.ramp_ms)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(err(
                    name,
                    format!("{v} is out of range: must be finite and > 0"),
                ));
            }
        }
        for (name, r) in [
            ("pitch_limit", self.pitch_limit),
            ("yaw_limit", self.yaw_limit),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(err(
                    name,
                    format!("{r:?} is out of range: must be [low, high], finite, low < high"),
                ));
            }
        }
        if self.rate_limit.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(err(
                "rate_limit",
                format!(
                    "{:?} is out of range: each must be finite and > 0",
                    self.rate_limit
                ),
            ));
        }
        if self.max_lost == 0 {
            return Err(err("max_lost", "0 is out of range: must be >= 1".into()));
        }
        Ok(())
    }
}
