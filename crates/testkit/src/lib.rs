//! # helictl-testkit
//!
//! What helictl's tests share, so that no test copies a helper or includes another crate's
//! file: the one builder of `helictl` commands ([`cmd`]), readers of the files runs write
//! ([`read`]), the built-in controllers ([`controllers`]), a counting allocator for the
//! tests that prove a step allocates nothing ([`alloc`]), traces built sample by sample
//! ([`trace`]), and the invariants the fuzz targets and the stable corpus replay check
//! ([`fuzz`]). Dev-only: no library depends on it.
#![warn(missing_docs)]

pub mod alloc;
pub mod cmd;
pub mod controllers;
pub mod fuzz;
pub mod read;
pub mod trace;

pub use cmd::{helictl, helictl_process, helictl_quiet_ok, pd_run};
