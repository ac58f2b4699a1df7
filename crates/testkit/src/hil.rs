//! The fake Quanser HIL library of `crates/rig/tests/fake_hil/fake_hil.c`, compiled with
//! `cc` for the tests that fly against it (the backend's own and the CLI's): it logs every
//! call, enforces the call order, runs a watchdog and simulates the helicopter.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The fake card's C source.
fn fake_hil_source() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../rig/tests/fake_hil/fake_hil.c")
}

/// Compiles the fake card into `dir/libhil.so` and returns that path; a missing C compiler
/// or a compile error fails the test (these tests fail, not skip, without `cc`).
pub fn build_fake_hil(dir: &Path) -> PathBuf {
    let src = fake_hil_source();
    let lib = dir.join("libhil.so");
    let out = Command::new("cc")
        .args(["-shared", "-fPIC", "-O2", "-Wall", "-o"])
        .arg(&lib)
        .arg(&src)
        .arg("-lm")
        .output()
        .unwrap_or_else(|e| {
            panic!("these tests build a fake libhil.so with `cc`, which did not run ({e}); install a C compiler")
        });
    assert!(
        out.status.success(),
        "cc failed on {}:\n{}",
        src.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    lib
}
