//! What the C ABI tests (`abi.rs`, `boundary.rs`) share: the last error as Rust strings and
//! C strings from Rust ones.
#![allow(dead_code)]

use std::ffi::{CStr, CString};

use helictl::{helictl_last_error, helictl_last_error_field};

/// `helictl_last_error()`, as a Rust string.
pub fn last_error() -> String {
    unsafe { CStr::from_ptr(helictl_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// `helictl_last_error_field()`, as a Rust string.
pub fn last_field() -> String {
    unsafe { CStr::from_ptr(helictl_last_error_field()) }
        .to_string_lossy()
        .into_owned()
}

/// `s` as a C string.
pub fn cs(s: &str) -> CString {
    CString::new(s).unwrap()
}
