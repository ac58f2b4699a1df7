//! Fuzz target `identify_record`: see `helictl_fuzz::identify_record` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::identify_record(data));
