//! Writing a file so that an interrupted or failed write never leaves a truncated one: it
//! goes to a temporary file beside its destination (same directory, so the rename is
//! atomic) and is renamed into place. The report's figures and pages are written so, and
//! `helictl`'s outputs (runs, sweep tables, sidecars) build on the same pieces.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary path beside `path` (same directory, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes).map_err(Into::into))
}

/// Writes to `path` atomically through `f`, which receives a buffered writer.
pub fn write_atomic_with<F>(path: &Path, f: F) -> anyhow::Result<()>
where
    F: FnOnce(&mut dyn Write) -> anyhow::Result<()>,
{
    write_renamed(path, true, f)
}

/// A file being written under a temporary name beside its destination: [`commit`] renames
/// it into place; dropped uncommitted (an error, a panic unwinding), it is removed, so the
/// destination is never a partial file.
///
/// [`commit`]: PendingFile::commit
#[derive(Debug)]
pub struct PendingFile {
    tmp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl PendingFile {
    /// Creates the temporary file for `path` and returns it with the file to write.
    pub fn create(path: &Path) -> anyhow::Result<(PendingFile, std::fs::File)> {
        let tmp = temp_path(path);
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let pending = PendingFile {
            tmp,
            path: path.to_path_buf(),
            committed: false,
        };
        Ok((pending, file))
    }

    /// The temporary path the file is written under until [`commit`](PendingFile::commit).
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// Syncs `file` (the one [`create`](PendingFile::create) returned, written completely)
    /// to disk if `sync`, and renames it into place.
    pub fn commit(mut self, file: std::fs::File, sync: bool) -> anyhow::Result<()> {
        if sync {
            file.sync_all()
                .with_context(|| format!("cannot sync {}", self.tmp.display()))?;
        }
        drop(file);
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("cannot move {} into place", self.path.display()))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes to a temporary file through `f`, syncs it if `sync`, and renames it to `path`.
fn write_renamed<F>(path: &Path, sync: bool, f: F) -> anyhow::Result<()>
where
    F: FnOnce(&mut dyn Write) -> anyhow::Result<()>,
{
    let (pending, file) = prepare(path, f)?;
    pending.commit(file, sync)
}

/// Writes a temporary file for `path` through `f`, not yet renamed into place. An error
/// names the file once (a full disk: "writing DIR/summary.json: No space left on device").
pub fn prepare<F>(path: &Path, f: F) -> anyhow::Result<(PendingFile, std::fs::File)>
where
    F: FnOnce(&mut dyn Write) -> anyhow::Result<()>,
{
    let (pending, file) = PendingFile::create(path)?;
    let mut w = std::io::BufWriter::new(file);
    let written = f(&mut w).and_then(|()| w.into_inner().map_err(|e| e.into_error().into()));
    match written {
        Ok(file) => Ok((pending, file)),
        // the OS error's own text, once, after the file's name
        Err(e) => match e.downcast::<std::io::Error>() {
            Ok(io) => Err(anyhow::anyhow!("writing {}: {io}", path.display())),
            Err(e) => Err(e.context(format!("writing {}", path.display()))),
        },
    }
}
