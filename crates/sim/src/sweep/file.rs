//! The sweep file format: parsing and checking a sweep TOML file into a [`Sweep`].

use std::path::Path;

use helictl_core::Real;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use toml::{Table, Value};

use super::axes::{Distribution, GridAxis, RandomAxis, get_path, numbers};
use super::row::{fmt_real, toml_inline};
use super::{Sweep, SweepError};
use crate::scenario::{Scenario, ScenarioError, parse_value, read_source, set_path};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    #[serde(default)]
    description: String,
    scenario: String,
    #[serde(default)]
    case: Option<String>,
    #[serde(default)]
    set: Vec<String>,
    #[serde(default)]
    controllers: Option<Vec<String>>,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    settle_band: Option<Real>,
    #[serde(default)]
    grid: Vec<RawGrid>,
    #[serde(default)]
    monte_carlo: Option<RawMonteCarlo>,
    #[serde(default)]
    random: Vec<RawRandom>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGrid {
    key: String,
    values: Vec<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMonteCarlo {
    draws: u64,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Debug)]
#[serde(rename_all = "lowercase")]
enum DistKind {
    Uniform,
    Normal,
    Scale,
}

#[derive(Deserialize, Clone, Debug)]
#[serde(untagged)]
enum OneOrMany {
    One(Real),
    Many(Vec<Real>),
}

impl OneOrMany {
    fn len(&self) -> Option<usize> {
        match self {
            OneOrMany::One(_) => None,
            OneOrMany::Many(v) => Some(v.len()),
        }
    }
    fn broadcast(&self, n: usize) -> Vec<Real> {
        match self {
            OneOrMany::One(x) => vec![*x; n],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRandom {
    key: String,
    dist: DistKind,
    low: Option<OneOrMany>,
    high: Option<OneOrMany>,
    mean: Option<OneOrMany>,
    std: Option<OneOrMany>,
    rel: Option<OneOrMany>,
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Sweep {
    /// Reads and parses the sweep file at `path` (a regular file of at most 16 MiB, so a
    /// device or a huge file can neither hang nor fill memory); a relative scenario path is
    /// resolved against the file's folder.
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        let text = crate::scenario::read_capped(path).map_err(|message| SweepError::Io {
            path: path.display().to_string(),
            message,
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        Sweep::from_toml(&text, &path.display().to_string(), dir)
    }

    /// Parses sweep file text; `source` names it in messages, `dir` is where a relative
    /// scenario path is looked up.
    pub fn from_toml(text: &str, source: &str, dir: &Path) -> Result<Sweep, SweepError> {
        let raw: RawSweep = toml::from_str(text).map_err(|e| SweepError::Format {
            source_name: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let invalid = |field: String, message: String| SweepError::Invalid { field, message };
        let base_err = |error: ScenarioError| SweepError::Scenario {
            context: "base scenario".into(),
            error,
        };

        let candidate = dir.join(&raw.scenario);
        let scenario = if candidate.is_file() {
            candidate.display().to_string()
        } else {
            raw.scenario.clone()
        };
        let (scenario_text, scenario_source) = read_source(&scenario).map_err(base_err)?;

        let mut set = raw.set.clone();
        if let Some(b) = raw.settle_band {
            set.push(format!("metrics.settle_band={}", fmt_real(b)));
        }
        let mut base: Table = scenario_text
            .parse()
            .map_err(|e: toml::de::Error| ScenarioError::Syntax {
                source_name: scenario_source.clone(),
                message: e.to_string().trim_end().to_string(),
            })
            .map_err(base_err)?;
        for o in &set {
            let (k, v) = o.split_once('=').ok_or_else(|| {
                base_err(ScenarioError::BadOverride {
                    arg: o.clone(),
                    reason: "expected key.path=value".into(),
                })
            })?;
            set_path(&mut base, k.trim(), parse_value(v.trim())).map_err(base_err)?;
        }
        let mut base_scenario = Scenario::from_table(base.clone()).map_err(base_err)?;

        // Case: required when the scenario has cases, applied last (as `run --case`).
        let mut case_keys: Vec<String> = Vec::new();
        match (&raw.case, base_scenario.cases.is_empty()) {
            (None, false) => {
                return Err(invalid(
                    "case".into(),
                    format!(
                        "the scenario has [[case]] tables; pick one with case = one of {}",
                        base_scenario
                            .cases
                            .iter()
                            .map(|c| format!("\"{}\"", c.name))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            (Some(c), _) => {
                let found = base_scenario.cases.iter().find(|k| &k.name == c);
                if let Some(k) = found {
                    case_keys = k.set.keys().cloned().collect();
                }
                base_scenario = base_scenario.case(c).map_err(base_err)?;
            }
            (None, true) => {}
        }

        let controllers = match raw.controllers {
            Some(list) => {
                if list.is_empty() {
                    return Err(invalid(
                        "controllers".into(),
                        "empty list; omit the key to run every controller".into(),
                    ));
                }
                let have = base_scenario.controller_names();
                for (i, c) in list.iter().enumerate() {
                    if !have.contains(c) {
                        return Err(invalid(
                            format!("controllers[{i}]"),
                            format!(
                                "no controller `{c}` in the scenario (it has: {})",
                                have.join(", ")
                            ),
                        ));
                    }
                    if list[..i].contains(c) {
                        return Err(invalid(
                            format!("controllers[{i}]"),
                            format!("`{c}` is listed twice"),
                        ));
                    }
                }
                list
            }
            None => base_scenario.controller_names(),
        };

        let mut keys: Vec<String> = Vec::new();
        let mut claim = |field: String, key: &str| -> Result<(), SweepError> {
            if key.trim().is_empty() {
                return Err(invalid(field, "empty key".into()));
            }
            if keys.iter().any(|k| k == key) {
                return Err(invalid(field, format!("key `{key}` is swept twice")));
            }
            if case_keys.iter().any(|k| k == key) {
                return Err(invalid(
                    field,
                    format!(
                        "key `{key}` is set by case `{}`, which is applied last and would hide it",
                        raw.case.as_deref().unwrap_or_default()
                    ),
                ));
            }
            keys.push(key.to_string());
            Ok(())
        };

        let mut grid = Vec::new();
        for (i, g) in raw.grid.into_iter().enumerate() {
            claim(format!("grid[{i}].key"), &g.key)?;
            if g.values.is_empty() {
                return Err(invalid(
                    format!("grid[{i}].values"),
                    "empty list; give at least one value".into(),
                ));
            }
            let shape = |v: &Value| v.as_array().map(Vec::len);
            let width = shape(&g.values[0]);
            if let Some(j) = g.values.iter().position(|v| shape(v) != width) {
                return Err(invalid(
                    format!("grid[{i}].values[{j}]"),
                    format!(
                        "values of `{}` must all be scalars or all arrays of the same length (value 0 is {})",
                        g.key,
                        width.map_or("a scalar".into(), |n| format!("an array of {n}"))
                    ),
                ));
            }
            grid.push(GridAxis {
                key: g.key,
                values: g.values,
                width,
            });
        }

        let draws = match (&raw.monte_carlo, raw.random.is_empty()) {
            (Some(m), _) if m.draws == 0 => {
                return Err(invalid(
                    "monte_carlo.draws".into(),
                    "0 is out of range: must be ≥ 1".into(),
                ));
            }
            (Some(m), _) => m.draws,
            (None, false) => {
                return Err(invalid(
                    "monte_carlo".into(),
                    "[[random]] axes need [monte_carlo] draws = N".into(),
                ));
            }
            (None, true) => 1,
        };

        let resolved: Table = base_scenario
            .to_resolved_toml()
            .parse()
            .expect("resolved scenarios parse");
        let mut random = Vec::new();
        for (i, r) in raw.random.into_iter().enumerate() {
            let field = |name: &str| format!("random[{i}].{name}");
            claim(field("key"), &r.key)?;
            let present: Vec<(&str, &Option<OneOrMany>)> = vec![
                ("low", &r.low),
                ("high", &r.high),
                ("mean", &r.mean),
                ("std", &r.std),
                ("rel", &r.rel),
            ];
            let wanted: &[&str] = match r.dist {
                DistKind::Uniform => &["low", "high"],
                DistKind::Normal => &["mean", "std"],
                DistKind::Scale => &["rel"],
            };
            let dist_name = format!("{:?}", r.dist).to_lowercase();
            for (name, v) in &present {
                if v.is_some() && !wanted.contains(name) {
                    return Err(invalid(
                        field(name),
                        format!(
                            "not a parameter of dist = \"{dist_name}\" (it takes {})",
                            wanted.join(", ")
                        ),
                    ));
                }
                if v.is_none() && wanted.contains(name) {
                    return Err(invalid(
                        field(name),
                        format!(
                            "missing: dist = \"{dist_name}\" needs {}",
                            wanted.join(", ")
                        ),
                    ));
                }
            }
            let params: Vec<(&str, &OneOrMany)> = present
                .iter()
                .filter_map(|(n, v)| v.as_ref().map(|v| (*n, v)))
                .collect();
            for (name, p) in &params {
                let xs = p.broadcast(1);
                if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                    return Err(invalid(field(name), format!("{x} is not finite")));
                }
                if p.len() == Some(0) {
                    return Err(invalid(field(name), "empty array".into()));
                }
            }
            // Width: the common length of the vector parameters (and of the base value).
            let mut width: Option<usize> = None;
            let mut base_value = None;
            if r.dist == DistKind::Scale {
                let v = get_path(&resolved, &r.key).ok_or_else(|| {
                    invalid(
                        field("key"),
                        format!(
                            "dist = \"scale\" needs a base value, but the base scenario has none at `{}`",
                            r.key
                        ),
                    )
                })?;
                let (xs, w) = numbers(v).ok_or_else(|| {
                    invalid(
                        field("key"),
                        format!(
                            "dist = \"scale\" needs a number or an array of numbers at `{}`, found {}",
                            r.key,
                            toml_inline(v)
                        ),
                    )
                })?;
                width = w;
                base_value = Some(xs);
            }
            for (name, p) in &params {
                if let Some(n) = p.len() {
                    match width {
                        Some(w) if w != n => {
                            return Err(invalid(
                                field(name),
                                format!(
                                    "has {n} components but `{}` has {w}; use a scalar or {w} values",
                                    r.key
                                ),
                            ));
                        }
                        None if base_value.is_some() => {
                            return Err(invalid(
                                field(name),
                                format!("`{}` is a scalar; give a scalar", r.key),
                            ));
                        }
                        _ => width = Some(n),
                    }
                }
            }
            // Scalar bounds on a vector key broadcast to the base value's length.
            if width.is_none()
                && base_value.is_none()
                && let Some((_, Some(w))) = get_path(&resolved, &r.key).and_then(numbers)
            {
                width = Some(w);
            }
            let n = width.unwrap_or(1);
            let get =
                |p: &Option<OneOrMany>| p.as_ref().map(|p| p.broadcast(n)).unwrap_or_default();
            let dist = match r.dist {
                DistKind::Uniform => {
                    let (low, high) = (get(&r.low), get(&r.high));
                    if let Some(k) = (0..n).find(|&k| low[k] > high[k]) {
                        return Err(invalid(
                            field("high"),
                            format!("component {k}: high = {} < low = {}", high[k], low[k]),
                        ));
                    }
                    Distribution::Uniform { low, high }
                }
                DistKind::Normal => {
                    let std = get(&r.std);
                    if let Some(x) = std.iter().find(|x| **x < 0.0) {
                        return Err(invalid(
                            field("std"),
                            format!("{x} is out of range: must be ≥ 0"),
                        ));
                    }
                    Distribution::Normal {
                        mean: get(&r.mean),
                        std,
                    }
                }
                DistKind::Scale => {
                    let rel = get(&r.rel);
                    if let Some(x) = rel.iter().find(|x| **x < 0.0) {
                        return Err(invalid(
                            field("rel"),
                            format!("{x} is out of range: must be ≥ 0"),
                        ));
                    }
                    Distribution::Scale {
                        base: base_value.unwrap_or_default(),
                        rel,
                    }
                }
            };
            random.push(RandomAxis {
                key: r.key,
                dist,
                width,
            });
        }

        let too_many = || {
            invalid(
                "grid".into(),
                "the number of runs (grid points × draws × controllers) overflows u64".into(),
            )
        };
        let points = grid
            .iter()
            .try_fold(1u64, |acc, g| acc.checked_mul(g.values.len() as u64))
            .ok_or_else(too_many)?;
        let total = points
            .checked_mul(draws)
            .and_then(|x| x.checked_mul(controllers.len() as u64))
            .ok_or_else(too_many)?;

        Ok(Sweep {
            source: source.to_string(),
            description: raw.description,
            scenario,
            case: raw.case,
            set,
            controllers,
            seed: raw.seed,
            grid,
            draws,
            random,
            file_sha256: sha256_hex(text.as_bytes()),
            scenario_sha256: sha256_hex(scenario_text.as_bytes()),
            base,
            total,
            points,
        })
    }
}
