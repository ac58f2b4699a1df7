//! Every entry point runs behind the boundary: a panic injected inside it (tests only, see
//! `boundary::PANIC_INSIDE`) is caught and reported, for each function of the header.

use std::collections::BTreeSet;
use std::ffi::CStr;
use std::ptr::{null, null_mut};

use crate::boundary::PANIC_INSIDE;
use crate::*;

/// Calls entry point `name` with NULL (or zero) arguments; `Some(status)` for a function
/// returning one.
type Call = fn() -> Option<i32>;

/// One row per function of `include/helictl.h`.
fn entry_points() -> Vec<(&'static str, Call)> {
    vec![
        ("helictl_version", || {
            helictl_version();
            None
        }),
        ("helictl_last_error", || {
            helictl_last_error();
            None
        }),
        ("helictl_last_error_field", || {
            helictl_last_error_field();
            None
        }),
        ("helictl_params_default", || unsafe {
            Some(helictl_params_default(0, null_mut()))
        }),
        ("helictl_plant_params_preset", || unsafe {
            Some(helictl_plant_params_preset(null(), null_mut()))
        }),
        ("helictl_controller_from_file", || unsafe {
            Some(helictl_controller_from_file(
                null(),
                null(),
                null(),
                null_mut(),
            ))
        }),
        ("helictl_controller_from_toml", || unsafe {
            Some(helictl_controller_from_toml(
                null(),
                null(),
                null(),
                null_mut(),
            ))
        }),
        ("helictl_controller_from_params", || unsafe {
            Some(helictl_controller_from_params(null(), null_mut()))
        }),
        ("helictl_controller_step", || unsafe {
            Some(helictl_controller_step(
                null_mut(),
                0.0,
                null(),
                null(),
                null_mut(),
                null_mut(),
            ))
        }),
        ("helictl_controller_reference", || unsafe {
            Some(helictl_controller_reference(null(), 0.0, null_mut()))
        }),
        ("helictl_controller_reset", || unsafe {
            Some(helictl_controller_reset(null_mut()))
        }),
        ("helictl_controller_sample_period", || unsafe {
            Some(helictl_controller_sample_period(null(), null_mut()))
        }),
        ("helictl_controller_free", || unsafe {
            helictl_controller_free(null_mut());
            None
        }),
        ("helictl_plant_new", || unsafe {
            Some(helictl_plant_new(null(), null(), null_mut()))
        }),
        ("helictl_plant_from_params", || unsafe {
            Some(helictl_plant_from_params(null(), null_mut()))
        }),
        ("helictl_plant_derivative", || unsafe {
            Some(helictl_plant_derivative(
                null(),
                0.0,
                null(),
                null(),
                null_mut(),
            ))
        }),
        ("helictl_plant_free", || unsafe {
            helictl_plant_free(null_mut());
            None
        }),
        ("helictl_column_name", || {
            helictl_column_name(0);
            None
        }),
        ("helictl_simulate_samples", || unsafe {
            Some(helictl_simulate_samples(null(), null(), null(), null_mut()))
        }),
        ("helictl_simulate", || unsafe {
            Some(helictl_simulate(
                null(),
                null(),
                null(),
                null_mut(),
                0,
                null_mut(),
            ))
        }),
    ]
}

/// The functions the committed header declares.
pub(crate) fn header_functions() -> BTreeSet<String> {
    let header = include_str!("../../../include/helictl.h");
    header
        .lines()
        .filter(|l| !l.starts_with(' ') && !l.starts_with('#'))
        .filter_map(|l| {
            let name = l.split('(').next()?.rsplit([' ', '*']).next()?;
            (name.starts_with("helictl_") && l.contains('(')).then(|| name.to_string())
        })
        .collect()
}

fn last_error() -> String {
    // SAFETY: a NUL-terminated string owned by the thread's last error.
    unsafe { CStr::from_ptr(helictl_last_error()) }
        .to_string_lossy()
        .into_owned()
}

#[test]
fn the_table_lists_every_function_of_the_header() {
    let listed: BTreeSet<String> = entry_points().iter().map(|(n, _)| n.to_string()).collect();
    let header = header_functions();
    assert_eq!(header.len(), 20, "{header:?}");
    assert_eq!(listed, header);
}

#[test]
fn a_panic_inside_any_entry_point_is_caught_and_reported() {
    for (name, call) in entry_points() {
        PANIC_INSIDE.with(|p| p.set(true));
        let status = call();
        assert!(
            !PANIC_INSIDE.with(|p| p.get()),
            "{name} does not run behind the boundary"
        );
        if let Some(status) = status {
            assert_eq!(status, HELICTL_ERR_INTERNAL, "{name}");
        }
        let message = last_error();
        assert_eq!(
            message, "internal error (panic): injected by a test",
            "{name}"
        );
    }
}

#[test]
fn a_panic_falls_back_to_a_valid_value() {
    PANIC_INSIDE.with(|p| p.set(true));
    // SAFETY: the fallback is a static "".
    assert_eq!(unsafe { CStr::from_ptr(helictl_last_error()) }, c"");
    PANIC_INSIDE.with(|p| p.set(true));
    assert!(helictl_column_name(0).is_null());
    PANIC_INSIDE.with(|p| p.set(true));
    // SAFETY: the fallback is a static "".
    assert_eq!(unsafe { CStr::from_ptr(helictl_version()) }, c"");
    // Without one, the same calls are what they were.
    // SAFETY: static strings.
    unsafe {
        assert_eq!(CStr::from_ptr(helictl_column_name(15)), c"delta_hat");
        assert_eq!(
            CStr::from_ptr(helictl_version()).to_str(),
            Ok(env!("CARGO_PKG_VERSION"))
        );
    }
}
