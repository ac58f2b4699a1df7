//! A row of `sweep.csv`: its columns and the text of its cells.

use helictl_core::Real;
use toml::Value;

use super::{RunRecord, Sweep};
use crate::run::Summary;

/// The metric columns of a row, after the swept keys (see [`metric_cells`]).
pub const METRIC_COLUMNS: [&str; 42] = [
    "theta.rms",
    "theta.iae",
    "theta.ise",
    "theta.itae",
    "theta.max_abs",
    "theta.rms_last_half",
    "theta.settling_time",
    "theta.control_energy",
    "theta.command_energy",
    "theta.switches",
    "theta.switches_per_s",
    "theta.saturated_fraction",
    "theta.tv_per_s",
    "theta.tv_per_s_start",
    "theta.sign_changes_start",
    "theta.u_ripple_rms",
    "theta.v_ripple_rms",
    "theta.v_tv_per_s",
    "psi.rms",
    "psi.iae",
    "psi.ise",
    "psi.itae",
    "psi.max_abs",
    "psi.rms_last_half",
    "psi.settling_time",
    "psi.control_energy",
    "psi.command_energy",
    "psi.switches",
    "psi.switches_per_s",
    "psi.saturated_fraction",
    "psi.tv_per_s",
    "psi.tv_per_s_start",
    "psi.sign_changes_start",
    "psi.u_ripple_rms",
    "psi.v_ripple_rms",
    "psi.v_tv_per_s",
    "settling_time",
    "min_margin",
    "violations",
    "first_violation",
    "controller_violations",
    "fixed_time_bound",
];

/// `f64` as the shortest text that parses back to the same value (`{:?}`).
pub fn fmt_real(x: Real) -> String {
    format!("{x:?}")
}

fn fmt_opt(x: Option<Real>) -> String {
    x.map(fmt_real).unwrap_or_default()
}

/// The [`METRIC_COLUMNS`] cells of a summary: metrics of SPEC §8 (an empty cell for a
/// settling time that never happened, or a missing value).
pub fn metric_cells(s: &Summary) -> Vec<String> {
    let mut out = Vec::with_capacity(METRIC_COLUMNS.len());
    for a in [&s.metrics.theta, &s.metrics.psi] {
        out.extend([
            fmt_real(a.rms),
            fmt_real(a.iae),
            fmt_real(a.ise),
            fmt_real(a.itae),
            fmt_real(a.max_abs),
            fmt_real(a.rms_last_half),
            fmt_opt(a.settling_time),
            fmt_real(a.control_energy),
            fmt_real(a.command_energy),
            a.switches.to_string(),
            fmt_real(a.switches_per_s),
            fmt_real(a.saturated_fraction),
            fmt_real(a.tv_per_s),
            fmt_real(a.tv_per_s_start),
            a.sign_changes_start.to_string(),
            fmt_real(a.u_ripple_rms),
            fmt_real(a.v_ripple_rms),
            fmt_real(a.v_tv_per_s),
        ]);
    }
    let m = &s.metrics;
    out.extend([
        fmt_opt(m.settling_time),
        fmt_real(m.min_margin),
        m.violations.to_string(),
        fmt_opt(m.first_violation),
        s.controller_violations.to_string(),
        fmt_opt(s.fixed_time_bound),
    ]);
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
