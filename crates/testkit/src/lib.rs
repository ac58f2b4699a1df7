//! # helictl-testkit
//!
//! What helictl's tests share, so that no test copies a helper or includes another crate's
//! file: the one builder of `helictl` commands ([`cmd`]), readers of the files runs write
//! ([`read`]), the built-in controllers ([`controllers`]), a counting allocator for the tests
//! that prove a step allocates nothing ([`alloc`]), traces built sample by sample ([`trace`]),
//! the tests' pseudo-random sequence ([`seq`]), files written for a command to read and the
//! shared fixture files of `crates/testkit/fixtures/` ([`files`]), the fake Quanser card the
//! HIL tests fly against ([`hil`]), the identification tests' true plant ([`identify`]), and
//! the invariants the fuzz targets and the stable corpus replay check ([`fuzz`]). Dev-only: no
//! library depends on it.
#![warn(missing_docs)]

pub mod alloc;
pub mod cmd;
pub mod controllers;
pub mod files;
pub mod fuzz;
pub mod hil;
pub mod identify;
pub mod read;
pub mod seq;
pub mod trace;

pub use cmd::{
    assert_names_all, assert_ok, code_and_stderr, helictl, helictl_code, helictl_exits,
    helictl_process, helictl_quiet_ok, path_arg, pd_run,
};
pub use files::{fixture, fixture_text, temp_dir, temp_file, temp_fixture, temp_path, write_file};
