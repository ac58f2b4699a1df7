//! Fuzz target `protocol`: see `helictl_fuzz::protocol` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::protocol(data));
