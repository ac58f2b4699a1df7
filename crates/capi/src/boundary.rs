//! The boundary every entry point crosses: [`boundary!`] catches panics (a panic never
//! unwinds into C) and checks the required pointers for NULL, and the helpers that read and
//! write C arguments once they are checked.

use std::ffi::{CStr, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

use helictl_plugin::boundary::panic_message;

use crate::error::{Error, HelictlStatus, set_last_error};

/// The body of every `extern "C"` function, in one of three forms:
///
/// - `boundary!(status [checks] { body })`, for a function returning a status: `body` is a
///   `Result<(), Error>`; `checks` are the required pointer arguments, checked in order
///   before `body` runs (the first NULL one is `HELICTL_ERR_NULL`, the last error naming
///   it). A check is `p` (only checked), `str p` (a NUL-terminated string, rebound as a
///   `&str`), `ref p` or `mut p` (a handle, rebound as `&T` or `&mut T`). Success clears
///   the thread's last error, an error sets it, a panic is `HELICTL_ERR_INTERNAL`.
/// - `boundary!(value fallback; { body })`, for a function returning a value: `body` is
///   the value, `fallback` what a panic returns (the panic is then the last error).
///   The last error is left as it is otherwise.
/// - `boundary!(free p)` frees the boxed handle `p`: NULL is ignored, the last error is
///   left as it is (a panic while dropping becomes it).
macro_rules! boundary {
    (status [$($checks:tt)*] $body:block) => {
        $crate::boundary::status(move || {
            boundary!(@check $($checks)*);
            $body
        })
    };
    (value $fallback:expr; $body:block) => {
        $crate::boundary::value(move || $body, || $fallback)
    };
    (free $p:ident) => {
        $crate::boundary::free($p)
    };
    (@check) => {};
    (@check str $p:ident $(, $($rest:tt)*)?) => {
        if $p.is_null() {
            return Err($crate::error::Error::null(stringify!($p)));
        }
        // SAFETY: non-NULL, and NUL-terminated (the entry point's documented contract).
        let $p = unsafe { $crate::boundary::utf8($p, stringify!($p)) }?;
        boundary!(@check $($($rest)*)?);
    };
    (@check ref $p:ident $(, $($rest:tt)*)?) => {
        // SAFETY: NULL or a live handle (the entry point's documented contract).
        let $p = unsafe { $p.as_ref() }
            .ok_or_else(|| $crate::error::Error::null(stringify!($p)))?;
        boundary!(@check $($($rest)*)?);
    };
    (@check mut $p:ident $(, $($rest:tt)*)?) => {
        // SAFETY: NULL or a live handle, not used elsewhere during the call (the entry
        // point's documented contract).
        let $p = unsafe { $p.as_mut() }
            .ok_or_else(|| $crate::error::Error::null(stringify!($p)))?;
        boundary!(@check $($($rest)*)?);
    };
    (@check $p:ident $(, $($rest:tt)*)?) => {
        if $p.is_null() {
            return Err($crate::error::Error::null(stringify!($p)));
        }
        boundary!(@check $($($rest)*)?);
    };
}

#[cfg(test)]
thread_local! {
    /// Tests only: when set, the next entry point panics inside its boundary.
    pub(crate) static PANIC_INSIDE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`; a panic becomes the thread's last error and `None`.
fn catch<T>(f: impl FnOnce() -> T) -> Option<T> {
    let run = || {
        #[cfg(test)]
        if PANIC_INSIDE.with(|p| p.replace(false)) {
            panic!("injected by a test");
        }
        f()
    };
    match catch_unwind(AssertUnwindSafe(run)) {
        Ok(v) => Some(v),
        Err(p) => {
            set_last_error(&panic_message(p.as_ref()), None);
            None
        }
    }
}

/// The runtime of `boundary!(status ..)`: the error (or a panic) becomes a status code and
/// the thread's last error; success clears the last error.
pub(crate) fn status(f: impl FnOnce() -> Result<(), Error>) -> i32 {
    let status = match catch(f) {
        Some(Ok(())) => {
            set_last_error("", None);
            HelictlStatus::Ok
        }
        Some(Err(e)) => {
            set_last_error(&e.message, e.field.as_deref());
            e.code
        }
        None => HelictlStatus::ErrInternal,
    };
    status.code()
}

/// The runtime of `boundary!(value ..)`.
pub(crate) fn value<T>(f: impl FnOnce() -> T, fallback: impl FnOnce() -> T) -> T {
    catch(f).unwrap_or_else(fallback)
}

/// The runtime of `boundary!(free ..)`.
pub(crate) fn free<T>(p: *mut T) {
    catch(|| {
        if !p.is_null() {
            // SAFETY: a handle made by Box::into_raw, freed once (the documented contract).
            drop(unsafe { Box::from_raw(p) });
        }
    });
}

// ---------------------------------------------------------------------------------------
// Arguments

/// A non-NULL C string as UTF-8.
///
/// # Safety
/// `p` is non-NULL and NUL-terminated.
pub(crate) unsafe fn utf8<'a>(p: *const c_char, what: &str) -> Result<&'a str, Error> {
    // SAFETY: the caller passes a non-NULL, NUL-terminated string.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| Error::input(what, format!("{what} is not valid UTF-8")))
}

/// An optional string: NULL or "" (what MATLAB and Simulink pass for "none") is `None`.
///
/// # Safety
/// `p` is NULL or NUL-terminated.
pub(crate) unsafe fn opt_text<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, Error> {
    if p.is_null() {
        Ok(None)
    } else {
        // SAFETY: non-NULL, and NUL-terminated by the caller's contract.
        unsafe { utf8(p, what) }.map(|s| Some(s).filter(|s| !s.is_empty()))
    }
}

/// `N` doubles from a checked (non-NULL) pointer.
///
/// # Safety
/// `p` is non-NULL and points to at least `N` doubles.
pub(crate) unsafe fn read<const N: usize>(p: *const f64) -> [f64; N] {
    // SAFETY: the caller passes at least N doubles (the documented contract).
    std::array::from_fn(|i| unsafe { p.add(i).read_unaligned() })
}

/// `N` doubles from an optional pointer (NULL is `None`).
///
/// # Safety
/// `p` is NULL or points to at least `N` doubles.
pub(crate) unsafe fn read_opt<const N: usize>(p: *const f64) -> Option<[f64; N]> {
    // SAFETY: non-NULL, and N doubles by the caller's contract.
    (!p.is_null()).then(|| unsafe { read(p) })
}

/// Writes `values` to an optional output (NULL is skipped).
///
/// # Safety
/// `p` is NULL or has room for `values.len()` doubles.
pub(crate) unsafe fn write_opt(p: *mut f64, values: &[f64]) {
    if !p.is_null() {
        // SAFETY: non-NULL, and room for the values by the caller's contract.
        unsafe { write(p, values) };
    }
}

/// Writes `values` to a checked (non-NULL) pointer.
///
/// # Safety
/// `p` is non-NULL with room for `values.len()` doubles.
pub(crate) unsafe fn write(p: *mut f64, values: &[f64]) {
    for (i, v) in values.iter().enumerate() {
        // SAFETY: the caller passes room for `values.len()` doubles; checked non-NULL.
        unsafe { p.add(i).write_unaligned(*v) };
    }
}

/// Hands a new handle to the caller through a checked (non-NULL) `out`.
///
/// # Safety
/// `out` is non-NULL and writable.
pub(crate) unsafe fn put<T>(out: *mut *mut T, value: Box<T>) {
    // SAFETY: checked non-NULL by the caller of `put`.
    unsafe { *out = Box::into_raw(value) };
}
