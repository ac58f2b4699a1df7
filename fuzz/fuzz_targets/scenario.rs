//! Fuzz target `scenario`: see `helictl_fuzz::scenario` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::scenario(data));
