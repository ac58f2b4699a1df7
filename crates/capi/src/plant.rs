//! The plant handle: [`HelictlPlant`], a scenario's true plant or a bare parameter set, and
//! its derivative.

use std::ffi::c_char;

use helictl_control::uncertainty::TruePlant;
use helictl_core::Vec2;
use helictl_scenario::{Scenario, ScenarioError};
use toml::{Table, Value};

use crate::boundary::{put, read, write};
use crate::params::{HelictlPlantParams, plant_table, resolve};

/// An opaque plant: a scenario's true plant, or a bare parameter set. Create with
/// [`helictl_plant_new`] or [`helictl_plant_from_params`], free with [`helictl_plant_free`].
pub struct HelictlPlant {
    plant: TruePlant,
}

/// Writes a new handle on the true plant of `s` to `out`.
///
/// # Safety
/// `out` non-NULL and writable.
unsafe fn put_true_plant(out: *mut *mut HelictlPlant, s: &Scenario) {
    // SAFETY: the caller's contract.
    unsafe {
        put(
            out,
            Box::new(HelictlPlant {
                plant: s.true_plant(),
            }),
        )
    };
}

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
    boundary!(status [out, str scenario] {
        // SAFETY: the documented contract.
        let s = unsafe { resolve(scenario, std::ptr::null(), overrides, false) }?;
        // SAFETY: checked non-NULL.
        unsafe { put_true_plant(out, &s) };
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
    boundary!(status [out, params] {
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
        unsafe { put_true_plant(out, &s) };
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
    boundary!(status [ref plant, x, v, dx] {
        // SAFETY: checked non-NULL; 4 and 2 doubles (the documented contract).
        let (x, v) = unsafe { (read::<4>(x), read::<2>(v)) };
        let d = plant.plant.derivative(t, &x, &Vec2::new(v[0], v[1]));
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
    boundary!(free plant)
}
