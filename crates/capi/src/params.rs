//! Parameters without a scenario file: [`HelictlParams`] and its parts, the controller and
//! quantizer kinds, [`helictl_params_default`] and [`helictl_plant_params_preset`]; and how
//! a scenario given by name, path or text is resolved ([`resolve`]).

use std::ffi::c_char;

use helictl_core::controller::{FiniteTimeParams, PdParams, ProposedParams};
use helictl_core::plant::PlantParams;
use helictl_scenario::{Scenario, set_path};
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use toml::{Table, Value};

use crate::boundary::opt_text;
use crate::error::Error;
#[cfg(doc)]
use crate::helictl_controller_from_params;

/// Controller kind: the proposed fixed-time NN controller with the log-barrier constraint.
pub const HELICTL_KIND_PROPOSED: i32 = 0;
/// Controller kind: the proposed controller without the output constraint.
pub const HELICTL_KIND_PROPOSED_UNCONSTRAINED: i32 = 1;
/// Controller kind: PD of Eq. 62.
pub const HELICTL_KIND_PD: i32 = 2;
/// Controller kind: PD plus nominal gravity feed-forward.
pub const HELICTL_KIND_PD_GRAVITY: i32 = 3;
/// Controller kind: the adaptive NN finite-time baseline.
pub const HELICTL_KIND_FINITE_TIME: i32 = 4;

/// Quantizer: the hysteresis quantizer of Eq. 8 (default).
pub const HELICTL_QUANTIZER_HYSTERESIS: i32 = 0;
/// Quantizer: Eq. 8 read literally.
pub const HELICTL_QUANTIZER_HYSTERESIS_LITERAL: i32 = 1;
/// Quantizer: static logarithmic.
pub const HELICTL_QUANTIZER_LOGARITHMIC: i32 = 2;
/// Quantizer: uniform with step `step`.
pub const HELICTL_QUANTIZER_UNIFORM: i32 = 3;
/// Quantizer: none.
pub const HELICTL_QUANTIZER_NONE: i32 = 4;

/// Plant parameters (SPEC §1, Table II names): inertias, arm, mass, friction, thrust
/// constants and gravity, SI units.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelictlPlantParams {
    /// Pitch inertia J_f (kg·m²).
    pub j_f: f64,
    /// Yaw inertia J_d (kg·m²).
    pub j_d: f64,
    /// Pivot to centre of mass l (m).
    pub l: f64,
    /// Moving mass m (kg).
    pub m: f64,
    /// Pitch viscous friction D_f (N·m·s/rad).
    pub d_f: f64,
    /// Yaw viscous friction D_d (N·m·s/rad).
    pub d_d: f64,
    /// Pitch motor on pitch K_pp (N·m/V).
    pub k_pp: f64,
    /// Yaw motor on pitch K_py (N·m/V).
    pub k_py: f64,
    /// Pitch motor on yaw K_yp (N·m/V).
    pub k_yp: f64,
    /// Yaw motor on yaw K_yy (N·m/V).
    pub k_yy: f64,
    /// Gravity g (m/s²).
    pub g: f64,
}

/// Gains of the proposed controller (Eq. 30, 37–39); diagonal RBF centres.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HelictlProposedGains {
    /// k11 > 0.
    pub k11: f64,
    /// k12 > 0.
    pub k12: f64,
    /// k21 > 0.
    pub k21: f64,
    /// k22 > 0.
    pub k22: f64,
    /// v1 > 0: floor of z1ᵀz1.
    pub v1: f64,
    /// v2 > 0: floor of z2ᵀz2.
    pub v2: f64,
    /// ρ_c ≥ 0: bound on |ċ/c|.
    pub rho_c: f64,
    /// ϱ > 0: tanh width.
    pub tanh_width: f64,
    /// Γ_Θ > 0: NN adaptation rate.
    pub gamma_theta: f64,
    /// φ_δ > 0: rate of δ̂.
    pub phi_delta: f64,
    /// σ_Θ ≥ 0: leakage of Θ̂.
    pub sigma_theta: f64,
    /// σ_δ ≥ 0: leakage of δ̂.
    pub sigma_delta: f64,
    /// RBF width b².
    pub width_sq: f64,
    /// RBF nodes, 1..=256.
    pub nodes: u32,
}

/// Gains of the PD controllers (Eq. 62), per axis.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HelictlPdGains {
    /// Proportional gains (V/rad).
    pub kp: [f64; 2],
    /// Derivative gains (V·s/rad).
    pub kd: [f64; 2],
}

/// Gains of the finite-time baseline (SPEC §5); diagonal RBF centres.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HelictlFiniteTimeGains {
    /// k1 > 0.
    pub k1: f64,
    /// k2 > 0.
    pub k2: f64,
    /// γ ∈ (0.5, 1).
    pub gamma: f64,
    /// Half-width of the linear region of sig.
    pub sig_linear: f64,
    /// Γ_Θ > 0.
    pub gamma_theta: f64,
    /// σ_Θ ≥ 0.
    pub sigma_theta: f64,
    /// RBF width b².
    pub width_sq: f64,
    /// RBF nodes, 1..=256.
    pub nodes: u32,
}

/// Everything a controller needs, without a scenario file: fill it with
/// [`helictl_params_default`], change what you need, and pass it to
/// [`helictl_controller_from_params`]. Only the gains of `kind` are read.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelictlParams {
    /// `HELICTL_KIND_*`.
    pub kind: i32,
    /// The controller's nominal plant model.
    pub plant: HelictlPlantParams,
    /// Sample period Ts (s): the controller must be stepped every Ts.
    pub sample_period: f64,
    /// Motor voltage limits [V_f max, V_d max] (V).
    pub v_max: [f64; 2],
    /// Constraint c(t) = k·exp(−ρt) + h: k ≥ 0 (rad).
    pub constraint_k: f64,
    /// Constraint decay ρ ≥ 0 (1/s).
    pub constraint_rho: f64,
    /// Constraint final width h > 0 (rad).
    pub constraint_h: f64,
    /// `HELICTL_QUANTIZER_*`.
    pub quantizer: i32,
    /// Quantizer dead zone u_min > 0 (V).
    pub quantizer_u_min: f64,
    /// Quantizer relative spacing ε ∈ [1e-9, 1): the paper's (0, 1) narrowed (SPEC §2; below
    /// 1e-9 the level ratio rounds too close to 1 in f64).
    pub quantizer_epsilon: f64,
    /// Uniform quantizer step (V).
    pub quantizer_step: f64,
    /// Gains when `kind` is a proposed kind.
    pub proposed: HelictlProposedGains,
    /// Gains when `kind` is a PD kind.
    pub pd: HelictlPdGains,
    /// Gains when `kind` is the finite-time kind.
    pub finite_time: HelictlFiniteTimeGains,
}

// ---------------------------------------------------------------------------------------
// Conversions

pub(crate) fn overrides(lines: Option<&str>) -> Vec<String> {
    lines
        .map(|s| {
            s.split(['\n', ';'])
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

/// A scenario from a preset name, a path or (with `text_only`) TOML text, with `overrides`
/// (see [`overrides`]), one case and controller `controller` (NULL: the first) selected and
/// validated, as `helictl run` does.
///
/// # Safety
/// `controller` and `overrides` NULL or NUL-terminated.
pub(crate) unsafe fn resolve(
    spec: &str,
    controller: *const c_char,
    overrides: *const c_char,
    text_only: bool,
) -> Result<Scenario, Error> {
    // SAFETY: the caller's contract.
    let (controller, lines) = unsafe {
        (
            opt_text(controller, "controller")?,
            opt_text(overrides, "overrides")?,
        )
    };
    let sets = &self::overrides(lines);
    let s = if text_only {
        Scenario::from_toml(spec, "<text>", sets)?
    } else {
        Scenario::load_spec(spec, sets)?
    };
    Ok(s.resolve_single(None, controller)?)
}

// The conversions spell out no field: they are expanded from the one list of the plant's
// parameters (`helictl_core::plant_fields!`), so a parameter missing from
// `HelictlPlantParams` (which cbindgen must read as written) fails to compile here.
macro_rules! plant_conversions {
    (
        scaled { $( $f:ident : $name:literal, $bound:ident, $unit:literal, $doc:literal; )* }
        fixed { $( $x:ident : $xname:literal, $xbound:ident, $xunit:literal, $xdoc:literal
                   default $xdefault:literal; )* }
    ) => {
        fn plant_c(p: &PlantParams) -> HelictlPlantParams {
            HelictlPlantParams { $( $f: p.$f, )* $( $x: p.$x, )* }
        }

        fn plant_rust(p: &HelictlPlantParams) -> PlantParams {
            PlantParams { $( $f: p.$f, )* $( $x: p.$x, )* }
        }
    };
}

helictl_core::plant_fields!(plant_conversions);

pub(crate) fn plant_table(p: &HelictlPlantParams) -> Table {
    let mut t = Table::new();
    t.insert("preset".into(), Value::String("paper".into()));
    for (k, v) in plant_rust(p).named() {
        t.insert(k.into(), Value::Float(v));
    }
    t
}

fn kind_name(kind: i32) -> Option<&'static str> {
    Some(match kind {
        HELICTL_KIND_PROPOSED => "proposed",
        HELICTL_KIND_PROPOSED_UNCONSTRAINED => "proposed-unconstrained",
        HELICTL_KIND_PD => "pd",
        HELICTL_KIND_PD_GRAVITY => "pd-gravity",
        HELICTL_KIND_FINITE_TIME => "finite-time",
        _ => return None,
    })
}

fn quantizer_name(kind: i32) -> Option<&'static str> {
    Some(match kind {
        HELICTL_QUANTIZER_HYSTERESIS => "hysteresis",
        HELICTL_QUANTIZER_HYSTERESIS_LITERAL => "hysteresis-literal",
        HELICTL_QUANTIZER_LOGARITHMIC => "logarithmic",
        HELICTL_QUANTIZER_UNIFORM => "uniform",
        HELICTL_QUANTIZER_NONE => "none",
        _ => return None,
    })
}

// The gain structs' fields are the one list of their names: a scenario's `[[controller]]`
// keys and the core parameter structs' fields, both reached through serde by name.

/// A gain struct as the keys of a scenario's `[[controller]]` table, in field order.
fn gain_table<T: Serialize>(gains: &T) -> Table {
    Table::try_from(gains).expect("a gain struct is a TOML table")
}

/// A core parameter struct as the C gain struct of the same field names (the core's extra
/// fields, such as the RBF centres, are left out).
fn convert<T: Serialize, U: DeserializeOwned>(params: &T) -> U {
    Table::try_from(params)
        .expect("a parameter struct is a TOML table")
        .try_into()
        .expect("every field of a C gain struct is a field of its core struct")
}

/// A TOML table of these entries.
fn table(entries: Vec<(&str, Value)>) -> Table {
    entries.into_iter().map(|(k, v)| (k.into(), v)).collect()
}

fn pair(v: [f64; 2]) -> Value {
    Value::Array(vec![Value::Float(v[0]), Value::Float(v[1])])
}

/// The scenario a parameter struct stands for: validated by the same code (and with the
/// same field names) as a scenario file. The start is put on the reference, so that the
/// constrained controller's feasibility check (a property of a run, not of the controller)
/// always passes.
pub(crate) fn params_scenario(p: &HelictlParams) -> Result<Scenario, Error> {
    let kind = kind_name(p.kind).ok_or_else(|| {
        Error::input(
            "kind",
            format!(
                "kind = {} is not a controller kind (HELICTL_KIND_PROPOSED .. HELICTL_KIND_FINITE_TIME = 0..4)",
                p.kind
            ),
        )
    })?;
    let quantizer = quantizer_name(p.quantizer).ok_or_else(|| {
        Error::input(
            "quantizer",
            format!(
                "quantizer = {} is not a quantizer kind (HELICTL_QUANTIZER_* = 0..4)",
                p.quantizer
            ),
        )
    })?;
    let f = Value::Float;
    let sub = |entries: Vec<(&str, Value)>| Value::Table(table(entries));
    let mut t = table(vec![
        ("sim", sub(vec![("sample_period", f(p.sample_period))])),
        ("plant", Value::Table(plant_table(&p.plant))),
        ("actuator", sub(vec![("v_max", pair(p.v_max))])),
        (
            "constraint",
            sub(vec![
                ("k", f(p.constraint_k)),
                ("rho", f(p.constraint_rho)),
                ("h", f(p.constraint_h)),
            ]),
        ),
        (
            "quantizer",
            sub(vec![
                ("kind", Value::String(quantizer.into())),
                ("u_min", f(p.quantizer_u_min)),
                ("epsilon", f(p.quantizer_epsilon)),
                ("step", f(p.quantizer_step)),
            ]),
        ),
    ]);
    let mut c = Table::new();
    c.insert("kind".into(), Value::String(kind.into()));
    c.extend(match p.kind {
        HELICTL_KIND_PROPOSED | HELICTL_KIND_PROPOSED_UNCONSTRAINED => gain_table(&p.proposed),
        HELICTL_KIND_PD | HELICTL_KIND_PD_GRAVITY => gain_table(&p.pd),
        _ => gain_table(&p.finite_time),
    });
    t.insert("controller".into(), Value::Array(vec![Value::Table(c)]));
    let s = Scenario::from_table(t)?;
    let r0 = s.reference.sample(0.0);
    let mut table: Table = s.to_resolved_toml().parse().map_err(|e| {
        Error::run(format!(
            "internal error: resolved scenario does not parse: {e}"
        ))
    })?;
    set_path(&mut table, "initial.q1", pair([r0.qd[0], r0.qd[1]]))?;
    set_path(&mut table, "initial.q2", pair([r0.qd_dot[0], r0.qd_dot[1]]))?;
    let s = Scenario::from_table(table)?;
    s.validate()?;
    Ok(s)
}

/// Fills `out` with the defaults of controller `kind` (`HELICTL_KIND_*`): the paper-sim
/// scenario's plant (Table II), Ts = 1 ms, ±24 V, c = 0.02, the hysteresis quantizer
/// (u_min = 0.02 V, ε = 0.1) and every kind's default gains.
///
/// # Safety
/// `out` must be NULL or point to a writable `HelictlParams`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_params_default(kind: i32, out: *mut HelictlParams) -> i32 {
    boundary!(status [out] {
        if kind_name(kind).is_none() {
            return Err(Error::input(
                "kind",
                format!("kind = {kind} is not a controller kind (0..4)"),
            ));
        }
        let q = helictl_core::quantizer::QuantizerParams::default();
        let c = helictl_core::constraint::Constraint::default();
        let params = HelictlParams {
            kind,
            plant: plant_c(&PlantParams::paper()),
            sample_period: 0.001,
            v_max: [24.0, 24.0],
            constraint_k: c.k,
            constraint_rho: c.rho,
            constraint_h: c.h,
            quantizer: HELICTL_QUANTIZER_HYSTERESIS,
            quantizer_u_min: q.u_min,
            quantizer_epsilon: q.epsilon,
            quantizer_step: q.step,
            proposed: convert(&ProposedParams::default()),
            pd: convert(&PdParams::default()),
            finite_time: convert(&FiniteTimeParams::default()),
        };
        // SAFETY: checked non-NULL; the caller passes a writable struct.
        unsafe { out.write_unaligned(params) };
        Ok(())
    })
}

/// Fills `out` with plant preset `name` ("paper": Table II; "quanser": the Quanser manual).
///
/// # Safety
/// `name` must be NULL or a NUL-terminated string; `out` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_plant_params_preset(
    name: *const c_char,
    out: *mut HelictlPlantParams,
) -> i32 {
    boundary!(status [str name, out] {
        let p = match name {
            "paper" => PlantParams::paper(),
            "quanser" => PlantParams::quanser(),
            other => {
                return Err(Error::input(
                    "plant.preset",
                    format!("no plant preset `{other}` (presets: paper, quanser)"),
                ));
            }
        };
        // SAFETY: checked non-NULL.
        unsafe { out.write_unaligned(plant_c(&p)) };
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn override_lines_split_on_newlines_and_semicolons() {
        assert_eq!(
            overrides(Some("sim.duration=1; quantizer.kind=none\n\n a=b ")),
            vec!["sim.duration=1", "quantizer.kind=none", "a=b"]
        );
        assert!(overrides(None).is_empty());
    }
}
