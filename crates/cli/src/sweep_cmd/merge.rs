//! `helictl merge`: the shards of one sweep into one `sweep.csv`.

use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};

use helictl_study::sweep::{RunStatus, Sweep};
use helictl_tracefile::input::LineCapped;

use super::{MergeArgs, ShardInfo};
use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic_with, write_json};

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
pub(super) fn shard_of_name(name: &str) -> Option<(u64, u64)> {
    let rest = name.strip_prefix("sweep-shard-")?.strip_suffix(".csv")?;
    let (i, n) = rest.split_once("-of-")?;
    Some((i.parse().ok()?, n.parse().ok()?))
}

/// A shard's table, read line by line with lines of at most
/// [`MAX_LINE_BYTES`](helictl_study::sweep::journal::MAX_LINE_BYTES): bounded memory
/// whatever the file.
type ShardReader = LineCapped<std::fs::File>;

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
        // a sidecar is a few hundred bytes: at most 1 MiB of one is read
        let text = read_capped(&json, 1 << 20).map_err(|e| {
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
        // What every shard of one sweep agrees on (each compared as written).
        let agreed: [(&str, &dyn fmt::Display, &dyn fmt::Display); 5] = [
            ("sweep file SHA-256", &f.sweep_sha256, &i.sweep_sha256),
            (
                "base scenario SHA-256",
                &f.scenario_sha256,
                &i.scenario_sha256,
            ),
            ("helictl version", &f.helictl_version, &i.helictl_version),
            ("shard count", &f.shard_count, &i.shard_count),
            ("run count", &f.runs_total, &i.runs_total),
        ];
        for (what, a, b) in agreed {
            let (a, b) = (a.to_string(), b.to_string());
            if a != b {
                return Err(refuse(format!(
                    "the shards come from different sweeps: {f_path} has {what} {a}, {p} has {b}; merge only the shards of one sweep file"
                )));
            }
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

/// Where the merged table goes: `--out`, else `sweep.csv` in the first input directory
/// (or beside the first shard).
fn merged_path(a: &MergeArgs, shards: &[ShardFile]) -> PathBuf {
    match &a.out {
        Some(o) => o.clone(),
        None if a.dirs[0].is_dir() => a.dirs[0].join("sweep.csv"),
        None => shards[0]
            .csv
            .parent()
            .unwrap_or(Path::new("."))
            .join("sweep.csv"),
    }
}

/// A reader of every shard's table and their common header; refuses shards whose columns
/// differ from the first's.
fn open_shards(
    shards: &[ShardFile],
) -> CliResult<(Vec<csv::Reader<ShardReader>>, csv::StringRecord)> {
    let mut readers = Vec::new();
    for s in shards {
        let f =
            std::fs::File::open(&s.csv).map_err(|e| refuse(format!("{}: {e}", s.csv.display())))?;
        let capped = LineCapped::new(f, helictl_study::sweep::journal::MAX_LINE_BYTES);
        readers.push(csv::ReaderBuilder::new().from_reader(capped));
    }
    let header = readers[0]
        .headers()
        .map_err(|e| refuse(format!("{}: {e}", shards[0].csv.display())))?
        .clone();
    for (r, s) in readers.iter_mut().zip(shards).skip(1) {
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
    Ok((readers, header))
}

/// Copies runs `0..total` in order, run `r` from shard `r mod n`, refusing a shard that
/// ends early, holds a run out of place or a row the sweep cannot have written
/// ([`Sweep::check_row`]); returns the counts of `(ok, incomplete, error)`
/// runs by the `status` column.
fn copy_runs<W: std::io::Write>(
    wtr: &mut csv::Writer<W>,
    recs: &mut [csv::StringRecordsIntoIter<ShardReader>],
    shards: &[ShardFile],
    n: u64,
    total: u64,
    sw: &Sweep,
    status_col: Option<usize>,
) -> anyhow::Result<(u64, u64, u64)> {
    let mut counts = (0u64, 0u64, 0u64);
    let mut per_shard = vec![(0u64, 0u64, 0u64); shards.len()];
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
        let line = r / n + 2;
        let cells: Vec<&str> = rec.iter().collect();
        sw.check_row(&cells, Some(shards[k].info.shard_index))
            .map_err(|e| Refused(format!("{path}, line {line}, {e}")))?;
        let tally = &mut per_shard[k];
        let status = status_col
            .and_then(|c| rec.get(c))
            .and_then(RunStatus::parse);
        match status.unwrap_or(RunStatus::Error) {
            RunStatus::Ok => {
                counts.0 += 1;
                tally.0 += 1;
            }
            RunStatus::Incomplete => {
                counts.1 += 1;
                tally.1 += 1;
            }
            RunStatus::Error => {
                counts.2 += 1;
                tally.2 += 1;
            }
        }
        wtr.write_record(&rec)?;
    }
    for (s, t) in shards.iter().zip(&per_shard) {
        let i = &s.info;
        if (i.ok, i.incomplete, i.error) != *t {
            return Err(Refused(format!(
                "{}: its sidecar counts {} ok, {} incomplete, {} error, but the table holds {} ok, {} incomplete, {} error",
                s.csv.display(),
                i.ok,
                i.incomplete,
                i.error,
                t.0,
                t.1,
                t.2
            ))
            .into());
        }
    }
    Ok(counts)
}

/// Refuses a shard with rows after the sweep's `total` runs.
fn check_no_extra_runs(
    recs: &mut [csv::StringRecordsIntoIter<ShardReader>],
    shards: &[ShardFile],
    total: u64,
) -> anyhow::Result<()> {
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
    Ok(())
}

/// Runs `helictl merge`.
pub fn merge(a: &MergeArgs, quiet: bool) -> CliResult {
    let mut shards = find_shards(&a.dirs)?;
    let n = check_shards(&mut shards)?;
    let info0 = shards[0].info.clone();
    let total = info0.runs_total;
    let out = merged_path(a, &shards);
    let sw = sweep_of(a, &shards[0])?;
    let (readers, header) = open_shards(&shards)?;
    if header.iter().ne(sw.columns().iter().map(String::as_str)) {
        return Err(refuse(format!(
            "{}: its columns are not those of the sweep file {}",
            shards[0].csv.display(),
            info0.sweep_file
        )));
    }
    let status_col = header.iter().position(|c| c == "status");
    let mut counts = (0u64, 0u64, 0u64);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir).map_err(failed)?;
    }
    let written = write_atomic_with(&out, |w| {
        let mut wtr = csv::Writer::from_writer(w);
        wtr.write_record(&header)?;
        let mut recs: Vec<csv::StringRecordsIntoIter<ShardReader>> =
            readers.into_iter().map(|r| r.into_records()).collect();
        counts = copy_runs(&mut wtr, &mut recs, &shards, n, total, &sw, status_col)?;
        check_no_extra_runs(&mut recs, &shards, total)?;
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
    if a.format == crate::output::TraceFormat::Parquet {
        super::table::csv_to_parquet(&out, &out.with_extension("parquet")).map_err(failed)?;
    }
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

/// The sweep file the shards ran (`--sweep`, else the path their sidecar records, as given
/// or beside the shard), which must be the one they ran: its SHA-256 and its base scenario's
/// as recorded. The controller and swept values of every row are recomputed from it.
fn sweep_of(a: &MergeArgs, first: &ShardFile) -> CliResult<Sweep> {
    let info = &first.info;
    let recorded = PathBuf::from(&info.sweep_file);
    let candidates: Vec<PathBuf> = match &a.sweep {
        Some(p) => vec![p.clone()],
        None => {
            let beside = first
                .csv
                .parent()
                .and_then(|d| recorded.file_name().map(|n| d.join(n)));
            std::iter::once(recorded.clone()).chain(beside).collect()
        }
    };
    let Some(path) = candidates.iter().find(|p| p.is_file()) else {
        return Err(refuse(format!(
            "the sweep file of {} ({}) is not found: pass --sweep FILE, the sweep file the shards ran, so that every row's controller and swept values can be checked",
            first.csv.display(),
            info.sweep_file
        )));
    };
    let sw = Sweep::load(path).map_err(|e| refuse(e.to_string()))?;
    let p = path.display();
    let same = |ours: &str, theirs: &str, what: &dyn Fn() -> String, hint: &str| {
        if ours == theirs {
            return Ok(());
        }
        Err(refuse(format!(
            "{}: its SHA-256 is {ours}, the shards' {theirs}{hint}",
            what()
        )))
    };
    same(
        &sw.file_sha256,
        &info.sweep_sha256,
        &|| format!("{p} is not the sweep file the shards ran"),
        " (pass --sweep with the file they ran)",
    )?;
    same(
        &sw.scenario_sha256,
        &info.scenario_sha256,
        &|| format!("the base scenario of {p} has changed since the shards ran"),
        "",
    )?;
    Ok(sw)
}

/// The text of `path` if it has at most `cap` bytes (else an error saying so).
fn read_capped(path: &Path, cap: u64) -> std::io::Result<String> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(cap + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("more than {cap} bytes"),
        ));
    }
    Ok(text)
}
