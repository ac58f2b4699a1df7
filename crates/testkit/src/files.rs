//! Files a test writes for a command to read (scenarios, sweep files, corrupted inputs), and
//! the shared fixture files of `crates/testkit/fixtures/`: the sweep and scenario files that
//! tests read, kept as data rather than as text in the tests.

use std::path::{Path, PathBuf};

pub use tempfile::TempDir;

/// Writes `contents` to `dir/name` and returns that path.
pub fn write_file(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

/// A fresh temporary directory (removed when dropped).
pub fn temp_dir() -> TempDir {
    tempfile::tempdir().unwrap_or_else(|e| panic!("a temporary directory: {e}"))
}

/// A fresh temporary directory (removed when dropped) and the path of `name` in it, not
/// created: the folder a command is told to write (`--out`), or a file it is to write.
pub fn temp_path(name: &str) -> (TempDir, PathBuf) {
    let dir = temp_dir();
    let path = dir.path().join(name);
    (dir, path)
}

/// A fresh temporary directory holding one file, `name` with `contents`: the directory
/// (removed when dropped) and the file's path.
pub fn temp_file(name: &str, contents: impl AsRef<[u8]>) -> (TempDir, PathBuf) {
    let dir = temp_dir();
    let path = write_file(dir.path(), name, contents);
    (dir, path)
}

/// The path of the fixture file `name` in `crates/testkit/fixtures/` (which must exist).
pub fn fixture(name: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name);
    assert!(path.is_file(), "no fixture {}", path.display());
    path
}

/// The text of the fixture file `name` (see [`fixture`]).
pub fn fixture_text(name: &str) -> String {
    let path = fixture(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A fresh temporary directory holding a copy of the fixture file `name` under the same
/// name, for a command that reads it (or a test that edits it) there: the directory
/// (removed when dropped) and the copy's path.
pub fn temp_fixture(name: &str) -> (TempDir, PathBuf) {
    temp_file(name, fixture_text(name))
}
