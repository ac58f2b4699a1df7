//! What code on either side of a foreign boundary (a C plugin, the C API, a Python
//! controller) shares: the flat arrays a controller's step exchanges, in the order of
//! `include/helictl_plugin.h`, and the text of a panic caught before it crosses.

use std::any::Any;

use helictl_core::Real;
use helictl_core::reference::RefSample;

/// The reference a controller's step receives: `[q_d(2), q̇_d(2), q̈_d(2)]`, the six
/// doubles of a plugin's `step` (and of a Python controller's `ref`).
pub fn reference_array(r: &RefSample) -> [Real; 6] {
    [
        r.qd[0],
        r.qd[1],
        r.qd_dot[0],
        r.qd_dot[1],
        r.qd_ddot[0],
        r.qd_ddot[1],
    ]
}

/// The message a panic was raised with (`"unknown panic"` when its payload is not text),
/// prefixed `internal error (panic): `, as a boundary reports it.
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    let what = panic_text(payload).unwrap_or_else(|| "unknown panic".into());
    format!("internal error (panic): {what}")
}

/// The text of a panic's payload, when it is a `String` or a `&str`.
pub fn panic_text(payload: &(dyn Any + Send)) -> Option<String> {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
}
