//! A row of `sweep.csv`: its columns and the text of its cells.

use helictl_core::Real;
use toml::Value;

use super::{RunRecord, Sweep};
use crate::metrics::{AxisMetrics, MetricValue};
use crate::run::Summary;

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
