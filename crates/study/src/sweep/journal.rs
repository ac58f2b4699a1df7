//! The journal of a sweep: an append-only file of the rows of finished runs, so that a
//! sweep (or one shard of it) that was killed can be resumed without losing a run or
//! running one twice.
//!
//! # Format
//!
//! UTF-8 text, one JSON value per line. The first line is the [`JournalHeader`]: what sweep
//! and which runs the journal belongs to. Every further line is one finished run: the JSON
//! array of its `sweep.csv` cells (`["0","0","proposed",…]`), in the order the runs were
//! handed to the CSV writer. A line counts only once its newline is written, and each line
//! goes to the file in one `write` call, so a process killed at any moment leaves complete
//! lines followed by at most one partial line, which [`Journal::resume`] cuts off. The file
//! is synced to disk at most every [`SYNC_INTERVAL`], so a machine that fails loses at most
//! the runs of that interval (they are run again).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::{Selection, Sweep};

/// At most this long between two syncs of the journal to disk.
pub const SYNC_INTERVAL: Duration = Duration::from_secs(2);

/// The `format` field of a journal's header.
pub const JOURNAL_FORMAT: &str = "helictl-sweep-journal/1";

/// The first line of a journal: which sweep, which runs and which columns.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JournalHeader {
    /// Always [`JOURNAL_FORMAT`].
    pub format: String,
    /// helictl's version (rows of another version may differ).
    pub helictl_version: String,
    /// SHA-256 of the sweep file's bytes.
    pub sweep_sha256: String,
    /// SHA-256 of the base scenario's text.
    pub scenario_sha256: String,
    /// Runs of the whole sweep.
    pub runs_total: u64,
    /// The selected runs: first id.
    pub first: u64,
    /// The selected runs: distance between ids.
    pub step: u64,
    /// The selected runs: how many.
    pub len: u64,
    /// The row's columns (`Sweep::columns`).
    pub columns: Vec<String>,
}

impl JournalHeader {
    /// The header of a journal of `selection` of `sweep`.
    pub fn new(sweep: &Sweep, selection: &Selection, version: &str) -> JournalHeader {
        JournalHeader {
            format: JOURNAL_FORMAT.to_string(),
            helictl_version: version.to_string(),
            sweep_sha256: sweep.file_sha256.clone(),
            scenario_sha256: sweep.scenario_sha256.clone(),
            runs_total: sweep.total_runs(),
            first: selection.first,
            step: selection.step,
            len: selection.len,
            columns: sweep.columns(),
        }
    }

    /// The first field in which `found` differs from `self`, with both values.
    fn difference(&self, found: &JournalHeader) -> Option<(&'static str, String, String)> {
        let field = |name: &'static str, value: fn(&JournalHeader) -> String| {
            (name, value(self), value(found))
        };
        let pairs = [
            field("format", |h| h.format.clone()),
            field("sweep file SHA-256", |h| h.sweep_sha256.clone()),
            field("base scenario SHA-256", |h| h.scenario_sha256.clone()),
            field("helictl version", |h| h.helictl_version.clone()),
            field("run count", |h| h.runs_total.to_string()),
            field("selected runs (first, step, count)", |h| {
                format!("{}, {}, {}", h.first, h.step, h.len)
            }),
            field("columns", |h| h.columns.join(",")),
        ];
        pairs.into_iter().find(|(_, a, b)| a != b)
    }
}

/// Why a journal cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JournalError {
    /// The file could not be read or written.
    #[error("sweep journal {path}: {message}")]
    Io {
        /// The journal's path.
        path: String,
        /// The OS error.
        message: String,
    },
    /// The journal belongs to another sweep, shard or version.
    #[error(
        "sweep journal {path} belongs to a different sweep: its {field} is {found}, this sweep's is {expected}; resume only with the sweep file, shard and helictl that started it, or remove the journal to start again"
    )]
    Mismatch {
        /// The journal's path.
        path: String,
        /// The field that differs.
        field: String,
        /// This sweep's value.
        expected: String,
        /// The journal's value.
        found: String,
    },
    /// A line before the last is not a row of this sweep.
    #[error("sweep journal {path} line {line}: {message}")]
    Corrupt {
        /// The journal's path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// An open journal, appended to as runs finish.
pub struct Journal {
    path: PathBuf,
    file: File,
    last_sync: Instant,
}

/// The rows a journal already holds, by run id.
pub type JournalRows = BTreeMap<u64, Vec<String>>;

impl Journal {
    fn io(path: &Path, e: impl std::fmt::Display) -> JournalError {
        JournalError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// Starts a new journal at `path` (replacing any file there) with `header`.
    pub fn create(path: &Path, header: &JournalHeader) -> Result<Journal, JournalError> {
        let mut file = File::create(path).map_err(|e| Self::io(path, e))?;
        let mut line = serde_json::to_string(header).map_err(|e| Self::io(path, e))?;
        line.push('\n');
        file.write_all(line.as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(|e| Self::io(path, e))?;
        Ok(Journal {
            path: path.to_path_buf(),
            file,
            last_sync: Instant::now(),
        })
    }

    /// Opens the journal at `path` to continue it: its header must equal `header` (else
    /// [`JournalError::Mismatch`] names the first field that differs), every complete line
    /// must be a row of one of the selected runs, and a partial last line (a write cut
    /// short by a kill) is removed. Returns the journal, positioned at its end, and its rows.
    pub fn resume(
        path: &Path,
        header: &JournalHeader,
    ) -> Result<(Journal, JournalRows), JournalError> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| Self::io(path, e))?;
        let corrupt = |line: usize, message: String| JournalError::Corrupt {
            path: path.display().to_string(),
            line,
            message,
        };
        // Complete lines end with a newline; whatever follows the last one is cut off.
        let (text, complete, len) = complete_lines(&mut file, path, &corrupt)?;
        let mut lines = text.split(|&b| b == b'\n');
        let first = lines.next().filter(|l| !l.is_empty()).ok_or_else(|| {
            corrupt(
                1,
                "no header line (the journal was cut short before its first line)".into(),
            )
        })?;
        let found: JournalHeader = serde_json::from_slice(first)
            .map_err(|e| corrupt(1, format!("not a sweep journal header: {e}")))?;
        if let Some((field, expected, found)) = header.difference(&found) {
            return Err(JournalError::Mismatch {
                path: path.display().to_string(),
                field: field.to_string(),
                expected,
                found,
            });
        }
        let selection = Selection {
            first: header.first,
            step: header.step,
            len: header.len,
        };
        let mut rows = JournalRows::new();
        for (i, line) in lines.enumerate() {
            let n = i + 2;
            if line.is_empty() {
                continue;
            }
            let cells: Vec<String> =
                serde_json::from_slice(line).map_err(|e| corrupt(n, format!("not a row: {e}")))?;
            if cells.len() != header.columns.len() {
                return Err(corrupt(
                    n,
                    format!("{} cells for {} columns", cells.len(), header.columns.len()),
                ));
            }
            let id: u64 = cells[0]
                .parse()
                .map_err(|_| corrupt(n, format!("run id `{}` is not a number", cells[0])))?;
            let selected = id >= selection.first
                && (id - selection.first).is_multiple_of(selection.step.max(1))
                && (id - selection.first) / selection.step.max(1) < selection.len;
            if !selected {
                return Err(corrupt(
                    n,
                    format!("run {id} is not one of the selected runs"),
                ));
            }
            match rows.get(&id) {
                Some(prev) if *prev != cells => {
                    return Err(corrupt(
                        n,
                        format!("run {id} appears twice, with different rows"),
                    ));
                }
                Some(_) => {}
                None => {
                    rows.insert(id, cells);
                }
            }
        }
        if complete < len {
            file.set_len(complete).map_err(|e| Self::io(path, e))?;
        }
        file.seek(SeekFrom::End(0)).map_err(|e| Self::io(path, e))?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
                last_sync: Instant::now(),
            },
            rows,
        ))
    }

    /// Appends one finished run's row, in one write; syncs the file if the last sync is
    /// [`SYNC_INTERVAL`] old.
    pub fn append(&mut self, cells: &[String]) -> Result<(), JournalError> {
        let mut line = serde_json::to_string(cells).map_err(|e| Self::io(&self.path, e))?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(|e| Self::io(&self.path, e))?;
        if self.last_sync.elapsed() >= SYNC_INTERVAL {
            self.sync()?;
        }
        Ok(())
    }

    /// Syncs the journal to disk.
    pub fn sync(&mut self) -> Result<(), JournalError> {
        self.last_sync = Instant::now();
        self.file.sync_data().map_err(|e| Self::io(&self.path, e))
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The longest line a journal may have: a row of a sweep with hundreds of swept columns
/// is a few kB, so a longer line is not a journal's and is refused before it is held.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// The complete lines of `file` (each ending with a newline; the newline of the last one
/// left out), read from its start one at a time, none longer than [`MAX_LINE_BYTES`]: the
/// bytes, where they end (a partial last line after that is a write cut short) and the
/// file's length.
fn complete_lines(
    file: &mut File,
    path: &Path,
    corrupt: &dyn Fn(usize, String) -> JournalError,
) -> Result<(Vec<u8>, u64, u64), JournalError> {
    use std::io::BufRead;
    let len = file.metadata().map_err(|e| Journal::io(path, e))?.len();
    file.seek(SeekFrom::Start(0))
        .map_err(|e| Journal::io(path, e))?;
    let mut reader = std::io::BufReader::new(&mut *file);
    let (mut text, mut line) = (Vec::new(), Vec::new());
    let mut complete = 0u64;
    for n in 1.. {
        line.clear();
        let got = (&mut reader)
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut line)
            .map_err(|e| Journal::io(path, e))?;
        if line.last() != Some(&b'\n') {
            if got > MAX_LINE_BYTES {
                return Err(corrupt(
                    n,
                    format!("longer than {MAX_LINE_BYTES} bytes: not a journal line"),
                ));
            }
            break; // the end, or a last line cut short
        }
        complete += got as u64;
        text.extend_from_slice(&line);
    }
    text.pop(); // the last newline: `split` then gives the lines themselves
    Ok((text, complete, len))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> JournalHeader {
        JournalHeader {
            format: JOURNAL_FORMAT.into(),
            helictl_version: "0.1.0".into(),
            sweep_sha256: "aa".into(),
            scenario_sha256: "bb".into(),
            runs_total: 10,
            first: 1,
            step: 2,
            len: 5,
            columns: vec!["run_id".into(), "x".into()],
        }
    }

    /// A fresh folder for one test's journal (`name` unique per test) and the journal's path.
    fn scratch(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
        let dir = std::env::temp_dir().join(format!("helictl-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("j");
        (dir, path)
    }

    fn row(id: u64, x: &str) -> Vec<String> {
        vec![id.to_string(), x.to_string()]
    }

    #[test]
    fn rows_survive_a_cut_last_line_and_resume_appends() {
        let (dir, path) = scratch("journal");
        let mut j = Journal::create(&path, &header()).unwrap();
        j.append(&row(1, "a\nb \"q\"")).unwrap();
        j.append(&row(3, "c")).unwrap();
        drop(j);
        // a kill in the middle of the next write
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"[\"5\",\"d").unwrap();
        drop(f);
        let (mut j, rows) = Journal::resume(&path, &header()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[&1], row(1, "a\nb \"q\""));
        j.append(&row(5, "e")).unwrap();
        drop(j);
        let (_, rows) = Journal::resume(&path, &header()).unwrap();
        assert_eq!(rows.keys().copied().collect::<Vec<_>>(), vec![1, 3, 5]);
        assert_eq!(rows[&5], row(5, "e"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn another_sweep_or_a_bad_row_is_refused() {
        let (dir, path) = scratch("journal2");
        let mut j = Journal::create(&path, &header()).unwrap();
        j.append(&row(1, "a")).unwrap();
        drop(j);
        let other = JournalHeader {
            sweep_sha256: "cc".into(),
            ..header()
        };
        let err = Journal::resume(&path, &other).err().unwrap();
        assert!(
            matches!(&err, JournalError::Mismatch { field, .. } if field == "sweep file SHA-256"),
            "{err}"
        );
        assert!(
            err.to_string().contains("aa") && err.to_string().contains("cc"),
            "{err}"
        );
        let shard = JournalHeader {
            first: 0,
            ..header()
        };
        let err = Journal::resume(&path, &shard).err().unwrap().to_string();
        assert!(err.contains("selected runs"), "{err}");
        // run 2 is not in the selection 1, 3, 5, 7, 9
        let mut j = Journal::resume(&path, &header()).unwrap().0;
        j.append(&row(2, "x")).unwrap();
        drop(j);
        let err = Journal::resume(&path, &header()).err().unwrap().to_string();
        assert!(err.contains("line 3") && err.contains("run 2"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
