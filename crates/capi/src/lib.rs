//! # libhelictl: the C ABI of helictl
//!
//! An opaque-handle API over the helictl crates, for C, MATLAB (`loadlibrary`/`calllib`),
//! Simulink S-functions and anything else with a C FFI. Every number comes from
//! `helictl-sim` / `helictl-core`: the controller is the one control path of
//! `helictl_control::path::ControlPath` (reference → controller → quantizer and saturation),
//! the plant is `helictl-sim`'s true plant, and [`helictl_simulate`] is `helictl run`.
//!
//! Conventions (the header `include/helictl.h` is generated from this file by cbindgen):
//!
//! - Every function returns an `int32_t` status: [`HELICTL_OK`] (0) or a positive error
//!   code; the message of the last error on the calling thread is
//!   [`helictl_last_error`] (and the field at fault, when there is one,
//!   [`helictl_last_error_field`]).
//! - Every pointer may be NULL: a NULL handle or buffer returns [`HELICTL_ERR_NULL`],
//!   never a crash. Strings are NUL-terminated UTF-8.
//! - No panic crosses the ABI: every entry point runs behind `catch_unwind`, and a panic is
//!   [`HELICTL_ERR_INTERNAL`].
//! - Arrays are `double` in the orders given: a state or measurement is
//!   `[θ, ψ, θ̇, ψ̇]` (rad, rad/s), voltages `[V_f, V_d]` (V), a reference
//!   `[q_d(2), q̇_d(2), q̈_d(2), q⃛_d(2)]`.
//! - A controller handle is not thread-safe: use one per thread (or lock it).
#![warn(missing_docs)]
#![allow(clippy::missing_safety_doc)] // each function's doc states its pointer contract

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

use helictl_control::path::{ControlPath, Unchanged};
use helictl_control::trace::{DIAGNOSTIC_HEADER, TRACE_HEADER};
use helictl_control::uncertainty::TruePlant;
use helictl_core::Vec2;
use helictl_core::controller::{FiniteTimeParams, PdParams, ProposedParams};
use helictl_core::plant::{PlantParams, State};
use helictl_core::reference::RefSample;
use helictl_scenario::{PRESETS, Scenario, ScenarioError, set_path};
use helictl_sim::run;
use toml::{Table, Value};

/// Success.
pub const HELICTL_OK: i32 = 0;
/// A required pointer (handle, string or buffer) was NULL.
pub const HELICTL_ERR_NULL: i32 = 1;
/// Bad input: a scenario, parameter or argument that does not load or validate (the
/// message names the field, as the command line does).
pub const HELICTL_ERR_INPUT: i32 = 2;
/// A run or step that could not be completed (a non-finite state or command).
pub const HELICTL_ERR_RUN: i32 = 3;
/// A caller-provided buffer is too small (the needed number of samples is reported).
pub const HELICTL_ERR_BUFFER: i32 = 4;
/// An internal error (a caught panic); please report it.
pub const HELICTL_ERR_INTERNAL: i32 = 5;

/// Number of trace columns a simulated sample has (see [`helictl_column_name`]).
pub const HELICTL_COLUMNS: usize = 16;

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
#[derive(Debug, Clone, Copy, PartialEq)]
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelictlPdGains {
    /// Proportional gains (V/rad).
    pub kp: [f64; 2],
    /// Derivative gains (V·s/rad).
    pub kd: [f64; 2],
}

/// Gains of the finite-time baseline (SPEC §5); diagonal RBF centres.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// An opaque controller: the control path of one controller (reference, controller,
/// quantizer and saturation). Create with `helictl_controller_from_*`, free with
/// [`helictl_controller_free`].
pub struct HelictlController {
    path: ControlPath,
    sample_period: f64,
}

/// An opaque plant: a scenario's true plant, or a bare parameter set. Create with
/// [`helictl_plant_new`] or [`helictl_plant_from_params`], free with [`helictl_plant_free`].
pub struct HelictlPlant {
    plant: TruePlant,
}

// ---------------------------------------------------------------------------------------
// Errors

struct LastError {
    message: CString,
    field: CString,
}

thread_local! {
    static LAST_ERROR: RefCell<LastError> = RefCell::new(LastError {
        message: CString::default(),
        field: CString::default(),
    });
}

/// An error on its way to the caller.
struct Error {
    code: i32,
    message: String,
    field: Option<String>,
}

impl Error {
    fn null(what: &str) -> Error {
        Error {
            code: HELICTL_ERR_NULL,
            message: format!("{what} is NULL"),
            field: Some(what.to_string()),
        }
    }
    fn input(field: &str, message: String) -> Error {
        Error {
            code: HELICTL_ERR_INPUT,
            message,
            field: Some(field.to_string()),
        }
    }
    fn run(message: String) -> Error {
        Error {
            code: HELICTL_ERR_RUN,
            message,
            field: None,
        }
    }
}

impl From<ScenarioError> for Error {
    fn from(e: ScenarioError) -> Error {
        let field = match &e {
            ScenarioError::Io { .. } | ScenarioError::NotFound { .. } => Some("scenario".into()),
            ScenarioError::Syntax { .. } => None,
            ScenarioError::UnknownKey { path, key, .. } if path == "(top level)" => {
                Some(key.clone())
            }
            ScenarioError::UnknownKey { path, key, .. } => Some(format!("{path}.{key}")),
            ScenarioError::Invalid { path, .. } => Some(path.clone()),
            ScenarioError::Range { field, .. } => Some(field.clone()),
            ScenarioError::InfeasibleStart { .. } => Some("initial.q1".into()),
            ScenarioError::TooManySteps { .. } => Some("sim.duration".into()),
            ScenarioError::BadOverride { arg, .. } => Some(arg.clone()),
            ScenarioError::UnknownController { .. } => Some("controller".into()),
        };
        Error {
            code: HELICTL_ERR_INPUT,
            message: e.to_string(),
            field,
        }
    }
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

fn set_last_error(message: &str, field: Option<&str>) {
    LAST_ERROR.with(|l| {
        let mut l = l.borrow_mut();
        l.message = c_string(message);
        l.field = c_string(field.unwrap_or(""));
    });
}

/// Runs an entry point: its error (or a panic) becomes a status code and the thread's last
/// error; success clears the last error.
fn guard(f: impl FnOnce() -> Result<(), Error>) -> i32 {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_last_error("", None);
            HELICTL_OK
        }
        Ok(Err(e)) => {
            set_last_error(&e.message, e.field.as_deref());
            e.code
        }
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("internal error (panic): {what}"), None);
            HELICTL_ERR_INTERNAL
        }
    }
}

/// The message of the last failed call on this thread ("" after a successful call). The
/// pointer stays valid until the next helictl call on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_last_error() -> *const c_char {
    LAST_ERROR.with(|l| l.borrow().message.as_ptr())
}

/// The dotted path of the field the last error is about (`quantizer.epsilon`,
/// `controller.proposed.k11`, `y`), or "" when there is none. Valid until the next helictl
/// call on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_last_error_field() -> *const c_char {
    LAST_ERROR.with(|l| l.borrow().field.as_ptr())
}

/// The library version ("0.1.0"), a static string.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The name of trace column `index` (0..HELICTL_COLUMNS): `t, theta, psi, theta_dot,
/// psi_dot, theta_d, psi_d, z11, z12, c, u1, u2, qu1, qu2, theta_hat_norm, delta_hat`, as
/// in `trace.csv`; NULL for an index out of range. A static string.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_column_name(index: usize) -> *const c_char {
    const NAMES: [&str; HELICTL_COLUMNS] = [
        "t\0",
        "theta\0",
        "psi\0",
        "theta_dot\0",
        "psi_dot\0",
        "theta_d\0",
        "psi_d\0",
        "z11\0",
        "z12\0",
        "c\0",
        "u1\0",
        "u2\0",
        "qu1\0",
        "qu2\0",
        "theta_hat_norm\0",
        "delta_hat\0",
    ];
    debug_assert!(
        TRACE_HEADER
            .iter()
            .chain(&DIAGNOSTIC_HEADER)
            .zip(NAMES)
            .all(|(a, b)| b.trim_end_matches('\0') == *a)
    );
    NAMES
        .get(index)
        .map_or(std::ptr::null(), |s| s.as_ptr().cast())
}

// ---------------------------------------------------------------------------------------
// Argument helpers

unsafe fn text<'a>(p: *const c_char, what: &str) -> Result<&'a str, Error> {
    if p.is_null() {
        return Err(Error::null(what));
    }
    // SAFETY: the caller passes a NUL-terminated string (the documented contract).
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| Error::input(what, format!("{what} is not valid UTF-8")))
}

/// An optional string: NULL or "" (what MATLAB and Simulink pass for "none") is `None`.
unsafe fn opt_text<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, Error> {
    if p.is_null() {
        Ok(None)
    } else {
        // SAFETY: as for `text`.
        unsafe { text(p, what) }.map(|s| Some(s).filter(|s| !s.is_empty()))
    }
}

unsafe fn read<const N: usize>(p: *const f64, what: &str) -> Result<[f64; N], Error> {
    if p.is_null() {
        return Err(Error::null(what));
    }
    let mut out = [0.0; N];
    for (i, o) in out.iter_mut().enumerate() {
        // SAFETY: the caller passes at least N doubles (the documented contract).
        *o = unsafe { p.add(i).read_unaligned() };
    }
    Ok(out)
}

unsafe fn write(p: *mut f64, values: &[f64]) {
    for (i, v) in values.iter().enumerate() {
        // SAFETY: the caller passes room for `values.len()` doubles; checked non-NULL.
        unsafe { p.add(i).write_unaligned(*v) };
    }
}

fn overrides(lines: Option<&str>) -> Vec<String> {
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

/// A scenario from a preset name, a path or TOML text, with `--set` overrides, one case and
/// one controller selected and validated, as `helictl run` does.
fn resolve(
    spec: &str,
    controller: Option<&str>,
    sets: &[String],
    text_only: bool,
) -> Result<Scenario, Error> {
    let named = !text_only
        && (std::path::Path::new(spec).is_file() || PRESETS.iter().any(|(n, _)| *n == spec));
    let mut s = if named || (!text_only && !spec.contains('\n') && !spec.contains('=')) {
        Scenario::load(spec, sets)?
    } else {
        Scenario::from_toml(spec, "<text>", sets)?
    };
    if let Some(c) = controller {
        s.select_controller(c)?;
    }
    s.validate()?;
    if !s.cases.is_empty() {
        return Err(Error::input(
            "case",
            format!(
                "scenario `{}` has cases; add one case's overrides instead (cases: {})",
                s.name,
                s.cases
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    s.controllers.truncate(1);
    Ok(s)
}

fn new_controller(s: &Scenario) -> Result<Box<HelictlController>, Error> {
    let path = s.control_path(&s.controllers[0])?;
    Ok(Box::new(HelictlController {
        path,
        sample_period: s.sim.sample_period,
    }))
}

unsafe fn put<T>(out: *mut *mut T, value: Box<T>) {
    // SAFETY: checked non-NULL by the caller of `put`.
    unsafe { *out = Box::into_raw(value) };
}

// ---------------------------------------------------------------------------------------
// Parameters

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

fn plant_table(p: &HelictlPlantParams) -> Table {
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

fn pair(v: [f64; 2]) -> Value {
    Value::Array(vec![Value::Float(v[0]), Value::Float(v[1])])
}

/// The scenario a parameter struct stands for: validated by the same code (and with the
/// same field names) as a scenario file. The start is put on the reference, so that the
/// constrained controller's feasibility check (a property of a run, not of the controller)
/// always passes.
fn params_scenario(p: &HelictlParams) -> Result<Scenario, Error> {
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
    let mut t = Table::new();
    let mut sim = Table::new();
    sim.insert("sample_period".into(), Value::Float(p.sample_period));
    t.insert("sim".into(), Value::Table(sim));
    t.insert("plant".into(), Value::Table(plant_table(&p.plant)));
    let mut act = Table::new();
    act.insert("v_max".into(), pair(p.v_max));
    t.insert("actuator".into(), Value::Table(act));
    let mut con = Table::new();
    con.insert("k".into(), Value::Float(p.constraint_k));
    con.insert("rho".into(), Value::Float(p.constraint_rho));
    con.insert("h".into(), Value::Float(p.constraint_h));
    t.insert("constraint".into(), Value::Table(con));
    let mut q = Table::new();
    q.insert("kind".into(), Value::String(quantizer.into()));
    q.insert("u_min".into(), Value::Float(p.quantizer_u_min));
    q.insert("epsilon".into(), Value::Float(p.quantizer_epsilon));
    q.insert("step".into(), Value::Float(p.quantizer_step));
    t.insert("quantizer".into(), Value::Table(q));
    let mut c = Table::new();
    c.insert("kind".into(), Value::String(kind.into()));
    let f = |c: &mut Table, k: &str, v: f64| {
        c.insert(k.into(), Value::Float(v));
    };
    match p.kind {
        HELICTL_KIND_PROPOSED | HELICTL_KIND_PROPOSED_UNCONSTRAINED => {
            let g = &p.proposed;
            for (k, v) in [
                ("k11", g.k11),
                ("k12", g.k12),
                ("k21", g.k21),
                ("k22", g.k22),
                ("v1", g.v1),
                ("v2", g.v2),
                ("rho_c", g.rho_c),
                ("tanh_width", g.tanh_width),
                ("gamma_theta", g.gamma_theta),
                ("phi_delta", g.phi_delta),
                ("sigma_theta", g.sigma_theta),
                ("sigma_delta", g.sigma_delta),
                ("width_sq", g.width_sq),
            ] {
                f(&mut c, k, v);
            }
            c.insert("nodes".into(), Value::Integer(g.nodes.into()));
        }
        HELICTL_KIND_PD | HELICTL_KIND_PD_GRAVITY => {
            c.insert("kp".into(), pair(p.pd.kp));
            c.insert("kd".into(), pair(p.pd.kd));
        }
        _ => {
            let g = &p.finite_time;
            for (k, v) in [
                ("k1", g.k1),
                ("k2", g.k2),
                ("gamma", g.gamma),
                ("sig_linear", g.sig_linear),
                ("gamma_theta", g.gamma_theta),
                ("sigma_theta", g.sigma_theta),
                ("width_sq", g.width_sq),
            ] {
                f(&mut c, k, v);
            }
            c.insert("nodes".into(), Value::Integer(g.nodes.into()));
        }
    }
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
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        if kind_name(kind).is_none() {
            return Err(Error::input(
                "kind",
                format!("kind = {kind} is not a controller kind (0..4)"),
            ));
        }
        let pr = ProposedParams::default();
        let pd = PdParams::default();
        let ft = FiniteTimeParams::default();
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
            proposed: HelictlProposedGains {
                k11: pr.k11,
                k12: pr.k12,
                k21: pr.k21,
                k22: pr.k22,
                v1: pr.v1,
                v2: pr.v2,
                rho_c: pr.rho_c,
                tanh_width: pr.tanh_width,
                gamma_theta: pr.gamma_theta,
                phi_delta: pr.phi_delta,
                sigma_theta: pr.sigma_theta,
                sigma_delta: pr.sigma_delta,
                width_sq: pr.width_sq,
                nodes: pr.nodes as u32,
            },
            pd: HelictlPdGains {
                kp: pd.kp,
                kd: pd.kd,
            },
            finite_time: HelictlFiniteTimeGains {
                k1: ft.k1,
                k2: ft.k2,
                gamma: ft.gamma,
                sig_linear: ft.sig_linear,
                gamma_theta: ft.gamma_theta,
                sigma_theta: ft.sigma_theta,
                width_sq: ft.width_sq,
                nodes: ft.nodes as u32,
            },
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
    guard(|| {
        // SAFETY: the documented contract.
        let name = unsafe { text(name, "name") }?;
        if out.is_null() {
            return Err(Error::null("out"));
        }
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

// ---------------------------------------------------------------------------------------
// Controller

/// Creates the controller `controller` (NULL or "": the first) of a scenario given as a preset
/// name (`paper-sim`) or a file path, with `overrides` (NULL, "", or `key.path=value`
/// lines separated by newlines or `;`, as `--set`). On success `*out` is the new handle.
///
/// # Safety
/// Strings must be NULL or NUL-terminated; `out` NULL or a writable pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_from_file(
    scenario: *const c_char,
    controller: *const c_char,
    overrides: *const c_char,
    out: *mut *mut HelictlController,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        // SAFETY: the documented contract.
        let (spec, ctrl, sets) = unsafe {
            (
                text(scenario, "scenario")?,
                opt_text(controller, "controller")?,
                opt_text(overrides, "overrides")?,
            )
        };
        let s = resolve(spec, ctrl, &self::overrides(sets), false)?;
        // SAFETY: checked non-NULL.
        unsafe { put(out, new_controller(&s)?) };
        Ok(())
    })
}

/// As [`helictl_controller_from_file`], with the scenario given as TOML text.
///
/// # Safety
/// As [`helictl_controller_from_file`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_from_toml(
    toml_text: *const c_char,
    controller: *const c_char,
    overrides: *const c_char,
    out: *mut *mut HelictlController,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        // SAFETY: the documented contract.
        let (spec, ctrl, sets) = unsafe {
            (
                text(toml_text, "toml_text")?,
                opt_text(controller, "controller")?,
                opt_text(overrides, "overrides")?,
            )
        };
        let s = resolve(spec, ctrl, &self::overrides(sets), true)?;
        // SAFETY: checked non-NULL.
        unsafe { put(out, new_controller(&s)?) };
        Ok(())
    })
}

/// Creates a controller from a parameter struct (see [`helictl_params_default`]); the
/// values are validated as a scenario's are (the last error names the field, e.g.
/// `controller.proposed.k11`, `quantizer.epsilon`, `plant.m`). Without a supplied
/// reference, `step` follows the paper's sine reference.
///
/// # Safety
/// `params` must be NULL or point to a `HelictlParams`; `out` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_from_params(
    params: *const HelictlParams,
    out: *mut *mut HelictlController,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        if params.is_null() {
            return Err(Error::null("params"));
        }
        // SAFETY: checked non-NULL; the caller passes a valid struct.
        let p = unsafe { params.read_unaligned() };
        let s = params_scenario(&p)?;
        // SAFETY: checked non-NULL.
        unsafe { put(out, new_controller(&s)?) };
        Ok(())
    })
}

/// One control step at time `t` (s; step once per sample period, t = k·Ts):
/// `measurement` = `[θ, ψ, θ̇, ψ̇]` (4 doubles); `reference` = NULL for the scenario's
/// reference at `t`, or `[q_d(2), q̇_d(2), q̈_d(2), q⃛_d(2)]` (8 doubles). Writes the
/// commanded voltages `u_cmd` (2 doubles) and the applied voltages
/// `u_applied = clamp(Q(clamp(u_cmd)))` (2 doubles; either output may be NULL). The
/// adaptive states advance by one sample period. A non-finite command is
/// `HELICTL_ERR_RUN` (nothing is written).
///
/// # Safety
/// `controller` NULL or a live handle; the arrays NULL or of the stated lengths.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_step(
    controller: *mut HelictlController,
    t: f64,
    measurement: *const f64,
    reference: *const f64,
    u_cmd: *mut f64,
    u_applied: *mut f64,
) -> i32 {
    guard(|| {
        // SAFETY: NULL or a live handle (the documented contract).
        let c = unsafe { controller.as_mut() }.ok_or_else(|| Error::null("controller"))?;
        // SAFETY: the documented contract.
        let y = unsafe { read::<4>(measurement, "measurement") }?;
        if !t.is_finite() {
            return Err(Error::input("t", format!("t = {t} is not finite")));
        }
        let r = if reference.is_null() {
            None
        } else {
            // SAFETY: the documented contract.
            let r = unsafe { read::<8>(reference, "reference") }?;
            Some(RefSample {
                qd: Vec2::new(r[0], r[1]),
                qd_dot: Vec2::new(r[2], r[3]),
                qd_ddot: Vec2::new(r[4], r[5]),
                qd_dddot: Vec2::new(r[6], r[7]),
            })
        };
        let state = State::from_array(y);
        // The one control step, as `helictl_simulate` takes it (the scenario's [excitation]
        // dither is part of the command; the identity without one).
        let step = c
            .path
            .step(t, &state, r.as_ref(), &mut Unchanged)
            .map_err(|e| Error::run(e.to_string()))?;
        let (u, v) = (step.u_cmd(), step.v_app());
        if !u_cmd.is_null() {
            // SAFETY: non-NULL, room for 2 doubles.
            unsafe { write(u_cmd, &u) };
        }
        if !u_applied.is_null() {
            // SAFETY: non-NULL, room for 2 doubles.
            unsafe { write(u_applied, &v) };
        }
        Ok(())
    })
}

/// Writes the scenario's reference at `t` to `reference` (8 doubles:
/// `[q_d(2), q̇_d(2), q̈_d(2), q⃛_d(2)]`), the one `step` uses when given none.
///
/// # Safety
/// `controller` NULL or a live handle; `reference` NULL or room for 8 doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_reference(
    controller: *const HelictlController,
    t: f64,
    reference: *mut f64,
) -> i32 {
    guard(|| {
        // SAFETY: NULL or a live handle.
        let c = unsafe { controller.as_ref() }.ok_or_else(|| Error::null("controller"))?;
        if reference.is_null() {
            return Err(Error::null("reference"));
        }
        let r = c.path.reference.sample(t);
        let v = [
            r.qd[0],
            r.qd[1],
            r.qd_dot[0],
            r.qd_dot[1],
            r.qd_ddot[0],
            r.qd_ddot[1],
            r.qd_dddot[0],
            r.qd_dddot[1],
        ];
        // SAFETY: non-NULL, room for 8 doubles.
        unsafe { write(reference, &v) };
        Ok(())
    })
}

/// Returns the controller to its initial state (adaptive laws, quantizer memory).
///
/// # Safety
/// `controller` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_reset(controller: *mut HelictlController) -> i32 {
    guard(|| {
        // SAFETY: NULL or a live handle.
        let c = unsafe { controller.as_mut() }.ok_or_else(|| Error::null("controller"))?;
        c.path.reset();
        Ok(())
    })
}

/// Writes the controller's sample period Ts (s) to `*out`.
///
/// # Safety
/// `controller` NULL or a live handle; `out` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_sample_period(
    controller: *const HelictlController,
    out: *mut f64,
) -> i32 {
    guard(|| {
        // SAFETY: NULL or a live handle.
        let c = unsafe { controller.as_ref() }.ok_or_else(|| Error::null("controller"))?;
        if out.is_null() {
            return Err(Error::null("out"));
        }
        // SAFETY: checked non-NULL.
        unsafe { out.write_unaligned(c.sample_period) };
        Ok(())
    })
}

/// Frees a controller (NULL is ignored). The handle must not be used afterwards.
///
/// # Safety
/// `controller` NULL or a handle from `helictl_controller_from_*`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_free(controller: *mut HelictlController) {
    if !controller.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: a handle made by Box::into_raw, freed once (the documented contract).
            drop(unsafe { Box::from_raw(controller) });
        }));
    }
}

// ---------------------------------------------------------------------------------------
// Plant

/// Creates the true plant of a scenario (preset name, file path or TOML text, with
/// `overrides` as for controllers): the nominal model with `[true_plant]`'s scale factors
/// and disturbance, which `helictl_simulate` integrates.
///
/// # Safety
/// Strings NULL or NUL-terminated; `out` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_plant_new(
    scenario: *const c_char,
    overrides: *const c_char,
    out: *mut *mut HelictlPlant,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        // SAFETY: the documented contract.
        let (spec, sets) = unsafe {
            (
                text(scenario, "scenario")?,
                opt_text(overrides, "overrides")?,
            )
        };
        let s = resolve(spec, None, &self::overrides(sets), false)?;
        // SAFETY: checked non-NULL.
        unsafe {
            put(
                out,
                Box::new(HelictlPlant {
                    plant: s.true_plant(),
                }),
            )
        };
        Ok(())
    })
}

/// Creates a plant from bare parameters (no uncertainty, no disturbance); they are
/// validated (the last error names `plant.<field>`).
///
/// # Safety
/// `params` NULL or a valid struct; `out` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_plant_from_params(
    params: *const HelictlPlantParams,
    out: *mut *mut HelictlPlant,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return Err(Error::null("out"));
        }
        if params.is_null() {
            return Err(Error::null("params"));
        }
        // SAFETY: checked non-NULL.
        let p = unsafe { params.read_unaligned() };
        let mut t = Table::new();
        t.insert("plant".into(), Value::Table(plant_table(&p)));
        let s = Scenario::from_table(t)?;
        s.plant
            .params()
            .validate()
            .map_err(|e| ScenarioError::from_param("plant", e))?;
        // SAFETY: checked non-NULL.
        unsafe {
            put(
                out,
                Box::new(HelictlPlant {
                    plant: s.true_plant(),
                }),
            )
        };
        Ok(())
    })
}

/// The plant's derivative `dx = f(t, x, v)`: `x` = `[θ, ψ, θ̇, ψ̇]` (4 doubles), `v` = the
/// applied voltages `[V_f, V_d]` (2 doubles), `dx` = 4 doubles written.
///
/// # Safety
/// `plant` NULL or a live handle; arrays NULL or of the stated lengths.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_plant_derivative(
    plant: *const HelictlPlant,
    t: f64,
    x: *const f64,
    v: *const f64,
    dx: *mut f64,
) -> i32 {
    guard(|| {
        // SAFETY: NULL or a live handle.
        let p = unsafe { plant.as_ref() }.ok_or_else(|| Error::null("plant"))?;
        // SAFETY: the documented contract.
        let (x, v) = unsafe { (read::<4>(x, "x")?, read::<2>(v, "v")?) };
        if dx.is_null() {
            return Err(Error::null("dx"));
        }
        let d = p.plant.derivative(t, &x, &Vec2::new(v[0], v[1]));
        // SAFETY: non-NULL, room for 4 doubles.
        unsafe { write(dx, &d) };
        Ok(())
    })
}

/// Frees a plant (NULL is ignored).
///
/// # Safety
/// `plant` NULL or a handle from `helictl_plant_*`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_plant_free(plant: *mut HelictlPlant) {
    if !plant.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: made by Box::into_raw, freed once.
            drop(unsafe { Box::from_raw(plant) });
        }));
    }
}

// ---------------------------------------------------------------------------------------
// Simulation

/// The number of samples `helictl_simulate` will write for these arguments (so that the
/// caller can allocate `samples × HELICTL_COLUMNS` doubles), after validating them.
///
/// # Safety
/// Strings NULL or NUL-terminated; `samples` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_simulate_samples(
    scenario: *const c_char,
    controller: *const c_char,
    overrides: *const c_char,
    samples: *mut usize,
) -> i32 {
    guard(|| {
        if samples.is_null() {
            return Err(Error::null("samples"));
        }
        // SAFETY: the documented contract.
        let (spec, ctrl, sets) = unsafe {
            (
                text(scenario, "scenario")?,
                opt_text(controller, "controller")?,
                opt_text(overrides, "overrides")?,
            )
        };
        let s = resolve(spec, ctrl, &self::overrides(sets), false)?;
        // SAFETY: checked non-NULL.
        unsafe { samples.write_unaligned(s.sim.samples()) };
        Ok(())
    })
}

/// Runs controller `controller` (NULL: the first) of a scenario (preset name, file path or
/// TOML text, with `overrides`) exactly as `helictl run` does, and writes the trace into
/// `buffer`: sample `k`, column `j` at `buffer[k * HELICTL_COLUMNS + j]`, the columns of
/// `trace.csv` (see [`helictl_column_name`]). `capacity` is the buffer's length in
/// doubles; `*samples` receives the number of samples written (or, with
/// `HELICTL_ERR_BUFFER`, the number needed). A run that stops early (a non-finite state)
/// writes the samples so far and returns `HELICTL_ERR_RUN`.
///
/// # Safety
/// Strings NULL or NUL-terminated; `buffer` NULL or `capacity` writable doubles;
/// `samples` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_simulate(
    scenario: *const c_char,
    controller: *const c_char,
    overrides: *const c_char,
    buffer: *mut f64,
    capacity: usize,
    samples: *mut usize,
) -> i32 {
    guard(|| {
        if samples.is_null() {
            return Err(Error::null("samples"));
        }
        if buffer.is_null() {
            return Err(Error::null("buffer"));
        }
        // SAFETY: the documented contract.
        let (spec, ctrl, sets) = unsafe {
            (
                text(scenario, "scenario")?,
                opt_text(controller, "controller")?,
                opt_text(overrides, "overrides")?,
            )
        };
        let s = resolve(spec, ctrl, &self::overrides(sets), false)?;
        let needed = s.sim.samples();
        if needed.saturating_mul(HELICTL_COLUMNS) > capacity {
            // SAFETY: checked non-NULL.
            unsafe { samples.write_unaligned(needed) };
            return Err(Error {
                code: HELICTL_ERR_BUFFER,
                message: format!(
                    "buffer holds {capacity} doubles; the run needs {needed} samples × {HELICTL_COLUMNS} = {}",
                    needed.saturating_mul(HELICTL_COLUMNS)
                ),
                field: Some("capacity".into()),
            });
        }
        let result = run::run(&s, &s.controllers[0], None)?;
        for (k, x) in result.trace.samples.iter().enumerate() {
            let row = [
                x.t,
                x.x[0],
                x.x[1],
                x.x[2],
                x.x[3],
                x.qd[0],
                x.qd[1],
                x.z1[0],
                x.z1[1],
                x.c,
                x.u_cmd[0],
                x.u_cmd[1],
                x.v_app[0],
                x.v_app[1],
                x.theta_hat_norm,
                x.delta_hat,
            ];
            // SAFETY: k < needed, and the buffer holds needed × HELICTL_COLUMNS doubles.
            unsafe { write(buffer.add(k * HELICTL_COLUMNS), &row) };
        }
        // SAFETY: checked non-NULL.
        unsafe { samples.write_unaligned(result.trace.samples.len()) };
        if !result.summary.complete {
            return Err(Error::run(format!(
                "the run did not complete: {}",
                result.summary.termination
            )));
        }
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
