//! `[rig.quanser]`: how a Quanser HIL card is wired to the helicopter (`helictl fly --rig
//! quanser://CARD_TYPE/ID`, docs/quanser.md). Offline runs and the other rigs ignore the
//! section. Defaults are the Quanser 2-DOF helicopter on channels 0 and 1.

use helictl_core::Real;
use serde::{Deserialize, Serialize};

use super::ScenarioError;

/// `[rig]`: settings of particular rigs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RigConfig {
    /// `[rig.quanser]`, if the scenario has it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quanser: Option<QuanserConfig>,
}

/// Who paces a flight on a Quanser card (`rig.quanser.pacing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum QuanserPacing {
    /// A hardware-timed encoder reader task on the card's clock 0 (`hil_task_read_encoder`
    /// blocks until the next sample).
    #[default]
    Rig,
    /// The host's monotonic clock; the encoders are read on demand (`hil_read_encoder`).
    Host,
}

/// `[rig.quanser]`: the channel map and scaling of a Quanser HIL card, pitch (θ) first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuanserConfig {
    /// Encoder input channels of `[θ, ψ]`.
    pub encoder_channels: [u32; 2],
    /// Analog output channels of `[V_f, V_d]` (the front and back motor amplifier inputs).
    pub analog_channels: [u32; 2],
    /// Counts per revolution of `[θ, ψ]` as the card counts them (quadrature included).
    pub counts_per_rev: [u32; 2],
    /// +1 where the counts grow with the angle, −1 where they fall:
    /// `angle = sign · 2π · counts / counts_per_rev + angle_at_zero`.
    pub encoder_sign: [i32; 2],
    /// The angles where the counters are zeroed, when the card is opened (rad); default
    /// `initial.q1` (pitch resting on its stop).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle_at_zero: Option<[Real; 2]>,
    /// Amplifier gain per channel: the card writes `V / volts_per_output`.
    pub volts_per_output: [Real; 2],
    /// The card's watchdog timeout (s): without a reload for this long its outputs go to 0 V.
    pub watchdog_s: Real,
    /// `rig` (the card's clock, default) or `host`.
    pub pacing: QuanserPacing,
}

impl Default for QuanserConfig {
    fn default() -> Self {
        QuanserConfig {
            encoder_channels: [0, 1],
            analog_channels: [0, 1],
            counts_per_rev: [4096, 8192],
            encoder_sign: [1, 1],
            angle_at_zero: None,
            volts_per_output: [1.0, 1.0],
            watchdog_s: 0.05,
            pacing: QuanserPacing::Rig,
        }
    }
}

/// The longest watchdog timeout accepted (s): past it a stalled flight would drive the
/// motors for longer than anyone would want.
pub const MAX_WATCHDOG_S: Real = 10.0;

impl QuanserConfig {
    /// The settings with `angle_at_zero` resolved (`initial_q1` when not given).
    pub fn resolved(&self, initial_q1: [Real; 2]) -> QuanserConfig {
        QuanserConfig {
            angle_at_zero: Some(self.angle_at_zero.unwrap_or(initial_q1)),
            ..*self
        }
    }

    /// Every key in range for a loop sampled every `sample_period` seconds; errors name
    /// the key (`rig.quanser.watchdog_s`), its value and what is valid.
    pub fn validate(&self, sample_period: Real) -> Result<(), ScenarioError> {
        let err = |field: &str, message: String| ScenarioError::Range {
            field: format!("rig.quanser.{field}"),
            message,
        };
        for (name, ch) in [
            ("encoder_channels", self.encoder_channels),
            ("analog_channels", self.analog_channels),
        ] {
            if ch[0] == ch[1] {
                return Err(err(
                    name,
                    format!(
                        "{ch:?} names channel {} twice: the two axes need two distinct channels",
                        ch[0]
                    ),
                ));
            }
        }
        if self.counts_per_rev.contains(&0) {
            return Err(err(
                "counts_per_rev",
                format!(
                    "{:?} is out of range: each must be >= 1",
                    self.counts_per_rev
                ),
            ));
        }
        if self.encoder_sign.iter().any(|s| *s != 1 && *s != -1) {
            return Err(err(
                "encoder_sign",
                format!(
                    "{:?} is out of range: each must be 1 or -1",
                    self.encoder_sign
                ),
            ));
        }
        if let Some(a) = self.angle_at_zero
            && a.iter().any(|x| !(x.is_finite() && x.abs() <= 1e3))
        {
            return Err(err(
                "angle_at_zero",
                format!("{a:?} is out of range: each must be finite, within ±1000 rad"),
            ));
        }
        if self
            .volts_per_output
            .iter()
            .any(|g| !(g.is_finite() && *g != 0.0))
        {
            return Err(err(
                "volts_per_output",
                format!(
                    "{:?} is out of range: each must be finite and nonzero",
                    self.volts_per_output
                ),
            ));
        }
        let w = self.watchdog_s;
        if !(w.is_finite() && w > sample_period && w <= MAX_WATCHDOG_S) {
            return Err(err(
                "watchdog_s",
                format!(
                    "{w} is out of range: must be longer than a sample period (sim.sample_period = {sample_period} s) and at most {MAX_WATCHDOG_S} s"
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scenario;

    fn with(section: &str) -> Result<Scenario, ScenarioError> {
        let text = format!("[[controller]]\nkind = \"pd\"\n[rig.quanser]\n{section}\n");
        let s = Scenario::from_toml(&text, "t", &[])?;
        s.validate()?;
        Ok(s)
    }

    #[test]
    fn the_issues_example_section_parses_with_its_defaults() {
        let s = with(
            "encoder_channels = [0, 1]\nanalog_channels = [0, 1]\ncounts_per_rev = [4096, 8192]\n\
             encoder_sign = [1, 1]\nangle_at_zero = [-0.7068, 0.0]\nvolts_per_output = [1.0, 1.0]\n\
             watchdog_s = 0.05",
        )
        .unwrap();
        let q = s.rig.quanser.unwrap();
        assert_eq!(
            QuanserConfig {
                angle_at_zero: None,
                ..q
            },
            QuanserConfig::default()
        );
        assert_eq!(q.angle_at_zero, Some([-0.7068, 0.0]));
        // angle_at_zero defaults to initial.q1
        let s = with("watchdog_s = 0.1").unwrap();
        assert_eq!(s.quanser().angle_at_zero, Some(s.initial.q1));
        assert_eq!(s.quanser().watchdog_s, 0.1);
    }

    #[test]
    fn each_bad_value_is_named_with_its_key() {
        for (text, field, says) in [
            (
                "encoder_channels = [2, 2]",
                "rig.quanser.encoder_channels",
                "twice",
            ),
            (
                "analog_channels = [1, 1]",
                "rig.quanser.analog_channels",
                "twice",
            ),
            (
                "counts_per_rev = [0, 8192]",
                "rig.quanser.counts_per_rev",
                ">= 1",
            ),
            (
                "encoder_sign = [1, 2]",
                "rig.quanser.encoder_sign",
                "1 or -1",
            ),
            (
                "encoder_sign = [0, 1]",
                "rig.quanser.encoder_sign",
                "1 or -1",
            ),
            (
                "angle_at_zero = [nan, 0.0]",
                "rig.quanser.angle_at_zero",
                "finite",
            ),
            (
                "volts_per_output = [0.0, 1.0]",
                "rig.quanser.volts_per_output",
                "nonzero",
            ),
            (
                "volts_per_output = [inf, 1.0]",
                "rig.quanser.volts_per_output",
                "finite",
            ),
            (
                "watchdog_s = 0.0",
                "rig.quanser.watchdog_s",
                "sample period",
            ),
            (
                "watchdog_s = 0.001",
                "rig.quanser.watchdog_s",
                "sample period",
            ),
            ("watchdog_s = 11.0", "rig.quanser.watchdog_s", "at most"),
        ] {
            let e = with(text).unwrap_err();
            assert_eq!(e.field().as_deref(), Some(field), "{text}: {e}");
            assert!(e.to_string().contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn unknown_keys_wrong_lengths_and_types_are_rejected_by_name() {
        for (text, names) in [
            ("watchdog = 0.05", "watchdog"),
            ("encoder_channels = [0, 1, 2]", "encoder_channels"),
            ("counts_per_rev = [-1, 8192]", "counts_per_rev"),
            ("pacing = \"fast\"", "pacing"),
        ] {
            let e = with(text).unwrap_err();
            assert!(e.to_string().contains(names), "{text}: {e}");
        }
        let e = Scenario::from_toml("[rig.other]\nx = 1\n", "t", &[]).unwrap_err();
        assert!(e.to_string().contains("other"), "{e}");
    }

    #[test]
    fn the_section_round_trips_resolved_and_is_absent_when_absent() {
        let s = with("encoder_sign = [-1, 1]\npacing = \"host\"").unwrap();
        let text = s.to_resolved_toml();
        assert!(text.contains("[rig.quanser]"), "{text}");
        let back = Scenario::from_toml(&text, "resolved", &[]).unwrap();
        assert_eq!(back.to_resolved_toml(), text);
        assert_eq!(back.rig.quanser, Some(s.quanser()));
        assert_eq!(back.quanser().pacing, QuanserPacing::Host);
        let plain = Scenario::from_toml("[[controller]]\nkind = \"pd\"\n", "t", &[]).unwrap();
        assert!(!plain.to_resolved_toml().contains("rig"));
        assert_eq!(
            plain.quanser(),
            QuanserConfig::default().resolved(plain.initial.q1)
        );
    }
}
