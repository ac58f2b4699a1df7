//! `helictl sweep` and `helictl merge`: parameter sweeps run in parallel, one row per run,
//! optionally one shard of a cluster array job; and the merge of the shards.
//!
//! Files in the output directory:
//!
//! - `sweep.csv` + `sweep.json` (a whole sweep, or the merge of its shards), or
//!   `sweep-shard-I-of-N.csv` + `sweep-shard-I-of-N.json` (shard I: runs r with r mod N = I);
//!   the JSON sidecar records the SHA-256 of the sweep file and of the base scenario, the
//!   helictl version, the shard, the run counts and the wall time;
//! - `sweep-run-ID.csv` for `--only ID`;
//! - `traces/run-ID.csv` with `--keep-traces`.
//!
//! Runs that fail are rows (status `error` or `incomplete`, with the message); the command
//! exits 0 once every row is written. Bad input (the sweep file, the shard settings, a run 0
//! that does not parse) exits 2 before anything runs; an output error exits 1.
//!
//! The shard is taken from `--shard-index/--shard-count`, else from the environment:
//! `SLURM_ARRAY_TASK_ID` with `SLURM_ARRAY_TASK_COUNT` (the array must be `0-(N-1)`);
//! `JOB_COMPLETION_INDEX` (Kubernetes Indexed Jobs) with `HELICTL_SHARD_COUNT`;
//! `AWS_BATCH_JOB_ARRAY_INDEX` with `AWS_BATCH_JOB_ARRAY_SIZE` or `HELICTL_SHARD_COUNT`;
//! `HELICTL_SHARD_INDEX` with `HELICTL_SHARD_COUNT`. A flag overrides its variable.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow};
use helictl_sim::csvio::write_trace;
use helictl_sim::sweep::{self, RunRecord, RunStatus, Selection, Sweep};
use helictl_sim::trace::Trace;
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic_with, write_json};

/// Arguments of `helictl sweep`.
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
    /// Also write every run's trace as DIR/traces/run-<ID>.csv.
    #[arg(long)]
    pub keep_traces: bool,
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

/// The shard of this process: index, count and where they came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shard {
    /// Index I.
    pub index: u64,
    /// Count N.
    pub count: u64,
    /// `flags`, or the environment variables used.
    pub source: String,
}

/// `SCHEDULERS[i] = (index variable, count variables)`, in order of precedence.
const SCHEDULERS: [(&str, &[&str]); 4] = [
    ("SLURM_ARRAY_TASK_ID", &["SLURM_ARRAY_TASK_COUNT"]),
    ("JOB_COMPLETION_INDEX", &["HELICTL_SHARD_COUNT"]),
    (
        "AWS_BATCH_JOB_ARRAY_INDEX",
        &["AWS_BATCH_JOB_ARRAY_SIZE", "HELICTL_SHARD_COUNT"],
    ),
    ("HELICTL_SHARD_INDEX", &["HELICTL_SHARD_COUNT"]),
];

/// Resolves the shard from the flags and the environment (`env` looks a variable up); `None`
/// means the whole sweep.
pub fn resolve_shard(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, String> {
    let num = |var: &str| -> Result<Option<u64>, String> {
        match env(var) {
            None => Ok(None),
            Some(s) if s.trim().is_empty() => Ok(None),
            Some(s) => s.trim().parse::<u64>().map(Some).map_err(|_| {
                format!("environment variable {var} = `{s}` is not a non-negative integer")
            }),
        }
    };
    let mut sources = Vec::new();
    let mut env_index = None;
    let mut env_count = None;
    for (ivar, cvars) in SCHEDULERS {
        if let Some(i) = num(ivar)? {
            if ivar == "SLURM_ARRAY_TASK_ID" && index.is_none() {
                check_slurm_array(&num)?;
            }
            env_index = Some((i, ivar));
            for cvar in cvars {
                if let Some(n) = num(cvar)? {
                    env_count = Some((n, *cvar));
                    break;
                }
            }
            break;
        }
    }
    if env_count.is_none()
        && let Some(n) = num("HELICTL_SHARD_COUNT")?
    {
        env_count = Some((n, "HELICTL_SHARD_COUNT"));
    }
    let index = match (index, env_index) {
        (Some(i), _) => {
            sources.push("--shard-index".to_string());
            Some(i)
        }
        (None, Some((i, var))) => {
            sources.push(var.to_string());
            Some(i)
        }
        (None, None) => None,
    };
    let count = match (count, env_count) {
        (Some(n), _) => {
            sources.push("--shard-count".to_string());
            Some(n)
        }
        // A count from the environment alone (no index anywhere) does not shard.
        (None, Some((n, var))) if index.is_some() => {
            sources.push(var.to_string());
            Some(n)
        }
        _ => None,
    };
    match (index, count) {
        (None, None) => Ok(None),
        (Some(i), None) => Err(format!(
            "shard index {i} (from {}) but no shard count: pass --shard-count N or set HELICTL_SHARD_COUNT",
            sources.join(", ")
        )),
        (None, Some(n)) => Err(format!(
            "--shard-count {n} without a shard index: pass --shard-index I (or run as an array job)"
        )),
        (Some(_), Some(0)) => Err(format!(
            "shard count 0 (from {}) is out of range: must be ≥ 1",
            sources.join(", ")
        )),
        (Some(i), Some(n)) if i >= n => {
            let from = sources.join(", ");
            let hint = if from.contains("SLURM") {
                format!(
                    "; the Slurm array must be one contiguous range, e.g. --array=0-{}",
                    n - 1
                )
            } else {
                String::new()
            };
            Err(format!(
                "shard index {i} is out of range for {n} shards (from {from}): must be in 0..{n}{hint}"
            ))
        }
        (Some(i), Some(n)) => Ok(Some(Shard {
            index: i,
            count: n,
            source: sources.join(" and "),
        })),
    }
}

/// Task ids are shard indices, so a Slurm array must be exactly `0-(N-1)`: an array starting
/// elsewhere (`--array=1-8`, or `--array=5` to redo one task) or with a step would otherwise
/// run the wrong runs or all of them.
fn check_slurm_array(num: &dyn Fn(&str) -> Result<Option<u64>, String>) -> Result<(), String> {
    let min = num("SLURM_ARRAY_TASK_MIN")?;
    let max = num("SLURM_ARRAY_TASK_MAX")?;
    let count = num("SLURM_ARRAY_TASK_COUNT")?;
    let redo = "to redo one shard, pass --shard-index I --shard-count N instead";
    if let Some(m) = min.filter(|&m| m != 0) {
        return Err(format!(
            "the Slurm array starts at {m} (SLURM_ARRAY_TASK_MIN), but task ids are shard indices: submit --array=0-{}; {redo}",
            count
                .filter(|&n| n > 1)
                .map_or("(N-1)".into(), |n| (n - 1).to_string())
        ));
    }
    if let (Some(max), Some(n)) = (max, count)
        && max + 1 != n
    {
        return Err(format!(
            "the Slurm array has {n} tasks up to id {max} (a step or gaps), but task ids are shard indices: submit --array=0-{}; {redo}",
            n.saturating_sub(1)
        ));
    }
    Ok(())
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

/// One metric of the end-of-sweep table.
struct TableMetric {
    name: &'static str,
    /// Whether a larger value is worse.
    larger_is_worse: bool,
    /// Format: 0 = `{:.3e}`, 1 = seconds, 2 = count.
    format: u8,
    get: fn(&helictl_sim::run::Summary) -> f64,
}

const TABLE: [TableMetric; 11] = [
    TableMetric {
        name: "settling_time (s)",
        larger_is_worse: true,
        format: 1,
        get: |s| s.metrics.settling_time.unwrap_or(f64::INFINITY),
    },
    TableMetric {
        name: "theta.rms",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.rms,
    },
    TableMetric {
        name: "psi.rms",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.rms,
    },
    TableMetric {
        name: "theta.rms_last_half",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.rms_last_half,
    },
    TableMetric {
        name: "psi.rms_last_half",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.rms_last_half,
    },
    TableMetric {
        name: "theta.max_abs",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.max_abs,
    },
    TableMetric {
        name: "psi.max_abs",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.max_abs,
    },
    TableMetric {
        name: "min_margin",
        larger_is_worse: false,
        format: 0,
        get: |s| s.metrics.min_margin,
    },
    TableMetric {
        name: "violations",
        larger_is_worse: true,
        format: 2,
        get: |s| s.metrics.violations as f64,
    },
    TableMetric {
        name: "control_energy (θ+ψ)",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.control_energy + s.metrics.psi.control_energy,
    },
    TableMetric {
        name: "switches_per_s (θ+ψ)",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.switches_per_s + s.metrics.psi.switches_per_s,
    },
];

fn fmt_stat(x: f64, format: u8) -> String {
    if x.is_infinite() && x > 0.0 {
        return "never".into();
    }
    match format {
        1 => format!("{x:.3}"),
        2 => format!("{x:.0}"),
        _ => format!("{x:.3e}"),
    }
}

/// Per-controller counts and the table metrics of its ok runs (one small row per run).
#[derive(Default)]
struct ControllerStats {
    ok: u64,
    incomplete: u64,
    error: u64,
    values: Vec<Vec<f64>>,
}

/// What the end-of-sweep summary needs, accumulated row by row.
struct Stats {
    controllers: Vec<String>,
    per: Vec<ControllerStats>,
    /// First run that did not end ok: id and status.
    first_bad: Option<(u64, RunStatus)>,
    /// Ok run with the worst settling time: id and time.
    slowest: Option<(u64, f64)>,
}

impl Stats {
    fn new(controllers: &[String]) -> Stats {
        Stats {
            controllers: controllers.to_vec(),
            per: controllers
                .iter()
                .map(|_| ControllerStats {
                    values: TABLE.iter().map(|_| Vec::new()).collect(),
                    ..ControllerStats::default()
                })
                .collect(),
            first_bad: None,
            slowest: None,
        }
    }

    fn add(&mut self, rec: &RunRecord) {
        let Some(c) = self
            .controllers
            .iter()
            .position(|c| *c == rec.spec.controller)
        else {
            return;
        };
        let st = &mut self.per[c];
        match rec.status {
            RunStatus::Ok => st.ok += 1,
            RunStatus::Incomplete => st.incomplete += 1,
            RunStatus::Error => st.error += 1,
        }
        if rec.status != RunStatus::Ok {
            self.first_bad.get_or_insert((rec.spec.run_id, rec.status));
            return;
        }
        if let Some(s) = &rec.summary {
            for (m, v) in TABLE.iter().zip(st.values.iter_mut()) {
                v.push((m.get)(s));
            }
            let t = (TABLE[0].get)(s);
            if self.slowest.is_none_or(|(_, w)| t > w) {
                self.slowest = Some((rec.spec.run_id, t));
            }
        }
    }

    fn counts(&self) -> (u64, u64, u64) {
        self.per.iter().fold((0, 0, 0), |(a, b, c), s| {
            (a + s.ok, b + s.incomplete, c + s.error)
        })
    }
}

/// Nearest-rank quantile `q` of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted[rank - 1]
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut rows: Vec<[String; 5]> = vec![[
            "controller".into(),
            "metric (ok runs)".into(),
            "median".into(),
            "p95".into(),
            "worst".into(),
        ]];
        for (name, st) in self.controllers.iter().zip(&self.per) {
            if st.ok == 0 {
                continue;
            }
            for (m, v) in TABLE.iter().zip(&st.values) {
                let mut v = v.clone();
                if !m.larger_is_worse {
                    v.iter_mut().for_each(|x| *x = -*x);
                }
                v.sort_by(f64::total_cmp);
                let sign = if m.larger_is_worse { 1.0 } else { -1.0 };
                let mut worst = fmt_stat(sign * v[v.len() - 1], m.format);
                let never = v.iter().filter(|x| x.is_infinite()).count();
                if never > 0 {
                    worst = format!("{worst} ({never} of {})", v.len());
                }
                rows.push([
                    name.clone(),
                    m.name.into(),
                    fmt_stat(sign * quantile(&v, 0.5), m.format),
                    fmt_stat(sign * quantile(&v, 0.95), m.format),
                    worst,
                ]);
            }
        }
        let widths: Vec<usize> = (0..5)
            .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
            .collect();
        for (i, r) in rows.iter().enumerate() {
            let line = format!(
                "{:<w0$}  {:<w1$}  {:>w2$}  {:>w3$}  {:>w4$}",
                r[0],
                r[1],
                r[2],
                r[3],
                r[4],
                w0 = widths[0],
                w1 = widths[1],
                w2 = widths[2],
                w3 = widths[3],
                w4 = widths[4]
            );
            writeln!(f, "{}", line.trim_end())?;
            if i == 0 {
                writeln!(f, "{}", "-".repeat(widths.iter().sum::<usize>() + 8))?;
            }
        }
        if rows.len() == 1 {
            writeln!(f, "(no run finished ok)")?;
        }
        for (name, st) in self.controllers.iter().zip(&self.per) {
            if st.ok + st.incomplete + st.error == 0 {
                continue;
            }
            writeln!(
                f,
                "{name}: {} ok, {} incomplete, {} error",
                st.ok, st.incomplete, st.error
            )?;
        }
        Ok(())
    }
}

/// A sweep output error: the run id's row could not be written.
fn sweep_error(e: sweep::SweepError) -> crate::errors::CliError {
    match e {
        sweep::SweepError::Output { .. } => failed(e),
        other => input(other),
    }
}

/// Runs `helictl sweep`.
pub fn sweep(a: &SweepArgs, quiet: bool) -> CliResult {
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
    if a.jobs == Some(0) {
        return Err(input(anyhow!("--jobs 0 is out of range: must be ≥ 1")));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs.unwrap_or(0))
        .build()
        .map_err(|e| failed(anyhow!("cannot start worker threads: {e}")))?;
    let threads = pool.current_num_threads();

    let stem = a
        .sweep
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("sweep");
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("sweep-{stem}")));
    let (selection, base_name, shard_col) = match (a.only, &shard) {
        (Some(id), _) => (Selection::only(id), format!("sweep-run-{id}"), 0),
        (None, Some(s)) => (
            Selection::shard(total, s.index, s.count),
            format!("sweep-shard-{}-of-{}", s.index, s.count),
            s.index,
        ),
        (None, None) => (Selection::all(total), "sweep".to_string(), 0),
    };
    ensure_dir(&out).map_err(failed)?;
    let traces_dir = out.join("traces");
    if a.keep_traces {
        ensure_dir(&traces_dir).map_err(failed)?;
    }
    if !quiet {
        let what = match &shard {
            Some(s) => format!(
                "shard {} of {} ({} of {total} runs; from {})",
                s.index, s.count, selection.len, s.source
            ),
            None if a.only.is_some() => format!("run {} of {total}", selection.first),
            None => format!("{total} runs"),
        };
        eprintln!(
            "sweep {}: {what}, {} controller(s) × {} grid point(s) × {} draw(s), {threads} thread(s)",
            a.sweep.display(),
            sw.controllers.len(),
            sw.grid_points(),
            sw.draws
        );
    }

    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(selection.len);
        b.set_style(crate::progress::style());
        b.set_message("sweep");
        b
    };
    let done = |_: &RunRecord| bar.inc(1);
    let write_one = |id: u64, trace: &Trace| -> Result<(), String> {
        write_atomic_with(&traces_dir.join(format!("run-{id}.csv")), |w| {
            write_trace(w, trace, true).map_err(Into::into)
        })
        .map_err(|e| format!("{e:#}"))
    };
    let traces: Option<sweep::TraceSink<'_>> = if a.keep_traces {
        Some(&write_one)
    } else {
        None
    };

    let csv_path = out.join(format!("{base_name}.csv"));
    let json_path = out.join(format!("{base_name}.json"));
    // A sidecar left by an earlier run of this shard must not vouch for the new file before
    // it is complete.
    match std::fs::remove_file(&json_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(failed(anyhow!(
                "cannot remove {}: {e}",
                json_path.display()
            )));
        }
        _ => {}
    }
    let columns = sw.columns();
    let mut stats = Stats::new(&sw.controllers);
    let mut only_row: Option<Vec<String>> = None;
    let start = Instant::now();
    let mut run_error = None;
    write_atomic_with(&csv_path, |w| {
        let mut wtr = csv::Writer::from_writer(w);
        wtr.write_record(&columns)?;
        let result = sweep::execute(&sw, &selection, &pool, traces, Some(&done), |rec| {
            let cells = sw.cells(&rec, shard_col);
            wtr.write_record(&cells).map_err(|e| e.to_string())?;
            stats.add(&rec);
            if a.only.is_some() {
                only_row = Some(cells);
            }
            Ok(())
        });
        if let Err(e) = result {
            let msg = e.to_string();
            run_error = Some(e);
            return Err(anyhow!(msg));
        }
        wtr.flush()?;
        Ok(())
    })
    .map_err(|e| match run_error.take() {
        Some(se) => sweep_error(se),
        None => failed(e),
    })?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let (ok, incomplete, error) = stats.counts();

    if a.only.is_none() {
        let (index, count) = shard.as_ref().map_or((0, 1), |s| (s.index, s.count));
        let info = ShardInfo {
            helictl_version: env!("CARGO_PKG_VERSION").to_string(),
            sweep_file: a.sweep.display().to_string(),
            sweep_sha256: sw.file_sha256.clone(),
            scenario: sw.scenario.clone(),
            scenario_sha256: sw.scenario_sha256.clone(),
            runs_total: total,
            shard_index: index,
            shard_count: count,
            runs: selection.len,
            ok,
            incomplete,
            error,
            wall_time_s: wall,
            threads,
            merged_from: None,
        };
        write_json(&json_path, &info).map_err(failed)?;
    }

    if let Some(row) = &only_row {
        for (c, v) in columns.iter().zip(row) {
            if !v.is_empty() {
                println!("{c} = {v}");
            }
        }
    } else {
        print!("{stats}");
    }
    if !quiet {
        let rate = selection.len as f64 / wall.max(1e-9);
        println!(
            "{} runs in {wall:.2} s ({rate:.1} runs/s, {threads} threads): {ok} ok, {incomplete} incomplete, {error} error",
            selection.len
        );
        println!("wrote {}", csv_path.display());
        let pick = match (stats.first_bad, stats.slowest) {
            (Some((id, st)), _) => Some((id, format!("first run with status {}", st.as_str()))),
            (None, Some((id, _))) if a.only.is_none() => {
                Some((id, "the slowest to settle".to_string()))
            }
            _ => None,
        };
        if let Some((id, why)) = pick {
            println!("reproduce run {id} ({why}) alone:");
            for line in reproduce(&sw, a, id) {
                println!("  {line}");
            }
        }
    }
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

/// A reason to refuse a merge (bad input, exit 2).
#[derive(Debug)]
struct Refused(String);

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

fn refuse(msg: String) -> crate::errors::CliError {
    input(anyhow!(msg))
}

/// `(index, count)` from a file name `sweep-shard-I-of-N.csv`.
fn shard_of_name(name: &str) -> Option<(u64, u64)> {
    let rest = name.strip_prefix("sweep-shard-")?.strip_suffix(".csv")?;
    let (i, n) = rest.split_once("-of-")?;
    Some((i.parse().ok()?, n.parse().ok()?))
}

struct ShardFile {
    csv: PathBuf,
    info: ShardInfo,
}

fn find_shards(inputs: &[PathBuf]) -> CliResult<Vec<ShardFile>> {
    let mut csvs: Vec<PathBuf> = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot list {}", p.display()))
                .map_err(input)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.file_name()
                        .and_then(|n| n.to_str())
                        .and_then(shard_of_name)
                        .is_some()
                })
                .collect();
            if found.is_empty() {
                return Err(refuse(format!(
                    "no shard files (sweep-shard-I-of-N.csv) in {}",
                    p.display()
                )));
            }
            found.sort();
            csvs.extend(found);
        } else if p.is_file() {
            let csv = if p.extension().is_some_and(|e| e == "json") {
                p.with_extension("csv")
            } else {
                p.clone()
            };
            csvs.push(csv);
        } else {
            return Err(refuse(format!(
                "no such file or directory: {}",
                p.display()
            )));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for csv in csvs {
        let key = std::fs::canonicalize(&csv).unwrap_or_else(|_| csv.clone());
        if !seen.insert(key) {
            continue;
        }
        let json = csv.with_extension("json");
        let text = std::fs::read_to_string(&json).map_err(|e| {
            refuse(format!(
                "{}: cannot read its sidecar {} ({e}); did the shard finish?",
                csv.display(),
                json.display()
            ))
        })?;
        let info: ShardInfo = serde_json::from_str(&text).map_err(|e| {
            refuse(format!(
                "{}: not a helictl sweep sidecar: {e}",
                json.display()
            ))
        })?;
        if !csv.is_file() {
            return Err(refuse(format!(
                "{}: missing (its sidecar {} exists)",
                csv.display(),
                json.display()
            )));
        }
        out.push(ShardFile { csv, info });
    }
    Ok(out)
}

/// Checks that the shards are all the shards of one sweep.
fn check_shards(shards: &mut [ShardFile]) -> CliResult<u64> {
    let (f_path, f) = (shards[0].csv.display().to_string(), shards[0].info.clone());
    for s in shards.iter().skip(1) {
        let i = &s.info;
        let p = s.csv.display();
        let differ = |what: &str, a: &dyn fmt::Display, b: &dyn fmt::Display| {
            refuse(format!(
                "the shards come from different sweeps: {f_path} has {what} {a}, {p} has {b}; merge only the shards of one sweep file"
            ))
        };
        if i.sweep_sha256 != f.sweep_sha256 {
            return Err(differ(
                "sweep file SHA-256",
                &f.sweep_sha256,
                &i.sweep_sha256,
            ));
        }
        if i.scenario_sha256 != f.scenario_sha256 {
            return Err(differ(
                "base scenario SHA-256",
                &f.scenario_sha256,
                &i.scenario_sha256,
            ));
        }
        if i.helictl_version != f.helictl_version {
            return Err(differ(
                "helictl version",
                &f.helictl_version,
                &i.helictl_version,
            ));
        }
        if i.shard_count != f.shard_count {
            return Err(differ("shard count", &f.shard_count, &i.shard_count));
        }
        if i.runs_total != f.runs_total {
            return Err(differ("run count", &f.runs_total, &i.runs_total));
        }
    }
    let n = f.shard_count;
    shards.sort_by_key(|s| s.info.shard_index);
    for w in shards.windows(2) {
        if w[0].info.shard_index == w[1].info.shard_index {
            return Err(refuse(format!(
                "shard {} of {n} appears twice: {} and {}",
                w[0].info.shard_index,
                w[0].csv.display(),
                w[1].csv.display()
            )));
        }
    }
    if let Some(bad) = shards.iter().find(|s| s.info.shard_index >= n) {
        return Err(refuse(format!(
            "{}: shard index {} is out of range for {n} shards",
            bad.csv.display(),
            bad.info.shard_index
        )));
    }
    let have: Vec<u64> = shards.iter().map(|s| s.info.shard_index).collect();
    let missing: Vec<String> = (0..n)
        .filter(|i| !have.contains(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        let dir = shards[0].csv.parent().unwrap_or(Path::new("."));
        return Err(refuse(format!(
            "missing shard(s) {} of {n} (expected sweep-shard-I-of-{n}.csv with its .json in {} or among the inputs); every shard must finish before the merge",
            missing.join(", "),
            dir.display()
        )));
    }
    Ok(n)
}

/// Runs `helictl merge`.
pub fn merge(a: &MergeArgs, quiet: bool) -> CliResult {
    let mut shards = find_shards(&a.dirs)?;
    let n = check_shards(&mut shards)?;
    let info0 = shards[0].info.clone();
    let total = info0.runs_total;
    let out = match &a.out {
        Some(o) => o.clone(),
        None if a.dirs[0].is_dir() => a.dirs[0].join("sweep.csv"),
        None => shards[0]
            .csv
            .parent()
            .unwrap_or(Path::new("."))
            .join("sweep.csv"),
    };
    let mut readers = Vec::new();
    for s in &shards {
        let r = csv::ReaderBuilder::new()
            .from_path(&s.csv)
            .map_err(|e| refuse(format!("{}: {e}", s.csv.display())))?;
        readers.push(r);
    }
    let header = readers[0]
        .headers()
        .map_err(|e| refuse(format!("{}: {e}", shards[0].csv.display())))?
        .clone();
    for (r, s) in readers.iter_mut().zip(&shards).skip(1) {
        let h = r
            .headers()
            .map_err(|e| refuse(format!("{}: {e}", s.csv.display())))?;
        if *h != header {
            return Err(refuse(format!(
                "{} has different columns from {}",
                s.csv.display(),
                shards[0].csv.display()
            )));
        }
    }
    let status_col = header.iter().position(|c| c == "status");
    let mut counts = (0u64, 0u64, 0u64);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir).map_err(failed)?;
    }
    let written = write_atomic_with(&out, |w| {
        let mut wtr = csv::Writer::from_writer(w);
        wtr.write_record(&header)?;
        let mut recs: Vec<csv::StringRecordsIntoIter<std::fs::File>> =
            readers.into_iter().map(|r| r.into_records()).collect();
        for r in 0..total {
            let k = (r % n) as usize;
            let path = shards[k].csv.display();
            let rec = match recs[k].next() {
                None => {
                    return Err(Refused(format!(
                        "{path} ends before run {r}: the shard is missing rows"
                    ))
                    .into());
                }
                Some(rec) => rec.map_err(|e| Refused(format!("{path}: {e}")))?,
            };
            let id = rec.get(0).and_then(|s| s.parse::<u64>().ok());
            if id != Some(r) {
                return Err(Refused(format!(
                    "{path}: expected run {r}, found run {} (a duplicate or missing run id)",
                    rec.get(0).unwrap_or("")
                ))
                .into());
            }
            match status_col.and_then(|c| rec.get(c)) {
                Some("ok") => counts.0 += 1,
                Some("incomplete") => counts.1 += 1,
                _ => counts.2 += 1,
            }
            wtr.write_record(&rec)?;
        }
        for (k, it) in recs.iter_mut().enumerate() {
            if let Some(rec) = it.next() {
                let id = rec.ok().and_then(|r| r.get(0).map(str::to_string));
                return Err(Refused(format!(
                    "{} has rows beyond the sweep's {total} runs (run {})",
                    shards[k].csv.display(),
                    id.unwrap_or_default()
                ))
                .into());
            }
        }
        wtr.flush()?;
        Ok(())
    });
    if let Err(e) = written {
        return Err(if e.downcast_ref::<Refused>().is_some() {
            input(e)
        } else {
            failed(e)
        });
    }
    let info = ShardInfo {
        shard_index: 0,
        shard_count: 1,
        runs: total,
        ok: counts.0,
        incomplete: counts.1,
        error: counts.2,
        wall_time_s: shards.iter().map(|s| s.info.wall_time_s).sum(),
        threads: 0,
        merged_from: Some(n),
        ..info0
    };
    write_json(&out.with_extension("json"), &info).map_err(failed)?;
    if !quiet {
        println!(
            "merged {n} shard(s), {total} runs ({} ok, {} incomplete, {} error) into {}",
            counts.0,
            counts.1,
            counts.2,
            out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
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
