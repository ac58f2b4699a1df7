//! The controller handle: [`HelictlController`], created from a scenario or a parameter
//! struct and stepped once per sample period.

use std::ffi::c_char;

use helictl_control::path::{ControlPath, Unchanged};
use helictl_core::Vec2;
use helictl_core::plant::State;
use helictl_core::reference::RefSample;
use helictl_scenario::Scenario;

use crate::boundary::{put, read, read_opt, write, write_opt};
use crate::error::Error;
#[cfg(doc)]
use crate::helictl_params_default;
use crate::params::{HelictlParams, params_scenario, resolve};

/// An opaque controller: the control path of one controller (reference, controller,
/// quantizer and saturation). Create with `helictl_controller_from_*`, free with
/// [`helictl_controller_free`].
pub struct HelictlController {
    path: ControlPath,
    sample_period: f64,
}

fn new_controller(s: &Scenario) -> Result<Box<HelictlController>, Error> {
    let path = s.control_path(&s.controllers[0])?;
    Ok(Box::new(HelictlController {
        path,
        sample_period: s.sim.sample_period,
    }))
}

/// The body of [`helictl_controller_from_file`] (`text_only` false) and
/// [`helictl_controller_from_toml`]: the controller of the scenario `spec` resolves to, handed
/// to the caller through `out`.
///
/// # Safety
/// `out` non-NULL and writable; `controller` and `overrides` NULL or NUL-terminated.
unsafe fn put_resolved(
    out: *mut *mut HelictlController,
    spec: &str,
    controller: *const c_char,
    overrides: *const c_char,
    text_only: bool,
) -> Result<(), Error> {
    // SAFETY: the caller's contract.
    let s = unsafe { resolve(spec, controller, overrides, text_only) }?;
    // SAFETY: the caller's contract.
    unsafe { put(out, new_controller(&s)?) };
    Ok(())
}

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
    boundary!(status [out, str scenario] {
        // SAFETY: the documented contract; `out` checked non-NULL.
        unsafe { put_resolved(out, scenario, controller, overrides, false) }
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
    boundary!(status [out, str toml_text] {
        // SAFETY: the documented contract; `out` checked non-NULL.
        unsafe { put_resolved(out, toml_text, controller, overrides, true) }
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
    boundary!(status [out, params] {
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
/// `v_app = clamp(Q(clamp(u_cmd)))` (2 doubles; either output may be NULL). The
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
    v_app: *mut f64,
) -> i32 {
    boundary!(status [mut controller, measurement] {
        // SAFETY: checked non-NULL; 4 doubles (the documented contract).
        let y = unsafe { read::<4>(measurement) };
        if !t.is_finite() {
            return Err(Error::input("t", format!("t = {t} is not finite")));
        }
        // SAFETY: NULL or 8 doubles (the documented contract).
        let r = unsafe { read_opt::<8>(reference) }.map(|r| RefSample {
            qd: Vec2::new(r[0], r[1]),
            qd_dot: Vec2::new(r[2], r[3]),
            qd_ddot: Vec2::new(r[4], r[5]),
            qd_dddot: Vec2::new(r[6], r[7]),
        });
        let state = State::from_array(y);
        // The one control step, as `helictl_simulate` takes it (the scenario's [excitation]
        // dither is part of the command; the identity without one).
        let step = controller
            .path
            .step(t, &state, r.as_ref(), &mut Unchanged)
            .map_err(|e| Error::run(e.to_string()))?;
        let (u, v) = (step.u_cmd(), step.v_app());
        // SAFETY: NULL or room for 2 doubles each (the documented contract).
        unsafe {
            write_opt(u_cmd, &u);
            write_opt(v_app, &v);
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
    boundary!(status [ref controller, reference] {
        let r = controller.path.reference.sample(t);
        // SAFETY: non-NULL, room for 8 doubles.
        unsafe {
            write(reference, &r.to_array());
            write(reference.add(6), &[r.qd_dddot[0], r.qd_dddot[1]]);
        }
        Ok(())
    })
}

/// Returns the controller to its initial state (adaptive laws, quantizer memory).
///
/// # Safety
/// `controller` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_reset(controller: *mut HelictlController) -> i32 {
    boundary!(status [mut controller] {
        controller.path.reset();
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
    boundary!(status [ref controller, out] {
        // SAFETY: checked non-NULL.
        unsafe { out.write_unaligned(controller.sample_period) };
        Ok(())
    })
}

/// Frees a controller (NULL is ignored). The handle must not be used afterwards.
///
/// # Safety
/// `controller` NULL or a handle from `helictl_controller_from_*`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn helictl_controller_free(controller: *mut HelictlController) {
    boundary!(free controller)
}
