//! One writer per output folder: a lock file holding the writer's PID, taken over when its
//! holder has died; the hidden temporary files a dead process left are removed; and, for a
//! flight, a folder holding another run's or flight's files is refused unless `--force`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::anyhow;

use crate::errors::{CliResult, failed, input};

/// The lock file's name inside an output folder.
pub const LOCK_FILE: &str = ".helictl.lock";

/// The files a run or a flight writes into its folder (any of them marks the folder as
/// holding a run's outputs).
pub const RUN_FILES: [&str; 5] = [
    "trace.csv",
    "trace.parquet",
    "trace.mcap",
    "summary.json",
    "scenario.toml",
];

/// The files a `compare`, a `sweep` or `helictl paper` writes at the top of its folder:
/// beside a run's files they belong to another command's output.
pub const OTHER_COMMAND_FILES: [&str; 6] = [
    "compare.json",
    "sweep.csv",
    "sweep.journal",
    "sweep.json",
    "claims.json",
    "report.html",
];

/// A file in an output folder that belongs to another run, flight or sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Foreign {
    /// The file.
    pub path: PathBuf,
    /// Whose it is, in words ("a flight's", "another sweep's (sweep file SHA-256 …)").
    pub whose: String,
}

impl Foreign {
    /// `path`, belonging to `whose`.
    pub fn new(path: PathBuf, whose: impl Into<String>) -> Self {
        Foreign {
            path,
            whose: whose.into(),
        }
    }
}

/// Refuses the folder `dir` when it holds `foreign` files (exit 2, each named with whose it
/// is), unless `force`; with `force` they are removed first, so that nothing of another
/// output stays beside this one's files.
pub fn refuse_foreign(dir: &Path, foreign: &[Foreign], force: bool) -> CliResult {
    if foreign.is_empty() {
        return Ok(());
    }
    if !force {
        let list: Vec<String> = foreign
            .iter()
            .map(|f| {
                let name = f.path.strip_prefix(dir).unwrap_or(&f.path);
                format!("{}: {}", name.display(), f.whose)
            })
            .collect();
        return Err(input(anyhow!(
            "{} holds another run's files ({}); choose another --out, or pass --force to replace them",
            dir.display(),
            list.join("; ")
        )));
    }
    for f in foreign {
        let removed = if f.path.is_dir() {
            std::fs::remove_dir_all(&f.path)
        } else {
            std::fs::remove_file(&f.path)
        };
        match removed {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(failed(anyhow!("cannot remove {}: {e}", f.path.display())));
            }
            _ => {}
        }
    }
    Ok(())
}

/// The files in the run folder `dir` that are not an earlier run of the same resolved
/// scenario (`resolved_toml`, what `scenario.toml` holds): a flight's files (a flight never
/// repeats), a run of another scenario or controller, run files without their
/// `scenario.toml`, and another command's files ([`OTHER_COMMAND_FILES`]). A rerun of the
/// same run replaces its files and is not refused.
pub fn foreign_in_run_dir(dir: &Path, resolved_toml: &str) -> Vec<Foreign> {
    let mut out = present(dir, &OTHER_COMMAND_FILES, "another command's output");
    let whose = if is_flight_summary(&dir.join("summary.json")) {
        "a flight's"
    } else {
        match helictl_scenario::read_capped(&dir.join("scenario.toml")) {
            Ok(text) if text == resolved_toml => return out,
            Ok(_) => "a run of another scenario or controller",
            Err(_) => "a run whose scenario.toml is missing",
        }
    };
    out.extend(present(dir, &RUN_FILES, whose));
    out
}

/// The files among `names` in `dir` (regular files only), each as `whose`.
pub fn present(dir: &Path, names: &[&str], whose: &str) -> Vec<Foreign> {
    names
        .iter()
        .map(|n| dir.join(n))
        .filter(|p| p.is_file())
        .map(|p| Foreign::new(p, whose))
        .collect()
}

/// Whether `summary.json` is a flight's (it names the rig).
fn is_flight_summary(path: &Path) -> bool {
    helictl_scenario::read_capped(path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v.get("rig").is_some())
}

/// An output folder held by this process: its lock file is removed on drop.
#[derive(Debug)]
pub struct OutDir {
    dir: PathBuf,
    lock: PathBuf,
    /// The folder did not exist before: a start that fails removes it again.
    created: bool,
}

/// Runs `f` holding `dir`'s lock ([`OutDir::claim`]); if `f` fails, the folder is removed
/// again when this process created it and it is still empty.
pub fn holding<T>(dir: &Path, f: impl FnOnce() -> CliResult<T>) -> CliResult<T> {
    let out = OutDir::claim(dir)?;
    let r = f();
    if r.is_err() {
        out.abandon();
    }
    r
}

/// Whether process `pid` is alive (or exists under another user).
fn alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if pid <= 0 {
        return false;
    }
    // SAFETY: kill(2) with signal 0 sends nothing; it only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

impl OutDir {
    /// Creates `dir` if needed and takes its lock: exits 2 naming the holder when another
    /// live process holds it; a lock whose process has died is taken over. Stale temporary
    /// files of dead processes are removed.
    pub fn claim(dir: &Path) -> CliResult<OutDir> {
        Self::claim_named(dir, LOCK_FILE)
    }

    /// [`claim`](Self::claim) with a lock file of its own name, for writers that share a
    /// folder but not their files (the shards of one sweep, each `.sweep-shard-I-of-N.lock`).
    pub fn claim_named(dir: &Path, lock_name: &str) -> CliResult<OutDir> {
        let created = !dir.exists();
        std::fs::create_dir_all(dir)
            .map_err(|e| failed(anyhow!("cannot create directory {}: {e}", dir.display())))?;
        let lock = dir.join(lock_name);
        let me = std::process::id();
        for _ in 0..3 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(mut f) => {
                    writeln!(f, "{me}")
                        .map_err(|e| failed(anyhow!("cannot write {}: {e}", lock.display())))?;
                    crate::output::guard_lock(Some(&lock));
                    let out = OutDir {
                        dir: dir.to_path_buf(),
                        lock,
                        created,
                    };
                    // a shared folder (sweep shards, perhaps from other hosts, whose PIDs
                    // mean nothing here) keeps its temporary files
                    if lock_name == LOCK_FILE {
                        out.remove_stale_temporaries();
                    }
                    return Ok(out);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&lock).unwrap_or_default();
                    match text.trim().parse::<u32>() {
                        Ok(pid) if pid != me && alive(pid) => {
                            return Err(input(anyhow!(
                                "{} is being written by another helictl process (pid {pid}, lock file {}); wait for it to finish or choose another --out",
                                dir.display(),
                                lock.display()
                            )));
                        }
                        // the holder died (or the file is half-written): take it over
                        _ => {
                            let _ = std::fs::remove_file(&lock);
                        }
                    }
                }
                Err(e) => {
                    return Err(failed(anyhow!("cannot create {}: {e}", lock.display())));
                }
            }
        }
        Err(input(anyhow!(
            "{}: cannot take the lock file {} (other processes keep creating it)",
            dir.display(),
            lock.display()
        )))
    }

    /// Refuses a folder that holds any of `names` (another run's or flight's files) unless
    /// `force`; with `force`, removes them, so that nothing stale stays beside new files.
    pub fn refuse_others(&self, names: &[&str], force: bool) -> CliResult {
        let found = present(&self.dir, names, "another run's or flight's");
        refuse_foreign(&self.dir, &found, force)
    }

    /// Releases the folder after a start that failed: the lock goes, and so does the folder
    /// if this process created it and left it empty.
    pub fn abandon(self) {
        crate::output::guard_lock(None);
        let _ = std::fs::remove_file(&self.lock);
        if self.created {
            // fails, harmlessly, unless empty
            let _ = std::fs::remove_dir(&self.dir);
        }
    }

    /// Removes hidden temporary files (`.NAME.PID-N.tmp`) whose process is dead.
    fn remove_stale_temporaries(&self) {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            let Some(name) = name.to_str() else {
                continue;
            };
            if let Some(pid) = temp_file_pid(name)
                && pid != std::process::id()
                && !alive(pid)
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// The PID in a temporary file's name `.NAME.PID-N.tmp`, if it is one.
fn temp_file_pid(name: &str) -> Option<u32> {
    let stem = name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (_, tail) = stem.rsplit_once('.')?;
    let (pid, n) = tail.split_once('-')?;
    n.parse::<u64>().ok()?;
    pid.parse().ok()
}

impl Drop for OutDir {
    fn drop(&mut self) {
        crate::output::guard_lock(None);
        let _ = std::fs::remove_file(&self.lock);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_give_their_pid() {
        assert_eq!(temp_file_pid(".trace.csv.1234-0.tmp"), Some(1234));
        assert_eq!(temp_file_pid(".summary.json.77-12.tmp"), Some(77));
        assert_eq!(temp_file_pid("trace.csv"), None);
        assert_eq!(temp_file_pid(".x.tmp"), None);
    }

    #[test]
    fn a_live_holder_is_refused_and_a_dead_ones_lock_taken_over() {
        let dir = std::env::temp_dir().join(format!("helictl-outdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // pid 1 is alive on every Unix
        std::fs::write(dir.join(LOCK_FILE), "1\n").unwrap();
        let e = OutDir::claim(&dir).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("pid 1"), "{e}");
        // a PID that cannot be alive
        std::fs::write(dir.join(LOCK_FILE), "4000000000\n").unwrap();
        std::fs::write(dir.join(".trace.csv.4000000000-3.tmp"), "x").unwrap();
        let held = OutDir::claim(&dir).unwrap();
        assert!(!dir.join(".trace.csv.4000000000-3.tmp").exists());
        drop(held);
        assert!(!dir.join(LOCK_FILE).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
