//! What code on either side of a foreign boundary (a C plugin, the C API, a Python
//! controller) shares: the text of a panic caught before it crosses. (The flat reference a
//! controller's step exchanges is [`RefSample::to_array`](helictl_core::reference::RefSample::to_array).)

use std::any::Any;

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
