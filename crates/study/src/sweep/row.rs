//! A row of `sweep.csv`: its columns and the text of its cells.

use helictl_core::Real;
use toml::Value;

use super::{RunRecord, Sweep};
use helictl_sim::metrics::{AxisMetrics, MetricValue};
use helictl_sim::run::Summary;

/// How a run-level metric is read from a summary.
pub type RunMetric = fn(&Summary) -> MetricValue;

/// The run-level metric columns, after both axes' [`AxisMetrics`] columns: each name with
/// the summary's value (the second part of the one list [`METRIC_COLUMNS`] and
/// [`metric_cells`] are made of).
pub const RUN_METRICS: [(&str, RunMetric); 6] = [
    ("settling_time", |s| s.metrics.settling_time.into()),
    ("min_margin", |s| s.metrics.min_margin.into()),
    ("violations", |s| s.metrics.violations.into()),
    ("first_violation", |s| s.metrics.first_violation.into()),
    ("controller_violations", |s| s.controller_violations.into()),
    ("fixed_time_bound", |s| s.fixed_time_bound.into()),
];

/// The number of [`METRIC_COLUMNS`].
const METRIC_COUNT: usize = 2 * AxisMetrics::COUNT + RUN_METRICS.len();

/// The metric columns of a row, after the swept keys (see [`metric_cells`]): every metric of
/// [`AxisMetrics`] as `theta.NAME`, then as `psi.NAME`, then the [`RUN_METRICS`].
pub const METRIC_COLUMNS: [&str; METRIC_COUNT] = {
    let mut out = [""; METRIC_COUNT];
    let mut i = 0;
    while i < AxisMetrics::COUNT {
        out[i] = AxisMetrics::DOTTED[0][i];
        out[AxisMetrics::COUNT + i] = AxisMetrics::DOTTED[1][i];
        i += 1;
    }
    let mut j = 0;
    while j < RUN_METRICS.len() {
        out[2 * AxisMetrics::COUNT + j] = RUN_METRICS[j].0;
        j += 1;
    }
    out
};

/// `f64` as the shortest text that parses back to the same value (`{:?}`).
pub fn fmt_real(x: Real) -> String {
    format!("{x:?}")
}

fn fmt_opt(x: Option<Real>) -> String {
    x.map(fmt_real).unwrap_or_default()
}

/// The text of a metric's cell: numbers as [`fmt_real`], counts as integers, an absent value
/// as an empty cell.
fn metric_cell(v: MetricValue) -> String {
    match v {
        MetricValue::Real(x) => fmt_real(x),
        MetricValue::Optional(x) => fmt_opt(x),
        MetricValue::Count(n) => n.to_string(),
    }
}

/// The [`METRIC_COLUMNS`] cells of a summary: metrics of SPEC §8 (an empty cell for a
/// settling time that never happened, or a missing value).
pub fn metric_cells(s: &Summary) -> Vec<String> {
    let mut out = Vec::with_capacity(METRIC_COLUMNS.len());
    for a in [&s.metrics.theta, &s.metrics.psi] {
        out.extend(a.values().map(metric_cell));
    }
    out.extend(RUN_METRICS.iter().map(|(_, value)| metric_cell(value(s))));
    out
}

/// A value as a TOML inline value that parses back to the same value (for `--set`).
pub fn toml_inline(v: &Value) -> String {
    match v {
        Value::Float(x) if x.is_nan() => "nan".into(),
        Value::Float(x) if x.is_infinite() => if *x > 0.0 { "inf" } else { "-inf" }.into(),
        Value::Float(x) => fmt_real(*x),
        Value::Integer(i) => i.to_string(),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(toml_inline).collect::<Vec<_>>().join(", ")
        ),
        other => other.to_string(),
    }
}

/// A value as a CSV cell: numbers as [`fmt_real`], strings bare, anything else inline TOML.
pub fn value_cell(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Boolean(b) => b.to_string(),
        other => toml_inline(other),
    }
}

fn columns_of(key: &str, width: Option<usize>) -> Vec<String> {
    match width {
        None => vec![key.to_string()],
        Some(n) => (0..n).map(|i| format!("{key}[{i}]")).collect(),
    }
}

impl Sweep {
    /// The swept columns of a row: every swept key, vectors as `key[0]`, `key[1]`, ….
    pub fn value_columns(&self) -> Vec<String> {
        let g = self.grid.iter().map(|a| (&a.key, a.width));
        let r = self.random.iter().map(|a| (&a.key, a.width));
        g.chain(r).flat_map(|(k, w)| columns_of(k, w)).collect()
    }

    /// Every column of `sweep.csv`: `run_id, shard, controller`, the swept keys,
    /// [`METRIC_COLUMNS`], `status, message`.
    pub fn columns(&self) -> Vec<String> {
        let mut c: Vec<String> = ["run_id", "shard", "controller"].map(String::from).to_vec();
        c.extend(self.value_columns());
        c.extend(METRIC_COLUMNS.map(String::from));
        c.extend(["status", "message"].map(String::from));
        c
    }

    /// The cells of a record in [`columns`](Sweep::columns) order; `shard` is the shard
    /// that ran it.
    pub fn cells(&self, rec: &RunRecord, shard: u64) -> Vec<String> {
        let mut c = vec![
            rec.spec.run_id.to_string(),
            shard.to_string(),
            rec.spec.controller.clone(),
        ];
        for (_, v) in &rec.spec.values {
            match v {
                Value::Array(a) => c.extend(a.iter().map(value_cell)),
                other => c.push(value_cell(other)),
            }
        }
        match &rec.summary {
            Some(s) => c.extend(metric_cells(s)),
            None => c.extend(METRIC_COLUMNS.iter().map(|_| String::new())),
        }
        c.push(rec.status.as_str().to_string());
        c.push(rec.message.clone());
        c
    }
}

/// A cell of a `sweep.csv` row (or of a journal's) that cannot be this sweep's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadCell {
    /// The column.
    pub column: String,
    /// The cell as found.
    pub cell: String,
    /// What it should be.
    pub why: String,
}

impl core::fmt::Display for BadCell {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "column {}: `{}` {}", self.column, self.cell, self.why)
    }
}

impl Sweep {
    /// Checks that `cells` (one row, [`columns`](Sweep::columns) order) can be a row this
    /// sweep wrote: the run id one of its runs, the shard `shard` when given, the controller
    /// and every swept value those the sweep file gives that run id (recomputed, since they
    /// are a pure function of the file and the id), the status a [`RunStatus`](super::RunStatus), every
    /// metric empty (a run without a summary) or a number, finite in an `ok` run.
    pub fn check_row(&self, cells: &[&str], shard: Option<u64>) -> Result<(), BadCell> {
        let columns = self.columns();
        let bad = |j: usize, why: String| BadCell {
            column: columns
                .get(j)
                .cloned()
                .unwrap_or_else(|| format!("#{}", j + 1)),
            cell: cells.get(j).map_or(String::new(), |c| c.to_string()),
            why,
        };
        if cells.len() != columns.len() {
            return Err(bad(
                cells.len().min(columns.len()),
                format!(
                    "the row has {} cells for {} columns",
                    cells.len(),
                    columns.len()
                ),
            ));
        }
        let id: u64 = cells[0]
            .parse()
            .map_err(|_| bad(0, "is not a run id".into()))?;
        let spec = self.spec(id).map_err(|e| bad(0, e.to_string()))?;
        if let Some(want) = shard
            && cells[1].parse::<u64>().ok() != Some(want)
        {
            return Err(bad(1, format!("is not this shard's index {want}")));
        }
        let status = columns.len() - 2;
        let Some(run_status) = super::RunStatus::parse(cells[status]) else {
            return Err(bad(
                status,
                "is not a status (ok, incomplete or error)".into(),
            ));
        };
        // The run's own cells: what the sweep file gives this run id.
        let expected = self.cells(
            &RunRecord {
                spec,
                status: super::RunStatus::Error,
                message: String::new(),
                summary: None,
            },
            0,
        );
        let metrics_from = status - METRIC_COUNT;
        for j in 2..metrics_from {
            if cells[j] != expected[j] {
                return Err(bad(
                    j,
                    format!(
                        "is not the value the sweep file gives run {id} (`{}`)",
                        expected[j]
                    ),
                ));
            }
        }
        for (j, cell) in cells.iter().enumerate().take(status).skip(metrics_from) {
            if cell.is_empty() {
                continue;
            }
            let v: Real = cell.parse().map_err(|_| bad(j, "is not a number".into()))?;
            if run_status == super::RunStatus::Ok && !v.is_finite() {
                return Err(bad(j, "is not finite in a run whose status is ok".into()));
            }
        }
        Ok(())
    }
}

/// The sweep's metric columns against the metrics they come from: `sweep.csv` names every
/// metric of `summary.json`, θ then ψ then the run metrics, one cell per column.
#[cfg(test)]
mod metric_column_tests {
    use helictl_control::trace::{Sample, Trace};
    use helictl_core::Real;
    use helictl_sim::metrics::{AxisMetrics, MetricsConfig, compute};

    const TS: Real = 0.01;

    /// A status cell reads back as the status that wrote it, and nothing else is one.
    #[test]
    fn a_status_cell_is_its_status() {
        use crate::sweep::RunStatus;
        for s in RunStatus::ALL {
            assert_eq!(RunStatus::parse(s.as_str()), Some(s));
        }
        for other in ["", "OK", "ok ", "failed"] {
            assert_eq!(RunStatus::parse(other), None, "{other:?}");
        }
    }

    fn trace_with(n: usize, make: impl FnMut(usize, &mut Sample)) -> Trace {
        helictl_testkit::trace::trace_with(n, TS, make)
    }

    fn cosine(a: Real, p: usize, k: usize) -> Real {
        a * (2.0 * std::f64::consts::PI * k as Real / p as Real).cos()
    }

    #[test]
    fn metric_columns_are_the_axis_metrics_then_the_run_metrics() {
        let cols = crate::sweep::METRIC_COLUMNS;
        assert_eq!(cols[..AxisMetrics::COUNT], AxisMetrics::DOTTED[0]);
        assert_eq!(
            cols[AxisMetrics::COUNT..2 * AxisMetrics::COUNT],
            AxisMetrics::DOTTED[1]
        );
        let run: Vec<&str> = crate::sweep::RUN_METRICS.iter().map(|(n, _)| *n).collect();
        assert_eq!(cols[2 * AxisMetrics::COUNT..], run[..]);
    }

    #[test]
    fn sweep_columns_name_every_metric_in_order() {
        // sweep.csv's metric columns start with every axis metric, θ then ψ, in the order of
        // the summary, and metric_cells writes one cell per column, each the metric's value.
        let tr = trace_with(300, |k, s| {
            s.z1 = [cosine(0.01, 40, k), 0.002];
            s.u_cmd = [k as Real, 1.0];
            s.v_app = [Real::from(u8::try_from(k % 3).unwrap_or(0)), 2.0];
        });
        let m = compute(&tr, &MetricsConfig::default());
        let v = serde_json::to_value(&m).unwrap();
        let summary = helictl_testkit::trace::summary_of(m);
        let cells = crate::sweep::metric_cells(&summary);
        let cols = crate::sweep::METRIC_COLUMNS;
        assert_eq!(cells.len(), cols.len());
        let mut axis_columns = 0;
        for axis in ["theta", "psi"] {
            for (name, value) in v[axis].as_object().unwrap() {
                let col = format!("{axis}.{name}");
                let k = cols.iter().position(|c| *c == col);
                let k = k.unwrap_or_else(|| panic!("sweep.csv has no column {col}"));
                match value.as_f64() {
                    Some(x) => assert_eq!(cells[k].parse::<Real>().unwrap(), x, "{col}"),
                    None => assert_eq!(cells[k], "", "{col}"),
                }
                axis_columns += 1;
            }
        }
        let prefixed = cols
            .iter()
            .filter(|c| c.starts_with("theta.") || c.starts_with("psi."))
            .count();
        assert_eq!(prefixed, axis_columns, "a column without a metric");
    }
}
