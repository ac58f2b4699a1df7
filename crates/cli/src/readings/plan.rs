//! The readings file as `helictl paper --readings` uses it: its axes with the scenarios each
//! applies to, today's value of each (read from the shipped scenarios and checked to lie in
//! its range or set), and the overrides of one reading per scenario.

use std::path::Path;

use anyhow::{Context, anyhow};
use helictl_study::sweep::{AxisScope, Distribution, Sweep, get_path, toml_inline};
use toml::{Table, Value};

/// The readings file shipped with helictl (`sweeps/paper-readings.toml`), used when
/// `--readings-file` is not given.
pub const SHIPPED: &str = include_str!("../../../../sweeps/paper-readings.toml");
/// How the shipped file is named in messages and outputs.
pub const SHIPPED_NAME: &str = "sweeps/paper-readings.toml";

/// What an axis draws from: a continuous range (split at its median) or a set of values
/// (split per value).
#[derive(Debug, Clone, PartialEq)]
pub enum Domain {
    /// `[low, high]` per component (uniform), or unbounded (normal, scale).
    Range {
        /// Per-component bounds, `None` for an unbounded distribution.
        bounds: Option<(Vec<f64>, Vec<f64>)>,
    },
    /// One of these values.
    Set(Vec<Value>),
}

/// One axis of the readings file.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Name in `claims-readings.json`: the key, or `key@a+b` when another axis has the key.
    pub label: String,
    /// Scenario key path.
    pub key: String,
    /// Where it applies and why it is there.
    pub scope: AxisScope,
    /// Its range or set.
    pub domain: Domain,
    /// Its value in today's scenarios.
    pub today: Value,
}

/// The readings file, checked against the claims table's scenarios.
pub struct Plan {
    /// The parsed file.
    pub sweep: Sweep,
    /// Its axes: grid axes, then random axes, in file order.
    pub axes: Vec<Axis>,
    /// Number of readings: grid points × draws.
    pub count: u64,
}

/// The scenarios the readings rerun, as `(name, resolved table)` of today's scenario.
pub type Scenarios<'a> = [(&'a str, Table)];

impl Plan {
    /// Reads the readings file (`path`, or the shipped one) with `draws` draws per grid point
    /// (the file's `[monte_carlo] draws` when `None`), checking every axis against
    /// `scenarios`.
    pub fn load(
        path: Option<&Path>,
        draws: Option<u64>,
        scenarios: &Scenarios,
    ) -> anyhow::Result<Plan> {
        let mut sweep = match path {
            Some(p) => Sweep::load(p)?,
            None => Sweep::from_toml(SHIPPED, SHIPPED_NAME, Path::new("sweeps"))?,
        };
        if let Some(n) = draws {
            if n == 0 {
                return Err(anyhow!("--readings 0 is out of range: must be ≥ 1"));
            }
            sweep.draws = n;
        }
        if !sweep.set.is_empty() || sweep.case.is_some() {
            return Err(anyhow!(
                "readings file {}: `set`, `settle_band` and `case` are not used by readings \
                 (each axis names its scenarios); remove them",
                sweep.source
            ));
        }
        let count = sweep
            .grid_points()
            .checked_mul(sweep.draws)
            .ok_or_else(|| anyhow!("readings file {}: too many readings", sweep.source))?;
        let axes = axes(&sweep, scenarios)?;
        Ok(Plan { sweep, axes, count })
    }

    /// The values of reading `r` (`0..count`), one per axis, in the order of [`Plan::axes`].
    pub fn values(&self, r: u64) -> Vec<Value> {
        let mut v: Vec<Value> = self
            .sweep
            .point_values(r / self.sweep.draws)
            .into_iter()
            .map(|(_, v)| v)
            .collect();
        v.extend(
            self.sweep
                .draw_values(r % self.sweep.draws)
                .into_iter()
                .map(|(_, v)| v),
        );
        v
    }

    /// Today's values, one per axis.
    pub fn today(&self) -> Vec<Value> {
        self.axes.iter().map(|a| a.today.clone()).collect()
    }

    /// The `key=value` overrides of `values` that apply to scenario `name`.
    pub fn overrides(&self, name: &str, values: &[Value]) -> Vec<String> {
        self.axes
            .iter()
            .zip(values)
            .filter(|(a, _)| a.scope.applies_to(name))
            .map(|(a, v)| format!("{}={}", a.key, toml_inline(v)))
            .collect()
    }
}

/// The axes of `sweep`, labelled, each checked to apply to known scenarios that all have the
/// key and agree on today's value, which lies in the axis' range or set.
fn axes(sweep: &Sweep, scenarios: &Scenarios) -> anyhow::Result<Vec<Axis>> {
    let mut raw: Vec<(String, String, AxisScope, Domain)> = Vec::new();
    for (i, g) in sweep.grid.iter().enumerate() {
        let domain = Domain::Set(g.values.clone());
        raw.push((format!("grid[{i}]"), g.key.clone(), g.scope.clone(), domain));
    }
    for (i, r) in sweep.random.iter().enumerate() {
        let domain = match &r.dist {
            Distribution::Uniform { low, high } => Domain::Range {
                bounds: Some((low.clone(), high.clone())),
            },
            Distribution::Choice { values } => Domain::Set(values.clone()),
            _ => Domain::Range { bounds: None },
        };
        raw.push((
            format!("random[{i}]"),
            r.key.clone(),
            r.scope.clone(),
            domain,
        ));
    }
    let names: Vec<&str> = scenarios.iter().map(|(n, _)| *n).collect();
    raw.iter()
        .map(|(field, key, scope, domain)| {
            let shared = raw.iter().filter(|(_, k, _, _)| k == key).count() > 1;
            let label = match (&scope.scenarios, shared) {
                (Some(list), true) => format!("{key}@{}", list.join("+")),
                _ => key.clone(),
            };
            let context = || format!("readings file {}: {field} `{key}`", sweep.source);
            if let Some(list) = &scope.scenarios
                && let Some((j, bad)) = list
                    .iter()
                    .enumerate()
                    .find(|(_, s)| !names.contains(&s.as_str()))
            {
                return Err(anyhow!(
                    "{field}.scenarios[{j}] = `{bad}` is not a scenario of the claims table \
                     (valid: {})",
                    names.join(", ")
                ))
                .with_context(context);
            }
            let today = today(key, scope, scenarios).with_context(context)?;
            check_inside(&today, domain).with_context(context)?;
            Ok(Axis {
                label,
                key: key.clone(),
                scope: scope.clone(),
                domain: domain.clone(),
                today,
            })
        })
        .collect()
}

/// The value at `key` in every scenario the axis applies to (they must agree).
fn today(key: &str, scope: &AxisScope, scenarios: &Scenarios) -> anyhow::Result<Value> {
    let mut found: Option<(&str, Value)> = None;
    for (name, table) in scenarios.iter().filter(|(n, _)| scope.applies_to(n)) {
        let v = get_path(table, key).cloned().ok_or_else(|| {
            anyhow!("scenario {name} has no value at `{key}`; list only scenarios that have it in `scenarios`")
        })?;
        match &found {
            Some((first, w)) if !same(w, &v) => {
                return Err(anyhow!(
                    "today's value differs between {first} ({}) and {name} ({}); split the axis \
                     into one per value with disjoint `scenarios`",
                    toml_inline(w),
                    toml_inline(&v)
                ));
            }
            Some(_) => {}
            None => found = Some((name, v)),
        }
    }
    found
        .map(|(_, v)| v)
        .ok_or_else(|| anyhow!("the axis applies to no scenario"))
}

/// The numbers of a scalar or an array of numbers.
pub fn numbers(v: &Value) -> Option<Vec<f64>> {
    let num = |v: &Value| match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    match v {
        Value::Array(a) => a.iter().map(num).collect(),
        other => Some(vec![num(other)?]),
    }
}

/// Two values are the same reading: equal numbers (an integer equals its float), or equal
/// otherwise.
pub fn same(a: &Value, b: &Value) -> bool {
    match (numbers(a), numbers(b)) {
        (Some(x), Some(y)) => x == y && a.is_array() == b.is_array(),
        _ => a == b,
    }
}

/// Today's value lies in the axis' range (every component) or set.
fn check_inside(today: &Value, domain: &Domain) -> anyhow::Result<()> {
    match domain {
        Domain::Set(values) if !values.iter().any(|v| same(v, today)) => Err(anyhow!(
            "today's value {} is not in the set [{}]; add it",
            toml_inline(today),
            values
                .iter()
                .map(toml_inline)
                .collect::<Vec<_>>()
                .join(", ")
        )),
        Domain::Range {
            bounds: Some((low, high)),
        } => {
            let xs = numbers(today)
                .ok_or_else(|| anyhow!("today's value {} is not a number", toml_inline(today)))?;
            for (k, x) in xs.iter().enumerate() {
                let (lo, hi) = (low[k.min(low.len() - 1)], high[k.min(high.len() - 1)]);
                if !(lo..=hi).contains(x) {
                    return Err(anyhow!(
                        "today's value {} (component {k}: {x}) is outside [{lo}, {hi}]; widen \
                         low/high to contain it",
                        toml_inline(today)
                    ));
                }
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        text.parse().unwrap()
    }

    #[test]
    fn today_outside_the_range_and_unknown_scenarios_are_errors() {
        let scenarios = [
            ("a", table("[quantizer]\nu_min = 0.02\n")),
            ("b", table("[quantizer]\nu_min = 0.03\n")),
        ];
        let file = |axis: &str| {
            format!(
                "scenario = \"paper-sim\"\n[monte_carlo]\ndraws = 4\n[[random]]\nkey = \
                 \"quantizer.u_min\"\n{axis}\n"
            )
        };
        let load = |axis: &str| {
            let sweep = Sweep::from_toml(&file(axis), "t.toml", Path::new(".")).unwrap();
            axes(&sweep, &scenarios).map_err(|e| format!("{e:#}"))
        };
        let e =
            load("scenarios = [\"a\"]\ndist = \"uniform\"\nlow = 0.03\nhigh = 0.05").unwrap_err();
        assert!(
            e.contains("random[0]") && e.contains("outside [0.03, 0.05]"),
            "{e}"
        );
        let e =
            load("scenarios = [\"c\"]\ndist = \"uniform\"\nlow = 0.0\nhigh = 0.05").unwrap_err();
        assert!(e.contains("`c`") && e.contains("valid: a, b"), "{e}");
        let e = load("dist = \"uniform\"\nlow = 0.0\nhigh = 0.05").unwrap_err();
        assert!(e.contains("differs between a (0.02) and b (0.03)"), "{e}");
        let e = load("scenarios = [\"b\"]\ndist = \"choice\"\nvalues = [0.01, 0.02]").unwrap_err();
        assert!(e.contains("0.03 is not in the set [0.01, 0.02]"), "{e}");
        let a = load("scenarios = [\"b\"]\ndist = \"choice\"\nvalues = [0.01, 0.03]").unwrap();
        assert_eq!(a[0].today, Value::Float(0.03));
        assert_eq!(a[0].label, "quantizer.u_min");
    }
}
