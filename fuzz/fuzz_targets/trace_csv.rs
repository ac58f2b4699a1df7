//! Fuzz target `trace_csv`: see `helictl_fuzz::trace_csv` for the invariant it asserts.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| helictl_fuzz::trace_csv(data));
