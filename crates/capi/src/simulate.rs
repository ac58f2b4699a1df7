//! Whole runs: [`helictl_simulate`] (`helictl run` into a caller's buffer),
//! [`helictl_simulate_samples`] and the trace columns ([`helictl_column_name`]).

use std::ffi::{CString, c_char};
use std::sync::OnceLock;

use helictl_control::trace::{COLUMNS, Sample};
use helictl_sim::run;

use crate::boundary::write;
use crate::error::{Error, HelictlStatus};
use crate::params::resolve;

/// Number of trace columns a simulated sample has (see [`helictl_column_name`]).
pub const HELICTL_COLUMNS: usize = 16;

// cbindgen reads the literal; the trace is what counts.
const _: () = assert!(HELICTL_COLUMNS == COLUMNS);

/// The trace columns' names as C strings, made once from `helictl_control::trace`'s
/// headers (the pointers live as long as the program).
fn column_names() -> &'static [CString; HELICTL_COLUMNS] {
    static NAMES: OnceLock<[CString; HELICTL_COLUMNS]> = OnceLock::new();
    NAMES.get_or_init(|| {
        Sample::column_names().map(|n| CString::new(n).expect("a column name has no NUL"))
    })
}

/// The name of trace column `index` (0..HELICTL_COLUMNS): `t, theta, psi, theta_dot,
/// psi_dot, theta_d, psi_d, z11, z12, c, u1, u2, qu1, qu2, theta_hat_norm, delta_hat`, as
/// in `trace.csv`; NULL for an index out of range. A static string.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_column_name(index: usize) -> *const c_char {
    boundary!(value std::ptr::null(); {
        column_names()
            .get(index)
            .map_or(std::ptr::null(), |s| s.as_ptr())
    })
}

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
    boundary!(status [samples, str scenario] {
        // SAFETY: the documented contract.
        let s = unsafe { resolve(scenario, controller, overrides, false) }?;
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
    boundary!(status [samples, buffer, str scenario] {
        // SAFETY: the documented contract.
        let s = unsafe { resolve(scenario, controller, overrides, false) }?;
        let needed = s.sim.samples();
        if needed.saturating_mul(HELICTL_COLUMNS) > capacity {
            // SAFETY: checked non-NULL.
            unsafe { samples.write_unaligned(needed) };
            return Err(Error {
                code: HelictlStatus::ErrBuffer,
                message: format!(
                    "buffer holds {capacity} doubles; the run needs {needed} samples × {HELICTL_COLUMNS} = {}",
                    needed.saturating_mul(HELICTL_COLUMNS)
                ),
                field: Some("capacity".into()),
            });
        }
        let result = run::run(&s, &s.controllers[0], None)?;
        for (k, x) in result.trace.samples.iter().enumerate() {
            let row = x.columns();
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
