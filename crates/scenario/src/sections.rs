//! The sections of a scenario file (SPEC §9) other than `[[controller]]`, `[reference]`,
//! `[constraint]`, `[quantizer]` and `[sensor]`, whose types live beside the code that uses
//! them.

use helictl_core::Real;
use helictl_core::plant::PlantScale;
use helictl_core::plant::{PlantParams, PlantPreset};
use serde::{Deserialize, Serialize};
use toml::Table;

use helictl_control::uncertainty::Disturbance;

/// Integrator choice (`sim.integrator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// Classic RK4 with `substeps` per sample.
    #[default]
    Rk4,
    /// Adaptive Dormand–Prince 5(4) restarted at each sample.
    Dopri5,
}

/// `[sim]`: time base and integrator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Simulated time (s).
    pub duration: Real,
    /// Controller period Ts (s); inputs are held over it (ZOH).
    pub sample_period: Real,
    /// `rk4` or `dopri5`.
    pub integrator: IntegratorKind,
    /// RK4 steps per sample period.
    pub substeps: u32,
    /// Dormand–Prince relative tolerance.
    pub rtol: Real,
    /// Dormand–Prince absolute tolerance.
    pub atol: Real,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            duration: 20.0,
            sample_period: 0.001,
            integrator: IntegratorKind::Rk4,
            substeps: 1,
            rtol: 1e-8,
            atol: 1e-10,
        }
    }
}

impl SimConfig {
    /// Number of samples N = round(duration / sample_period).
    pub fn samples(&self) -> usize {
        (self.duration / self.sample_period).round() as usize
    }
}

macro_rules! define_plant_config {
    (
        scaled { $( $f:ident : $name:literal, $bound:ident, $unit:literal, $doc:literal; )* }
        fixed { $( $x:ident : $xname:literal, $xbound:ident, $xunit:literal, $xdoc:literal
                   default $xdefault:literal; )* }
    ) => {
        /// `[plant]`: the controller's nominal model, a preset with optional per-field
        /// overrides (the fields of [`PlantParams`], listed once in
        /// [`helictl_core::plant_fields!`]).
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct PlantConfig {
            /// `paper` or `quanser`.
            #[serde(default = "default_preset")]
            pub preset: PlantPreset,
            $(
                #[doc = concat!("Override of the preset's `", $name, "` (", $unit, ").")]
                #[serde(rename = $name, default, skip_serializing_if = "Option::is_none")]
                pub $f: Option<Real>,
            )*
            $(
                #[doc = concat!("Override of the preset's `", $xname, "` (", $xunit, ").")]
                #[serde(rename = $xname, default, skip_serializing_if = "Option::is_none")]
                pub $x: Option<Real>,
            )*
        }

        impl Default for PlantConfig {
            fn default() -> Self {
                PlantConfig {
                    preset: PlantPreset::Paper,
                    $( $f: None, )*
                    $( $x: None, )*
                }
            }
        }

        impl PlantConfig {
            /// The preset with the overrides applied.
            pub fn params(&self) -> PlantParams {
                let p = self.preset.params();
                PlantParams {
                    $( $f: self.$f.unwrap_or(p.$f), )*
                    $( $x: self.$x.unwrap_or(p.$x), )*
                }
            }
            /// Every field written out (the resolved form).
            pub fn resolved(&self) -> PlantConfig {
                let p = self.params();
                PlantConfig {
                    preset: self.preset,
                    $( $f: Some(p.$f), )*
                    $( $x: Some(p.$x), )*
                }
            }
        }
    };
}

helictl_core::plant_fields!(define_plant_config);

fn default_preset() -> PlantPreset {
    PlantPreset::Paper
}

/// `[true_plant]`: how the simulated plant differs from the nominal model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TruePlantConfig {
    /// Per-parameter factors (1 = nominal).
    pub scale: PlantScale,
    /// Additive disturbance acceleration.
    pub disturbance: Disturbance,
}

/// `[initial]`: the true initial state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// `[θ, ψ]` (rad).
    pub q1: [Real; 2],
    /// `[θ̇, ψ̇]` (rad/s).
    pub q2: [Real; 2],
}

impl Initial {
    /// The state `[θ, ψ, θ̇, ψ̇]`.
    pub fn to_array(&self) -> [Real; 4] {
        [self.q1[0], self.q1[1], self.q2[0], self.q2[1]]
    }
}

impl Default for Initial {
    fn default() -> Self {
        Initial {
            q1: [0.01, 0.01],
            q2: [0.01, 0.01],
        }
    }
}

/// `[actuator]`: voltage limits (default: the plant preset's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// `[V_f max, V_d max]` (V).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub v_max: Option<[Real; 2]>,
}

/// `[metrics]`: settings of the summary metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSettings {
    /// Settling band on |z1_i| (rad).
    pub settle_band: Real,
}

impl Default for MetricsSettings {
    fn default() -> Self {
        MetricsSettings { settle_band: 0.005 }
    }
}

/// One `[[case]]`: a named set of overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Name (directory name of its runs).
    pub name: String,
    /// `"key.path" = value` overrides, as for `--set`.
    #[serde(default)]
    pub set: Table,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `[reference]` keys left out take the paper's values: a sine of amplitudes
    /// (π/18, π/12) rad at 1 rad/s with no phase or offset, and a step of 1 s rise.
    #[test]
    fn reference_keys_left_out_are_the_papers() {
        use helictl_core::reference::Reference;
        let sine: Reference = toml::from_str("kind = \"sine\"").unwrap();
        assert_eq!(sine, Reference::default());
        let Reference::Sine {
            amplitude, omega, ..
        } = sine
        else {
            unreachable!()
        };
        assert_eq!(
            amplitude,
            [std::f64::consts::PI / 18.0, std::f64::consts::PI / 12.0]
        );
        assert_eq!(omega, [1.0, 1.0]);
        let step: Reference = toml::from_str("kind = \"step\"\nfinal = [0.1, 0.2]").unwrap();
        assert_eq!(
            step,
            Reference::Step {
                initial: [0.0, 0.0],
                final_value: [0.1, 0.2],
                time: 0.0,
                rise: 1.0
            }
        );
    }

    /// `[plant]` has a key for every parameter of the one list, in its order, and no other.
    #[test]
    fn plant_config_has_every_parameter() {
        let resolved = toml::Value::try_from(PlantConfig::default().resolved()).unwrap();
        let keys: Vec<&str> = resolved
            .as_table()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut expected = vec!["preset"];
        expected.extend(PlantParams::FIELDS.iter().map(|f| f.name));
        let (mut a, mut b) = (keys.clone(), expected.clone());
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b);
        assert_eq!(PlantConfig::default().params(), PlantParams::paper());
        let m = PlantConfig {
            m: Some(2.0),
            ..PlantConfig::default()
        };
        assert_eq!(m.params().m, 2.0);
        assert_eq!(m.resolved().params(), m.params());
    }
}
