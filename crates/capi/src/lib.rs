//! # libhelictl: the C ABI of helictl
//!
//! An opaque-handle API over the helictl crates, for C, MATLAB (`loadlibrary`/`calllib`),
//! Simulink S-functions and anything else with a C FFI. Every number comes from
//! `helictl-sim` / `helictl-core`: the controller is the one control path of
//! `helictl_control::path::ControlPath` (reference → controller → quantizer and saturation),
//! the plant is `helictl-sim`'s true plant, and [`helictl_simulate`] is `helictl run`.
//!
//! Conventions (the header `include/helictl.h` is generated from this crate by cbindgen):
//!
//! - Every function returns an `int32_t` status: [`HELICTL_OK`] (0) or a positive error
//!   code, the values of [`HelictlStatus`]; the message of the last error on the calling
//!   thread is [`helictl_last_error`] (and the field at fault, when there is one,
//!   [`helictl_last_error_field`]).
//! - Every pointer may be NULL: a NULL handle or buffer returns [`HELICTL_ERR_NULL`],
//!   never a crash. Strings are NUL-terminated UTF-8.
//! - No panic crosses the ABI: every entry point runs behind `catch_unwind`, and a panic is
//!   [`HELICTL_ERR_INTERNAL`].
//! - Arrays are `double` in the orders given: a state or measurement is
//!   `[θ, ψ, θ̇, ψ̇]` (rad, rad/s), voltages `[V_f, V_d]` (V), a reference
//!   `[q_d(2), q̇_d(2), q̈_d(2), q⃛_d(2)]`.
//! - A controller handle is not thread-safe: use one per thread (or lock it).
//!
//! Layout: one module per handle (`controller`, `plant`, `simulate`, `params`, `error`),
//! and `boundary`, the one place every entry point crosses (the panic guard and the NULL
//! checks).
#![warn(missing_docs)]
#![allow(clippy::missing_safety_doc)] // each function's doc states its pointer contract

use std::ffi::c_char;

#[macro_use]
mod boundary;

// In the header's order: statuses and errors, parameters, then one module per handle.
mod error;

mod params;

mod controller;

mod plant;

mod simulate;

pub use controller::*;
pub use error::*;
pub use params::*;
pub use plant::*;
pub use simulate::*;

/// The library version ("0.1.0"), a static string.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_version() -> *const c_char {
    boundary!(value c"".as_ptr(); {
        concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
    })
}

#[cfg(test)]
mod tests;
