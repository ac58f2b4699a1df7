//! The SPEC §8 metrics of any trace: a `trace.csv`/`trace.parquet` of helictl, a real rig's
//! log, a Python loop's output, or columns held in memory.
//!
//! A trace for the metrics needs fewer columns than a full trace (SPEC §8 lists them):
//!
//! - `t`, the sample times (s), strictly increasing;
//! - the tracking errors `z11`, `z12` (rad), or the angles and references they are made of,
//!   `theta`, `theta_d` and `psi`, `psi_d` (`z1 = q1 − q_d`, Eq. 24);
//! - the commanded voltages `u1`, `u2` and the applied ones `qu1`, `qu2` (V);
//! - the constraint bound `c` (rad), or a scenario whose `[constraint]` gives `c(t)` (Eq. 28).
//!
//! Other columns are ignored. The sample period is the scenario's `sim.sample_period` when
//! a scenario is given; otherwise `t₁ − t₀` when every step of `t` is within 10⁻⁹ of it
//! (relative), else the mean step `(t_{n−1} − t₀)/(n − 1)` of a jittery log. The settling
//! band and `v_max` are the scenario's (`[metrics]`, `[actuator]`) or the defaults of
//! [`MetricsConfig`]. For helictl's own traces, with the `scenario.toml` written beside them,
//! [`metrics()`] equals the `metrics` of `summary.json` bit for bit: the CSV numbers round-trip
//! and [`helictl_sim::metrics::compute`] is the function `summary.json` is made with.

use std::path::Path;

use helictl_control::trace::{DIAGNOSTIC_HEADER, Sample, TRACE_HEADER, Trace};
use helictl_core::Real;
use helictl_core::constraint::Constraint;
use helictl_scenario::Scenario;
use helictl_sim::metrics::{self, Metrics, MetricsConfig};
use thiserror::Error;

use crate::parquetio::{self, ParquetError};

/// The columns [`trace`] reads, in this order: every one it may use.
pub const METRIC_INPUT_COLUMNS: [&str; 12] = [
    "t", "z11", "z12", "theta", "theta_d", "psi", "psi_d", "c", "u1", "u2", "qu1", "qu2",
];

/// Why the metrics of a trace could not be computed.
#[derive(Debug, Error)]
pub enum AnyTraceError {
    /// A column the metrics need is absent.
    #[error("{source_name}: no column `{column}`; {needs}")]
    MissingColumn {
        /// The file (or `<columns>`).
        source_name: String,
        /// The column.
        column: String,
        /// What would do instead.
        needs: String,
    },
    /// A cell is not a number.
    #[error("{source_name} line {line}, column `{column}`: `{value}` is not a number")]
    BadNumber {
        /// The file.
        source_name: String,
        /// 1-based line (the header is line 1).
        line: u64,
        /// Column name.
        column: String,
        /// The cell text.
        value: String,
    },
    /// A column's length differs from `t`'s.
    #[error("{source_name}: column `{column}` has {len} values but `t` has {expected}")]
    Length {
        /// The source.
        source_name: String,
        /// Column name.
        column: String,
        /// Its length.
        len: usize,
        /// The length of `t`.
        expected: usize,
    },
    /// The sample times are not finite and strictly increasing.
    #[error("{source_name} {at}, column `t`: {message}")]
    Time {
        /// The source.
        source_name: String,
        /// `line N` of a file, `row N` of columns in memory.
        at: String,
        /// What is wrong.
        message: String,
    },
    /// Too few samples to know the sample period.
    #[error(
        "{source_name}: {samples} sample(s); the metrics need at least 2, or a scenario (--scenario) for the sample period"
    )]
    TooShort {
        /// The source.
        source_name: String,
        /// Samples found.
        samples: usize,
    },
    /// The file cannot be read.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A Parquet file the library rejects.
    #[error("{path}: {error}")]
    Parquet {
        /// The file.
        path: String,
        /// The error.
        error: ParquetError,
    },
}

/// What the metrics need besides the trace: the scenario's sample period, constraint and
/// metric settings, when there is a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MetricsContext {
    /// `sim.sample_period` (s); from `t` when `None`.
    pub sample_period: Option<Real>,
    /// `[constraint]`, for a trace without a `c` column.
    pub constraint: Option<Constraint>,
    /// Settling band and `v_max`.
    pub config: MetricsConfig,
}

impl MetricsContext {
    /// The context of a scenario, as `summary.json` is computed with it.
    pub fn of_scenario(s: &Scenario) -> MetricsContext {
        MetricsContext {
            sample_period: Some(s.sim.sample_period),
            constraint: Some(s.constraint),
            config: helictl_sim::run::metrics_config(s),
        }
    }
}

/// Where a row of a trace comes from, for messages: a file's line, or a row in memory.
#[derive(Debug, Clone)]
pub struct Origin {
    /// The file name, or `<columns>`.
    pub name: String,
    /// The 1-based line of each row in a file; empty for columns in memory (rows are then
    /// named `row k`, 0-based).
    pub lines: Vec<u64>,
}

impl Origin {
    fn at(&self, row: usize) -> String {
        match self.lines.get(row) {
            Some(l) => format!("line {l}"),
            None => format!("row {row}"),
        }
    }
}

/// The trace the metrics read, from named columns: `column(name)` gives the values of a
/// column, `None` when absent (see the module docs for the columns and the fallbacks).
pub fn trace<'a>(
    column: impl Fn(&str) -> Option<&'a [Real]>,
    ctx: &MetricsContext,
    origin: &Origin,
) -> Result<Trace, AnyTraceError> {
    let missing = |col: &str, needs: &str| AnyTraceError::MissingColumn {
        source_name: origin.name.clone(),
        column: col.to_string(),
        needs: needs.to_string(),
    };
    let t = column("t").ok_or_else(|| missing("t", "the sample times (s) are required"))?;
    let n = t.len();
    let sized = |name: &str| -> Result<Option<&'a [Real]>, AnyTraceError> {
        match column(name) {
            Some(v) if v.len() != n => Err(AnyTraceError::Length {
                source_name: origin.name.clone(),
                column: name.to_string(),
                len: v.len(),
                expected: n,
            }),
            other => Ok(other),
        }
    };
    let required = |name: &str, what: &str| -> Result<&'a [Real], AnyTraceError> {
        sized(name)?.ok_or_else(|| missing(name, what))
    };
    let z1 = [("z11", "theta", "theta_d"), ("z12", "psi", "psi_d")].map(|(z, q, qd)| {
        let needs = format!("give it, or `{q}` and `{qd}` (z1 = q1 - q_d, Eq. 24)");
        match sized(z)? {
            Some(v) => Ok(v.to_vec()),
            None => {
                let q = required(q, &needs)?;
                let qd = required(qd, &needs)?;
                Ok(q.iter().zip(qd).map(|(a, b)| a - b).collect())
            }
        }
    });
    let [z11, z12] = z1;
    let (z11, z12): (Vec<Real>, Vec<Real>) = (z11?, z12?);
    let c: Vec<Real> = match (sized("c")?, ctx.constraint) {
        (Some(c), _) => c.to_vec(),
        (None, Some(k)) => t.iter().map(|&t| k.c(t)).collect(),
        (None, None) => {
            return Err(missing(
                "c",
                "give the constraint bound c (rad), or a scenario whose [constraint] gives c(t) (--scenario)",
            ));
        }
    };
    let volts = "the commanded (u1, u2) and applied (qu1, qu2) voltages are required";
    let u = [required("u1", volts)?, required("u2", volts)?];
    let v = [required("qu1", volts)?, required("qu2", volts)?];
    check_time(t, origin)?;
    let sample_period = match ctx.sample_period {
        Some(ts) => ts,
        None => sample_period(t).ok_or_else(|| AnyTraceError::TooShort {
            source_name: origin.name.clone(),
            samples: n,
        })?,
    };
    let samples = (0..n)
        .map(|k| Sample {
            t: t[k],
            z1: [z11[k], z12[k]],
            c: c[k],
            u_cmd: [u[0][k], u[1][k]],
            v_app: [v[0][k], v[1][k]],
            ..Sample::default()
        })
        .collect();
    Ok(Trace {
        sample_period,
        samples,
    })
}

/// `t` finite and strictly increasing, or an error naming the first row that is not.
fn check_time(t: &[Real], origin: &Origin) -> Result<(), AnyTraceError> {
    let bad = |row: usize, message: String| AnyTraceError::Time {
        source_name: origin.name.clone(),
        at: origin.at(row),
        message,
    };
    for (k, &tk) in t.iter().enumerate() {
        if !tk.is_finite() {
            return Err(bad(k, format!("t = {tk} is not finite")));
        }
        if k > 0 && tk <= t[k - 1] {
            return Err(bad(
                k,
                format!(
                    "t = {tk} after t = {}: the sample times must increase",
                    t[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// The sample period of increasing times `t` (see the module docs); `None` for fewer than two.
pub fn sample_period(t: &[Real]) -> Option<Real> {
    let (&t0, &t1) = (t.first()?, t.get(1)?);
    let ts = t1 - t0;
    let uniform = t
        .windows(2)
        .all(|w| ((w[1] - w[0]) - ts).abs() <= 1e-9 * ts);
    Some(if uniform {
        ts
    } else {
        (t[t.len() - 1] - t0) / (t.len() - 1) as Real
    })
}

/// The metrics of named columns (see [`trace`]).
pub fn metrics<'a>(
    column: impl Fn(&str) -> Option<&'a [Real]>,
    ctx: &MetricsContext,
    origin: &Origin,
) -> Result<Metrics, AnyTraceError> {
    let trace = trace(column, ctx, origin)?;
    Ok(metrics::compute(&trace, &ctx.config))
}

/// The columns of a trace file, read for [`metrics()`]: one entry per name of
/// [`METRIC_INPUT_COLUMNS`] (`None` where the file has no such column).
#[derive(Debug, Clone)]
pub struct FileColumns {
    /// The values, in the order of [`METRIC_INPUT_COLUMNS`].
    pub values: Vec<Option<Vec<Real>>>,
    /// Where the rows come from.
    pub origin: Origin,
}

impl FileColumns {
    /// The values of column `name`, if the file has it.
    pub fn get(&self, name: &str) -> Option<&[Real]> {
        let i = METRIC_INPUT_COLUMNS.iter().position(|c| *c == name)?;
        self.values[i].as_deref()
    }
}

/// Reads the columns [`metrics()`] uses from a CSV, Parquet or MCAP file (told apart by
/// their first bytes, [`Format::of`](crate::input::Format::of), whatever the extension) of
/// at most [`MAX_INPUT_BYTES`](crate::input::MAX_INPUT_BYTES).
pub fn read_file(path: &Path) -> Result<FileColumns, AnyTraceError> {
    let shown = path.display().to_string();
    let bytes = crate::input::read(path).map_err(|e| AnyTraceError::Read {
        path: shown.clone(),
        message: e.to_string(),
    })?;
    let format = crate::input::Format::of(&bytes);
    let origin = |lines| Origin {
        name: shown.clone(),
        lines,
    };
    if format == crate::input::Format::Parquet {
        let values =
            parquetio::read_named_doubles(bytes::Bytes::from(bytes), &METRIC_INPUT_COLUMNS)
                .map_err(|error| AnyTraceError::Parquet {
                    path: shown.clone(),
                    error,
                })?;
        return Ok(FileColumns {
            values,
            origin: origin(Vec::new()),
        });
    }
    if format == crate::input::Format::Mcap {
        let trace = crate::mcapio::read_trace(&bytes).map_err(|e| AnyTraceError::Read {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        let names: Vec<&str> = TRACE_HEADER
            .iter()
            .chain(&DIAGNOSTIC_HEADER)
            .copied()
            .collect();
        let values = METRIC_INPUT_COLUMNS
            .iter()
            .map(|c| {
                let i = names.iter().position(|n| n == c)?;
                Some(trace.samples.iter().map(|s| s.columns()[i]).collect())
            })
            .collect();
        return Ok(FileColumns {
            values,
            origin: origin(Vec::new()),
        });
    }
    read_csv(&bytes, &shown)
}

/// The [`METRIC_INPUT_COLUMNS`] of CSV text; a cell of one of them that is not a number is an
/// error naming its line and column.
fn read_csv(bytes: &[u8], shown: &str) -> Result<FileColumns, AnyTraceError> {
    let not_csv = |e: csv::Error| AnyTraceError::Read {
        path: shown.to_string(),
        message: format!("not valid CSV: {e}"),
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = rdr.headers().map_err(not_csv)?.clone();
    let idx: Vec<Option<usize>> = METRIC_INPUT_COLUMNS
        .iter()
        .map(|name| headers.iter().position(|h| h == *name))
        .collect();
    let mut values: Vec<Option<Vec<Real>>> = idx.iter().map(|i| i.map(|_| Vec::new())).collect();
    let mut lines = Vec::new();
    let mut record = csv::StringRecord::new();
    while rdr.read_record(&mut record).map_err(not_csv)? {
        let line = record.position().map_or(0, |p| p.line());
        lines.push(line);
        for ((col, name), out) in idx.iter().zip(METRIC_INPUT_COLUMNS).zip(values.iter_mut()) {
            let (Some(col), Some(out)) = (col, out) else {
                continue;
            };
            let text = record.get(*col).unwrap_or("");
            let v = text.parse::<Real>().map_err(|_| AnyTraceError::BadNumber {
                source_name: shown.to_string(),
                line,
                column: name.to_string(),
                value: text.to_string(),
            })?;
            out.push(v);
        }
    }
    Ok(FileColumns {
        values,
        origin: Origin {
            name: shown.to_string(),
            lines,
        },
    })
}

/// The trace file of `path`: the file itself, or a run's folder's `trace.csv` (else
/// `trace.parquet`).
pub fn trace_file(path: &Path) -> Result<std::path::PathBuf, AnyTraceError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    ["trace.csv", "trace.parquet", "trace.mcap"]
        .iter()
        .map(|f| path.join(f))
        .find(|p| p.is_file())
        .ok_or_else(|| AnyTraceError::Read {
            path: path.display().to_string(),
            message: "a folder without trace.csv, trace.parquet or trace.mcap".into(),
        })
}

/// The metrics of a trace file (or a run's folder, [`trace_file`]) under `ctx`.
pub fn metrics_of_file(path: &Path, ctx: &MetricsContext) -> Result<Metrics, AnyTraceError> {
    let cols = read_file(&trace_file(path)?)?;
    metrics(|n| cols.get(n), ctx, &cols.origin)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols(n: usize) -> Vec<(&'static str, Vec<Real>)> {
        let t: Vec<Real> = (0..n).map(|k| k as Real * 0.001).collect();
        let z: Vec<Real> = t.iter().map(|t| 0.01 * (-t).exp()).collect();
        vec![
            ("t", t),
            ("z11", z.clone()),
            ("z12", z.iter().map(|z| -z).collect()),
            ("c", vec![0.02; n]),
            ("u1", vec![1.0; n]),
            ("u2", vec![2.0; n]),
            ("qu1", vec![1.0; n]),
            ("qu2", vec![2.0; n]),
        ]
    }

    fn get<'a>(c: &'a [(&str, Vec<Real>)]) -> impl Fn(&str) -> Option<&'a [Real]> {
        move |n| c.iter().find(|(k, _)| *k == n).map(|(_, v)| v.as_slice())
    }

    fn mem() -> Origin {
        Origin {
            name: "<columns>".into(),
            lines: Vec::new(),
        }
    }

    #[test]
    fn angles_stand_in_for_the_errors_and_the_scenario_for_c() {
        let full = cols(3000);
        let a = metrics(get(&full), &MetricsContext::default(), &mem()).unwrap();
        let mut alt: Vec<(&str, Vec<Real>)> = full
            .iter()
            .filter(|(k, _)| !matches!(*k, "z12" | "c"))
            .cloned()
            .collect();
        alt.push(("psi", full[2].1.clone()));
        alt.push(("psi_d", vec![0.0; 3000]));
        let ctx = MetricsContext {
            constraint: Some(Constraint::default()),
            ..MetricsContext::default()
        };
        let b = metrics(get(&alt), &ctx, &mem()).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.samples, 3000);
        assert!(a.violations == 0 && a.theta.rms > 0.0);
    }

    #[test]
    fn errors_name_the_column_or_the_row() {
        let full = cols(10);
        let without = |drop: &str| -> Vec<(&str, Vec<Real>)> {
            full.iter().filter(|(k, _)| *k != drop).cloned().collect()
        };
        let ctx = MetricsContext::default();
        for col in ["t", "u1", "qu2", "c"] {
            let e = metrics(get(&without(col)), &ctx, &mem()).unwrap_err();
            assert!(e.to_string().contains(&format!("`{col}`")), "{e}");
        }
        let e = metrics(get(&without("z11")), &ctx, &mem()).unwrap_err();
        assert!(e.to_string().contains("`theta`"), "{e}");
        let mut bad = full.clone();
        bad[0].1[4] = bad[0].1[3];
        let e = metrics(get(&bad), &ctx, &mem()).unwrap_err();
        assert!(e.to_string().contains("row 4"), "{e}");
        let mut short = full.clone();
        short[5].1.pop();
        let e = metrics(get(&short), &ctx, &mem()).unwrap_err();
        assert!(e.to_string().contains("`u2` has 9 values"), "{e}");
        let one = cols(1);
        let e = metrics(get(&one), &ctx, &mem()).unwrap_err();
        assert!(
            matches!(e, AnyTraceError::TooShort { samples: 1, .. }),
            "{e}"
        );
    }

    #[test]
    fn csv_cells_are_named_by_line() {
        let text = "t,z11,z12,c,u1,u2,qu1,qu2,note\n0,0,0,1,0,0,0,0,a\n0.1,0,x,1,0,0,0,0,b\n";
        let e = read_csv(text.as_bytes(), "log.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "log.csv line 3, column `z12`: `x` is not a number"
        );
        let ok = read_csv(text.replace(",x,", ",0,").as_bytes(), "log.csv").unwrap();
        assert_eq!(ok.get("t"), Some(&[0.0, 0.1][..]));
        assert_eq!(ok.get("theta"), None);
        assert_eq!(ok.origin.lines, vec![2, 3]);
    }

    #[test]
    fn the_sample_period_of_a_jittery_log_is_its_mean_step() {
        assert_eq!(sample_period(&[0.0, 0.001, 0.002]), Some(0.001));
        assert_eq!(sample_period(&[0.0, 0.0011, 0.002, 0.003]), Some(0.001));
        assert_eq!(sample_period(&[0.0]), None);
    }
}
