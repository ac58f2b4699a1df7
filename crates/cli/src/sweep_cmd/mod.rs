//! `helictl sweep` and `helictl merge`: parameter sweeps run in parallel, one row per run,
//! optionally one shard of a cluster array job; and the merge of the shards.
//!
//! Files in the output directory:
//!
//! - `sweep.csv` + `sweep.json` (a whole sweep, or the merge of its shards), or
//!   `sweep-shard-I-of-N.csv` + `sweep-shard-I-of-N.json` (shard I: runs r with r mod N = I);
//!   the JSON sidecar records the SHA-256 of the sweep file and of the base scenario, the
//!   helictl version, the shard, the run counts and the wall time;
//! - `sweep.journal` (or `sweep-shard-I-of-N.journal`): the append-only journal of finished
//!   runs (`helictl_study::sweep::journal`), written as the runs finish; `--resume` continues
//!   from it;
//! - `sweep.parquet` (or `sweep-shard-I-of-N.parquet`) with `--format parquet`: the table
//!   of the CSV as Parquet;
//! - `sweep-run-ID.csv` for `--only ID`;
//! - `traces/run-ID.csv` (`.parquet` with `--format parquet`, `.mcap` with `--format mcap`)
//!   with `--keep-traces`.
//!
//! Runs that fail are rows (status `error` or `incomplete`, with the message); the command
//! exits 0 once every row is written. Bad input (the sweep file, the shard settings, a run 0
//! that does not parse, a journal of another sweep) exits 2 before anything runs; an output
//! error exits 1. SIGTERM (what Slurm sends at a time limit or a preemption) or SIGINT stops
//! the sweep: no run starts after it, the runs in flight finish and are journaled, and the
//! command exits 3 without a CSV; `--resume` then continues it. The CSV of a resumed sweep
//! equals an uninterrupted one's byte for byte.
//!
//! The shard is taken from `--shard-index/--shard-count`, else from the environment:
//! `SLURM_ARRAY_TASK_ID` with `SLURM_ARRAY_TASK_COUNT` (the array must be `0-(N-1)`);
//! `JOB_COMPLETION_INDEX` (Kubernetes Indexed Jobs) with `HELICTL_SHARD_COUNT`;
//! `AWS_BATCH_JOB_ARRAY_INDEX` with `AWS_BATCH_JOB_ARRAY_SIZE` or `HELICTL_SHARD_COUNT`;
//! `HELICTL_SHARD_INDEX` with `HELICTL_SHARD_COUNT`. A flag overrides its variable.

mod merge;
mod shard;
mod signal;
mod stats;
mod table;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::anyhow;
use helictl_control::trace::Trace;
use helictl_study::sweep::journal::{Journal, JournalError, JournalHeader, JournalRows};
use helictl_study::sweep::{self, RunList, RunRecord, Selection, SinkError, Sweep};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use crate::errors::{CliError, CliResult, failed, input};
use crate::output::{TraceFormat, ensure_dir, write_atomic_with, write_json, write_trace_file};

pub use merge::merge;

#[cfg(test)]
use merge::shard_of_name;
pub use shard::resolve_shard;
use stats::Stats;

/// Arguments of `helictl sweep`.
// The doc comments of the arguments are clap's `--help` text, written for a terminal
// (`[[case]]`, `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(clap::Args)]
pub struct SweepArgs {
    /// Sweep file (format: sweeps/README.md).
    pub sweep: PathBuf,
    /// Output directory (default: out/sweep-<file stem>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: every core).
    #[arg(long, short = 'j', value_name = "N")]
    pub jobs: Option<usize>,
    /// Run only this run (writes DIR/sweep-run-<ID>.csv, the same row as in the sweep).
    #[arg(long, value_name = "RUN_ID", conflicts_with_all = ["shard_index", "shard_count"])]
    pub only: Option<u64>,
    /// Also write every run's trace as DIR/traces/run-<ID>.csv (or .parquet).
    #[arg(long)]
    pub keep_traces: bool,
    /// Format of the kept traces; `parquet` also writes the table as sweep.parquet (beside
    /// sweep.csv, which a merge and a resume read).
    #[arg(long, value_enum, default_value_t)]
    pub format: TraceFormat,
    /// Continue a sweep (or shard) that was stopped or killed: the runs in its journal
    /// (DIR/sweep[-shard-I-of-N].journal) are kept, the others run; the journal must be of
    /// the same sweep file, shard and helictl. Without a journal the sweep starts afresh.
    #[arg(long, conflicts_with = "only")]
    pub resume: bool,
    /// Replace the files of another sweep, run or flight found in the output folder (without
    /// it such a folder is refused; a rerun of the same sweep file replaces its own).
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// This shard's index I in 0..N (default: from the scheduler's environment).
    #[arg(long, value_name = "I")]
    pub shard_index: Option<u64>,
    /// Number of shards N (default: from the scheduler's environment).
    #[arg(long, value_name = "N")]
    pub shard_count: Option<u64>,
}

/// Arguments of `helictl merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard directories (every sweep-shard-I-of-N.csv in them) or shard files.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Merged file (default: sweep.csv in the first directory, or beside the first file).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// `parquet` also writes the merged table as Parquet beside it (sweep.parquet).
    #[arg(long, value_enum, default_value_t)]
    pub format: TraceFormat,
    /// The sweep file the shards ran (default: the path their sidecars record, or that
    /// file's name beside the first shard); every row's controller and swept values are
    /// recomputed from it and checked.
    #[arg(long, value_name = "FILE")]
    pub sweep: Option<PathBuf>,
}

/// The sidecar JSON of a shard (or of a whole or merged sweep).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardInfo {
    /// helictl's version.
    pub helictl_version: String,
    /// The sweep file as given.
    pub sweep_file: String,
    /// SHA-256 of the sweep file's bytes.
    pub sweep_sha256: String,
    /// Base scenario (preset or path).
    pub scenario: String,
    /// SHA-256 of the base scenario's text.
    pub scenario_sha256: String,
    /// Runs of the whole sweep.
    pub runs_total: u64,
    /// This shard's index.
    pub shard_index: u64,
    /// Number of shards.
    pub shard_count: u64,
    /// Rows in this file.
    pub runs: u64,
    /// Rows with status ok.
    pub ok: u64,
    /// Rows with status incomplete.
    pub incomplete: u64,
    /// Rows with status error.
    pub error: u64,
    /// Wall time (s; the sum over shards for a merge).
    pub wall_time_s: f64,
    /// Worker threads (0 for a merge).
    pub threads: usize,
    /// For a merge: the number of shards merged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged_from: Option<u64>,
}

/// Quotes a word for a POSIX shell if it needs it.
fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./=:,+@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The marker of a sweep stopped by a signal before its last run.
#[derive(Debug)]
struct StoppedEarly;

impl std::fmt::Display for StoppedEarly {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stopped by a signal")
    }
}

impl std::error::Error for StoppedEarly {}

/// A sweep output error: the run id's row could not be written.
fn sweep_error(e: sweep::SweepError) -> crate::errors::CliError {
    match e {
        sweep::SweepError::Output { .. } => failed(e),
        other => input(other),
    }
}

/// What one invocation of `helictl sweep` runs: the checked sweep, the runs selected (all,
/// one shard or `--only` one) and the worker pool.
struct Plan {
    sw: Sweep,
    total: u64,
    shard: Option<shard::Shard>,
    selection: Selection,
    /// The stem of the output files (`sweep`, `sweep-shard-I-of-N`, `sweep-run-ID`).
    base_name: String,
    /// The value of the `shard` column.
    shard_col: u64,
    pool: rayon::ThreadPool,
    threads: usize,
}

impl Plan {
    /// Loads and checks the sweep and the arguments; nothing is written.
    fn new(a: &SweepArgs) -> Result<Plan, CliError> {
        let sw = Sweep::load(&a.sweep).map_err(input)?;
        sw.check().map_err(input)?;
        let total = sw.total_runs();
        // One run alone ignores the scheduler's variables (--only conflicts with the flags).
        let shard = match a.only {
            Some(_) => None,
            None => resolve_shard(a.shard_index, a.shard_count, &|v| std::env::var(v).ok())
                .map_err(|e| input(anyhow!(e)))?,
        };
        if let Some(id) = a.only
            && id >= total
        {
            return Err(input(anyhow!(
                "--only {id}: the sweep has {total} runs (ids 0..={})",
                total.saturating_sub(1)
            )));
        }
        let pool = crate::pool::worker_pool(a.jobs)?;
        let threads = pool.current_num_threads();
        let (selection, base_name, shard_col) = match (a.only, &shard) {
            (Some(id), _) => (Selection::only(id), format!("sweep-run-{id}"), 0),
            (None, Some(s)) => (
                Selection::shard(total, s.index, s.count),
                format!("sweep-shard-{}-of-{}", s.index, s.count),
                s.index,
            ),
            (None, None) => (Selection::all(total), "sweep".to_string(), 0),
        };
        Ok(Plan {
            sw,
            total,
            shard,
            selection,
            base_name,
            shard_col,
            pool,
            threads,
        })
    }

    /// The line that says what runs, on stderr.
    fn announce(&self, a: &SweepArgs) {
        let (total, selection) = (self.total, &self.selection);
        let what = match &self.shard {
            Some(s) => format!(
                "shard {} of {} ({} of {total} runs; from {})",
                s.index, s.count, selection.len, s.source
            ),
            None if a.only.is_some() => format!("run {} of {total}", selection.first),
            None => format!("{total} runs"),
        };
        eprintln!(
            "sweep {}: {what}, {} controller(s) × {} grid point(s) × {} draw(s), {} thread(s)",
            a.sweep.display(),
            self.sw.controllers.len(),
            self.sw.grid_points(),
            self.sw.draws,
            self.threads
        );
    }
}

/// The output files of a sweep (SPEC of the module docs) and the CSV's columns.
struct Files {
    traces_dir: PathBuf,
    csv: PathBuf,
    json: PathBuf,
    journal: PathBuf,
    columns: Vec<String>,
    /// The output folder's lock, held for the whole sweep.
    _lock: crate::outdir::OutDir,
}

impl Files {
    /// Creates the output directory (and `traces/` with `--keep-traces`).
    fn create(a: &SweepArgs, plan: &Plan) -> Result<Files, CliError> {
        let stem = a
            .sweep
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("sweep");
        let out = a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(format!("sweep-{stem}")));
        let base_name = &plan.base_name;
        // one writer per table: the shards of one sweep share the folder
        let lock = crate::outdir::OutDir::claim_named(&out, &format!(".{base_name}.lock"))?;
        let traces_dir = out.join("traces");
        let files = Files {
            traces_dir,
            csv: out.join(format!("{base_name}.csv")),
            json: out.join(format!("{base_name}.json")),
            journal: out.join(format!("{base_name}.journal")),
            columns: plan.sw.columns(),
            _lock: lock,
        };
        if !a.resume && a.only.is_none() {
            let foreign = files.foreign(&out, plan);
            crate::outdir::refuse_foreign(&out, &foreign, a.force)?;
        }
        if a.keep_traces {
            ensure_dir(&files.traces_dir).map_err(failed)?;
        }
        Ok(files)
    }

    /// The files in the folder `out` of another sweep (the sidecar's or the journal's
    /// SHA-256 of the sweep file or base scenario differs from this sweep's, or a table with
    /// neither to vouch for it), with the traces of that sweep, and a run's or flight's files.
    fn foreign(&self, out: &Path, plan: &Plan) -> Vec<crate::outdir::Foreign> {
        use crate::outdir::{Foreign, RUN_FILES};
        let (sweep, scenario) = (&plan.sw.file_sha256, &plan.sw.scenario_sha256);
        let differs = |s: &str, c: &str| {
            (s != sweep.as_str() || c != scenario.as_str()).then(|| {
                format!("another sweep's (sweep file SHA-256 {s}, base scenario SHA-256 {c})")
            })
        };
        let mut whose: Option<String> = None;
        if let Some(info) = read_sidecar_head(&self.json) {
            whose = differs(&info.0, &info.1);
        } else if let Some(h) = read_journal_head(&self.journal) {
            whose = differs(&h.0, &h.1);
        } else if self.csv.exists() {
            whose = Some("a sweep table with no sidecar or journal to say whose it is".into());
        } else if self.json.exists() || self.journal.exists() {
            whose = Some("a sidecar or journal that does not parse".into());
        }
        let mut foreign: Vec<Foreign> = Vec::new();
        if let Some(w) = whose {
            let mine = [
                self.csv.clone(),
                self.csv.with_extension("parquet"),
                self.json.clone(),
                self.journal.clone(),
                self.traces_dir.clone(),
            ];
            foreign.extend(
                mine.into_iter()
                    .filter(|p| p.exists())
                    .map(|p| Foreign::new(p, w.clone())),
            );
        }
        foreign.extend(crate::outdir::present(
            out,
            &RUN_FILES,
            "a run's or flight's",
        ));
        foreign
    }

    /// Removes a sidecar left by an earlier run of this shard: it must not vouch for the new
    /// file before that is complete.
    fn remove_stale(&self) -> Result<(), CliError> {
        for stale in [self.json.clone(), self.csv.with_extension("parquet")] {
            match std::fs::remove_file(&stale) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(failed(anyhow!("cannot remove {}: {e}", stale.display())));
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// The journal of finished runs (not for `--only`), resumed or started afresh, and the rows
/// it already holds.
fn open_journal(
    a: &SweepArgs,
    plan: &Plan,
    files: &Files,
    header: &JournalHeader,
) -> Result<(Option<Journal>, JournalRows), CliError> {
    if a.only.is_some() {
        Ok((None, JournalRows::new()))
    } else if a.resume && files.journal.exists() {
        let (j, rows) = Journal::resume(&files.journal, header).map_err(|e| match e {
            JournalError::Io { .. } => failed(e),
            other => input(other),
        })?;
        // A journaled row goes into sweep.csv as it is: every cell must be one this sweep
        // writes (a flipped digit in a swept value, a status or a metric is refused).
        for (id, cells) in &rows {
            let cells: Vec<&str> = cells.iter().map(String::as_str).collect();
            plan.sw
                .check_row(&cells, Some(plan.shard_col))
                .map_err(|e| {
                    input(anyhow!(
                        "{}: the row of run {id}, {e}; the journal is not this sweep's as written (remove it to start afresh)",
                        files.journal.display()
                    ))
                })?;
        }
        Ok((Some(j), rows))
    } else {
        let j = Journal::create(&files.journal, header).map_err(failed)?;
        Ok((Some(j), JournalRows::new()))
    }
}

/// The selected runs that the journal does not hold yet.
fn remaining_runs(selection: &Selection, done: &JournalRows) -> RunList {
    if done.is_empty() {
        RunList::Selection(*selection)
    } else {
        RunList::Ids(
            selection
                .iter()
                .filter(|id| !done.contains_key(id))
                .collect(),
        )
    }
}

/// Writes run `id`'s trace into the traces directory (`--keep-traces`).
fn keep_trace(files: &Files, format: TraceFormat, id: u64, trace: &Trace) -> Result<(), SinkError> {
    let trace_ext = format.extension();
    let path = files.traces_dir.join(format!("run-{id}.{trace_ext}"));
    // The message with its causes, as the command prints errors.
    write_trace_file(&path, trace, format).map_err(|e| SinkError::trace(format!("{e:#}")))
}

/// Tells (on stderr) how far the resumed sweep's journal got.
fn resume_note(plan: &Plan, files: &Files, done_rows: &JournalRows, remaining: &RunList) {
    eprintln!(
        "resuming {}: {} of {} runs done, {} to run",
        files.journal.display(),
        done_rows.len(),
        plan.selection.len,
        remaining.len()
    );
}

/// Runs the remaining runs: each row journaled and, for a fresh sweep, streamed into the CSV
/// as it comes (a resumed one writes the CSV from the journal afterwards, see
/// [`csv_from_journal`]). Returns the row of `--only`.
fn run_rows(
    a: &SweepArgs,
    quiet: bool,
    plan: &Plan,
    files: &Files,
    mut journal: Option<Journal>,
    done_rows: &JournalRows,
    stats: &mut Stats,
) -> Result<Option<Vec<String>>, CliError> {
    let remaining = remaining_runs(&plan.selection, done_rows);
    if !quiet && a.resume {
        resume_note(plan, files, done_rows, &remaining);
    }
    let bar = progress_bar(quiet, plan.selection.len, done_rows.len() as u64);
    let done = |_: &RunRecord| bar.inc(1);
    let write_one = |id: u64, trace: &Trace| keep_trace(files, a.format, id, trace);
    let traces: Option<sweep::TraceSink<'_>> = if a.keep_traces {
        Some(&write_one)
    } else {
        None
    };

    files.remove_stale()?;
    let sw = &plan.sw;
    let mut only_row: Option<Vec<String>> = None;
    let stop = signal::stop_on_term();
    let stream_csv = done_rows.is_empty();
    let mut run_error = None;
    let mut handed = 0u64;
    let mut body = |wtr: Option<&mut csv::Writer<&mut dyn std::io::Write>>| -> anyhow::Result<()> {
        let mut wtr = wtr;
        if let Some(w) = wtr.as_deref_mut() {
            w.write_record(&files.columns)?;
        }
        let result = sweep::execute_list(
            sw,
            &remaining,
            &plan.pool,
            traces,
            Some(&done),
            sweep::Stop::finishing(stop),
            |rec| {
                let cells = sw.cells(&rec, plan.shard_col);
                if let Some(j) = journal.as_mut() {
                    j.append(&cells).map_err(SinkError::row)?;
                }
                if let Some(w) = wtr.as_deref_mut() {
                    w.write_record(&cells).map_err(SinkError::row)?;
                    stats.add(&cells);
                }
                if a.only.is_some() {
                    only_row = Some(cells);
                }
                Ok(())
            },
        );
        match result {
            Ok(n) => handed = n,
            Err(e) => {
                let msg = e.to_string();
                run_error = Some(e);
                return Err(anyhow!(msg));
            }
        }
        if let Some(j) = journal.as_mut() {
            j.sync()?;
        }
        if handed < remaining.len() {
            // Stopped by a signal: the journal has every finished run; no CSV yet.
            return Err(anyhow::Error::new(StoppedEarly));
        }
        if let Some(w) = wtr {
            w.flush()?;
        }
        Ok(())
    };
    let outcome = if stream_csv {
        write_atomic_with(&files.csv, |w| {
            let mut wtr = csv::Writer::from_writer(w);
            body(Some(&mut wtr))
        })
    } else {
        body(None)
    };
    bar.finish_and_clear();
    match outcome {
        Ok(()) => Ok(only_row),
        Err(e) => Err(run_failure(
            e,
            run_error,
            done_rows.len() as u64 + handed,
            plan,
            files,
        )),
    }
}

/// The progress bar of `runs` runs, `done` of them already in the journal (hidden if quiet).
fn progress_bar(quiet: bool, runs: u64, done: u64) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(runs);
    b.set_style(crate::progress::style());
    b.set_message("sweep");
    b.set_position(done);
    b
}

/// The command's error when the runs did not all finish: stopped by a signal after
/// `finished` runs (exit 3, resumable), a run's row or trace that could not be written
/// (`run_error`), or an output error of the CSV.
fn run_failure(
    e: anyhow::Error,
    run_error: Option<sweep::SweepError>,
    finished: u64,
    plan: &Plan,
    files: &Files,
) -> CliError {
    if e.downcast_ref::<StoppedEarly>().is_some() {
        return CliError::Stopped(anyhow!(
            "sweep stopped by a signal after {finished} of {} runs (the runs in flight finished); their rows are in {}: continue with the same command and --resume",
            plan.selection.len,
            files.journal.display()
        ));
    }
    match run_error {
        Some(se) => sweep_error(se),
        None => failed(e),
    }
}

/// The CSV of a resumed sweep, from its journal (its old rows and the new ones, in run-id
/// order), which must hold every selected run.
fn csv_from_journal(
    plan: &Plan,
    files: &Files,
    header: &JournalHeader,
    stats: &mut Stats,
) -> Result<(), CliError> {
    let (_, rows) = Journal::resume(&files.journal, header).map_err(failed)?;
    if rows.len() as u64 != plan.selection.len {
        return Err(failed(anyhow!(
            "{} holds {} of the {} runs after the resumed sweep",
            files.journal.display(),
            rows.len(),
            plan.selection.len
        )));
    }
    write_atomic_with(&files.csv, |w| {
        let mut wtr = csv::Writer::from_writer(w);
        wtr.write_record(&files.columns)?;
        for cells in rows.values() {
            wtr.write_record(cells)?;
            stats.add(cells);
        }
        wtr.flush()?;
        Ok(())
    })
    .map_err(failed)
}

/// The sidecar JSON of a whole sweep or a shard.
fn write_info(
    a: &SweepArgs,
    plan: &Plan,
    files: &Files,
    (ok, incomplete, error): (u64, u64, u64),
    wall: f64,
) -> Result<(), CliError> {
    let (index, count) = plan.shard.as_ref().map_or((0, 1), |s| (s.index, s.count));
    let info = ShardInfo {
        helictl_version: env!("CARGO_PKG_VERSION").to_string(),
        sweep_file: a.sweep.display().to_string(),
        sweep_sha256: plan.sw.file_sha256.clone(),
        scenario: plan.sw.scenario.clone(),
        scenario_sha256: plan.sw.scenario_sha256.clone(),
        runs_total: plan.total,
        shard_index: index,
        shard_count: count,
        runs: plan.selection.len,
        ok,
        incomplete,
        error,
        wall_time_s: wall,
        threads: plan.threads,
        merged_from: None,
    };
    write_json(&files.json, &info).map_err(failed)
}

/// What a sweep prints on stdout: the `--only` row, or the statistics table; unless quiet,
/// the counts, the CSV written and how to reproduce a notable run alone.
#[allow(clippy::too_many_arguments)]
fn print_results(
    a: &SweepArgs,
    quiet: bool,
    plan: &Plan,
    files: &Files,
    stats: &Stats,
    only_row: Option<&[String]>,
    from_journal: usize,
    wall: f64,
) {
    if let Some(row) = only_row {
        for (c, v) in files.columns.iter().zip(row) {
            if !v.is_empty() {
                println!("{c} = {v}");
            }
        }
    } else {
        print!("{stats}");
    }
    if quiet {
        return;
    }
    let (ok, incomplete, error) = stats.counts();
    let (runs, threads) = (plan.selection.len, plan.threads);
    let rate = (runs - from_journal as u64) as f64 / wall.max(1e-9);
    let resumed = if from_journal == 0 {
        String::new()
    } else {
        format!(" ({from_journal} of them from the journal)")
    };
    println!(
        "{runs} runs{resumed} in {wall:.2} s ({rate:.1} runs/s, {threads} threads): {ok} ok, {incomplete} incomplete, {error} error"
    );
    println!("wrote {}", files.csv.display());
    let pick = match (stats.first_bad, stats.slowest) {
        (Some((id, st)), _) => Some((id, format!("first run with status {}", st.as_str()))),
        (None, Some((id, _))) if a.only.is_none() => {
            Some((id, "the slowest to settle".to_string()))
        }
        _ => None,
    };
    if let Some((id, why)) = pick {
        println!("reproduce run {id} ({why}) alone:");
        for line in reproduce(&plan.sw, a, id) {
            println!("  {line}");
        }
    }
}

/// Runs `helictl sweep`: plan, output files, journal, the runs, the CSV (from the journal
/// when resumed), the Parquet table and the sidecar, then the printed results.
pub fn sweep(a: &SweepArgs, quiet: bool) -> CliResult {
    let plan = Plan::new(a)?;
    let files = Files::create(a, &plan)?;
    if !quiet {
        plan.announce(a);
    }
    let header = JournalHeader::new(&plan.sw, &plan.selection, env!("CARGO_PKG_VERSION"));
    let (journal, done_rows) = open_journal(a, &plan, &files, &header)?;
    let mut stats = Stats::new(&plan.sw.controllers, &files.columns);
    let start = Instant::now();
    let only_row = run_rows(a, quiet, &plan, &files, journal, &done_rows, &mut stats)?;
    if !done_rows.is_empty() {
        csv_from_journal(&plan, &files, &header, &mut stats)?;
    }
    if a.format == TraceFormat::Parquet && a.only.is_none() {
        table::csv_to_parquet(&files.csv, &files.csv.with_extension("parquet")).map_err(failed)?;
    }
    let wall = start.elapsed().as_secs_f64();
    if a.only.is_none() {
        write_info(a, &plan, &files, stats.counts(), wall)?;
    }
    print_results(
        a,
        quiet,
        &plan,
        &files,
        &stats,
        only_row.as_deref(),
        done_rows.len(),
        wall,
    );
    Ok(())
}

/// The two command lines that repeat run `id` alone.
fn reproduce(sw: &Sweep, a: &SweepArgs, id: u64) -> Vec<String> {
    let mut first = format!(
        "helictl sweep {} --only {id}",
        shell_quote(&a.sweep.display().to_string())
    );
    if let Some(o) = &a.out {
        first.push_str(&format!(" --out {}", shell_quote(&o.display().to_string())));
    }
    let Ok(spec) = sw.spec(id) else {
        return vec![first];
    };
    let mut second = format!("helictl run {}", shell_quote(&sw.scenario));
    if let Some(c) = &sw.case {
        second.push_str(&format!(" --case {}", shell_quote(c)));
    }
    second.push_str(&format!(" --controller {}", shell_quote(&spec.controller)));
    for o in sw.overrides(&spec) {
        second.push_str(&format!(" --set {}", shell_quote(&o)));
    }
    vec![first, second]
}

/// At most this many bytes of a sidecar or of a journal's first line are read to tell whose
/// sweep they are.
const HEAD_LIMIT: u64 = 1 << 20;

/// The sweep file's and base scenario's SHA-256 recorded in a sidecar ([`ShardInfo`]).
fn read_sidecar_head(path: &Path) -> Option<(String, String)> {
    let text = helictl_scenario::read_capped(path).ok()?;
    let info: ShardInfo = serde_json::from_str(&text).ok()?;
    Some((info.sweep_sha256, info.scenario_sha256))
}

/// The sweep file's and base scenario's SHA-256 in a journal's header line.
fn read_journal_head(path: &Path) -> Option<(String, String)> {
    use std::io::{BufRead, Read};
    let file = std::fs::File::open(path).ok()?;
    let mut line = String::new();
    std::io::BufReader::new(file.take(HEAD_LIMIT))
        .read_line(&mut line)
        .ok()?;
    let h: JournalHeader = serde_json::from_str(line.trim_end()).ok()?;
    Some((h.sweep_sha256, h.scenario_sha256))
}

#[cfg(test)]
mod tests {
    use super::stats::quantile;
    use super::*;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let v: Vec<(String, String)> = vars
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        move |k| v.iter().find(|(a, _)| a == k).map(|(_, b)| b.clone())
    }

    #[test]
    fn shard_from_flags_and_schedulers() {
        let none = env(&[]);
        assert_eq!(resolve_shard(None, None, &none), Ok(None));
        let s = resolve_shard(Some(1), Some(3), &none).unwrap().unwrap();
        assert_eq!((s.index, s.count), (1, 3));
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
        ]);
        let s = resolve_shard(None, None, &slurm).unwrap().unwrap();
        assert_eq!((s.index, s.count), (5, 8));
        assert!(s.source.contains("SLURM_ARRAY_TASK_ID"), "{}", s.source);
        // --array=1-8, --array=5 (one task redone), --array=0-14:2: refused, with the fix.
        for (id, count, min, max) in [
            ("8", "8", "1", "8"),
            ("5", "1", "5", "5"),
            ("4", "8", "0", "14"),
        ] {
            let e = resolve_shard(
                None,
                None,
                &env(&[
                    ("SLURM_ARRAY_TASK_ID", id),
                    ("SLURM_ARRAY_TASK_COUNT", count),
                    ("SLURM_ARRAY_TASK_MIN", min),
                    ("SLURM_ARRAY_TASK_MAX", max),
                ]),
            )
            .unwrap_err();
            assert!(
                e.contains("--array=0-") && e.contains("--shard-index"),
                "{e}"
            );
        }
        // Flags redo one shard inside such an array task.
        let redo = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
        ]);
        let s = resolve_shard(Some(5), Some(8), &redo).unwrap().unwrap();
        assert_eq!((s.index, s.count), (5, 8));
        let k8s = env(&[("JOB_COMPLETION_INDEX", "2"), ("HELICTL_SHARD_COUNT", "4")]);
        let s = resolve_shard(None, None, &k8s).unwrap().unwrap();
        assert_eq!((s.index, s.count), (2, 4));
        let k8s_no_count = env(&[("JOB_COMPLETION_INDEX", "2")]);
        let e = resolve_shard(None, None, &k8s_no_count).unwrap_err();
        assert!(e.contains("--shard-count"), "{e}");
        let s = resolve_shard(None, Some(4), &k8s_no_count)
            .unwrap()
            .unwrap();
        assert_eq!((s.index, s.count), (2, 4));
        let aws = env(&[
            ("AWS_BATCH_JOB_ARRAY_INDEX", "3"),
            ("AWS_BATCH_JOB_ARRAY_SIZE", "10"),
        ]);
        let s = resolve_shard(None, None, &aws).unwrap().unwrap();
        assert_eq!((s.index, s.count), (3, 10));
        // Flags win over the environment.
        let s = resolve_shard(Some(0), Some(2), &slurm).unwrap().unwrap();
        assert_eq!((s.index, s.count), (0, 2));
        assert!(resolve_shard(Some(3), Some(3), &none).is_err());
        assert!(resolve_shard(None, Some(3), &none).is_err());
        assert!(resolve_shard(Some(0), Some(0), &none).is_err());
        let bad = env(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert!(
            resolve_shard(None, None, &bad)
                .unwrap_err()
                .contains("SLURM_ARRAY_TASK_ID")
        );
        // A count alone in the environment does not shard.
        let count_only = env(&[("HELICTL_SHARD_COUNT", "4")]);
        assert_eq!(resolve_shard(None, None, &count_only), Ok(None));
    }

    #[test]
    fn quoting_and_quantiles() {
        assert_eq!(shell_quote("sim.duration=0.5"), "sim.duration=0.5");
        assert_eq!(
            shell_quote("initial.q1=[0.1, 0.2]"),
            "'initial.q1=[0.1, 0.2]'"
        );
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(quantile(&v, 0.5), 5.0);
        assert_eq!(quantile(&v, 0.95), 10.0);
        assert_eq!(quantile(&[3.0], 0.95), 3.0);
        assert_eq!(shard_of_name("sweep-shard-2-of-8.csv"), Some((2, 8)));
        assert_eq!(shard_of_name("sweep.csv"), None);
    }
}
