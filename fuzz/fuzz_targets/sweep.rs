//! Fuzz target `sweep`: see `helictl_fuzz::sweep` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::sweep(data));
