//! Fuzz target `set_override`: see `helictl_fuzz::set_override` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::set_override(data));
