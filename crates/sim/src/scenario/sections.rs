//! The sections of a scenario file (SPEC §9) other than `[[controller]]`, `[reference]`,
//! `[constraint]`, `[quantizer]` and `[sensor]`, whose types live beside the code that uses
//! them.

use helictl_core::Real;
use helictl_core::controller::ControllerParams;
use helictl_core::plant::PlantScale;
use helictl_core::plant::{PlantParams, PlantPreset};
use serde::{Deserialize, Serialize};
use toml::Table;

use crate::uncertainty::Disturbance;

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
            substeps: 4,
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

/// `[plant]`: the controller's nominal model, a preset with optional per-field overrides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PlantConfig {
    /// `paper` or `quanser`.
    #[serde(default = "default_preset")]
    pub preset: PlantPreset,
    #[serde(rename = "J_f", default, skip_serializing_if = "Option::is_none")]
    pub j_f: Option<Real>,
    #[serde(rename = "J_d", default, skip_serializing_if = "Option::is_none")]
    pub j_d: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub l: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub m: Option<Real>,
    #[serde(rename = "D_f", default, skip_serializing_if = "Option::is_none")]
    pub d_f: Option<Real>,
    #[serde(rename = "D_d", default, skip_serializing_if = "Option::is_none")]
    pub d_d: Option<Real>,
    #[serde(rename = "K_pp", default, skip_serializing_if = "Option::is_none")]
    pub k_pp: Option<Real>,
    #[serde(rename = "K_py", default, skip_serializing_if = "Option::is_none")]
    pub k_py: Option<Real>,
    #[serde(rename = "K_yp", default, skip_serializing_if = "Option::is_none")]
    pub k_yp: Option<Real>,
    #[serde(rename = "K_yy", default, skip_serializing_if = "Option::is_none")]
    pub k_yy: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub g: Option<Real>,
}

fn default_preset() -> PlantPreset {
    PlantPreset::Paper
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            preset: PlantPreset::Paper,
            j_f: None,
            j_d: None,
            l: None,
            m: None,
            d_f: None,
            d_d: None,
            k_pp: None,
            k_py: None,
            k_yp: None,
            k_yy: None,
            g: None,
        }
    }
}

impl PlantConfig {
    /// The preset with the overrides applied.
    pub fn params(&self) -> PlantParams {
        let mut p = self.preset.params();
        let set = |dst: &mut Real, v: Option<Real>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut p.j_f, self.j_f);
        set(&mut p.j_d, self.j_d);
        set(&mut p.l, self.l);
        set(&mut p.m, self.m);
        set(&mut p.d_f, self.d_f);
        set(&mut p.d_d, self.d_d);
        set(&mut p.k_pp, self.k_pp);
        set(&mut p.k_py, self.k_py);
        set(&mut p.k_yp, self.k_yp);
        set(&mut p.k_yy, self.k_yy);
        set(&mut p.g, self.g);
        p
    }
    /// Every field written out (the resolved form).
    pub fn resolved(&self) -> PlantConfig {
        let p = self.params();
        PlantConfig {
            preset: self.preset,
            j_f: Some(p.j_f),
            j_d: Some(p.j_d),
            l: Some(p.l),
            m: Some(p.m),
            d_f: Some(p.d_f),
            d_d: Some(p.d_d),
            k_pp: Some(p.k_pp),
            k_py: Some(p.k_py),
            k_yp: Some(p.k_yp),
            k_yy: Some(p.k_yy),
            g: Some(p.g),
        }
    }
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

/// One `[[controller]]` entry.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerEntry {
    /// Display and directory name (default: the kind).
    pub name: String,
    /// Kind and gains.
    pub params: ControllerParams,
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
