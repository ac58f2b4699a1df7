//! The sweep file format: parsing and checking a sweep TOML file into a [`Sweep`].

use std::path::Path;

use helictl_core::Real;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use toml::{Table, Value};

use super::axes::{AxisScope, Distribution, GridAxis, RandomAxis, get_path, numbers};
use super::row::{fmt_real, toml_inline};
use super::{Sweep, SweepError};
use helictl_scenario::{Scenario, ScenarioError, parse_value, read_source, set_path};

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
    scenarios: Option<Vec<String>>,
    reason: Option<String>,
    spec: Option<String>,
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
    Choice,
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
    values: Option<Vec<Value>>,
    scenarios: Option<Vec<String>>,
    reason: Option<String>,
    spec: Option<String>,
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
        let text = helictl_scenario::read_capped(path).map_err(|message| SweepError::Io {
            path: path.display().to_string(),
            message,
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        Sweep::from_toml(&text, &path.display().to_string(), dir)
    }

    /// Parses sweep file text; `source` names it in messages, `dir` is where a relative
    /// scenario path is looked up.
    ///
    /// The checks run in the order of the file's meaning: the base scenario and its `set`,
    /// the case, the controllers, the grid axes, the draws, the random axes, the run count;
    /// the first failure is the error.
    pub fn from_toml(text: &str, source: &str, dir: &Path) -> Result<Sweep, SweepError> {
        let raw: RawSweep = toml::from_str(text).map_err(|e| SweepError::Format {
            source_name: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let base = BaseScenario::load(&raw, dir)?;
        let (base_scenario, case_keys) = apply_case(raw.case.as_deref(), base.scenario)?;
        let controllers = check_controllers(raw.controllers, &base_scenario)?;
        let mut keys = SweptKeys {
            keys: Vec::new(),
            case_keys,
            case: raw.case.as_deref().unwrap_or_default(),
        };
        let grid = raw
            .grid
            .into_iter()
            .enumerate()
            .map(|(i, g)| grid_axis(i, g, &mut keys))
            .collect::<Result<Vec<_>, _>>()?;
        let draws = draws(raw.monte_carlo.as_ref(), !raw.random.is_empty())?;
        let resolved: Table = base_scenario
            .to_resolved_toml()
            .parse()
            .expect("resolved scenarios parse");
        let random = raw
            .random
            .into_iter()
            .enumerate()
            .map(|(i, r)| random_axis(i, r, &resolved, &mut keys))
            .collect::<Result<Vec<_>, _>>()?;
        let (points, total) = run_counts(&grid, draws, controllers.len())?;

        Ok(Sweep {
            source: source.to_string(),
            description: raw.description,
            scenario: base.path,
            case: raw.case,
            set: base.set,
            controllers,
            seed: raw.seed,
            grid,
            draws,
            random,
            file_sha256: sha256_hex(text.as_bytes()),
            scenario_sha256: sha256_hex(base.text.as_bytes()),
            base: base.table,
            custom: Vec::new(),
            total,
            points,
        })
    }
}

fn invalid(field: String, message: String) -> SweepError {
    SweepError::Invalid { field, message }
}

fn base_err(error: ScenarioError) -> SweepError {
    SweepError::Scenario {
        context: "base scenario".into(),
        error,
    }
}

/// The base scenario of a sweep: where it was found, its text, the sweep's `set` (with
/// `settle_band` as one more override), the table with those applied and its scenario.
struct BaseScenario {
    path: String,
    text: String,
    set: Vec<String>,
    table: Table,
    scenario: Scenario,
}

impl BaseScenario {
    /// Reads the scenario (a file relative to `dir`, else a preset or a path as written) and
    /// applies the sweep's `set`.
    fn load(raw: &RawSweep, dir: &Path) -> Result<BaseScenario, SweepError> {
        let candidate = dir.join(&raw.scenario);
        let path = if candidate.is_file() {
            candidate.display().to_string()
        } else {
            raw.scenario.clone()
        };
        let (text, source) = read_source(&path).map_err(base_err)?;
        let file = Path::new(&path);
        let scenario_dir = file
            .is_file()
            .then(|| file.parent().unwrap_or(Path::new("")));
        let mut set = raw.set.clone();
        if let Some(b) = raw.settle_band {
            set.push(format!("metrics.settle_band={}", fmt_real(b)));
        }
        let mut table: Table = text
            .parse()
            .map_err(|e: toml::de::Error| ScenarioError::Syntax {
                source_name: source.clone(),
                message: e.to_string().trim_end().to_string(),
            })
            .map_err(base_err)?;
        if let Some(d) = scenario_dir {
            // a plugin's library, relative to the scenario file (as `helictl run` reads it)
            helictl_scenario::resolve_plugin_libraries(&mut table, d);
        }
        for o in &set {
            let (k, v) = o.split_once('=').ok_or_else(|| {
                base_err(ScenarioError::BadOverride {
                    arg: o.clone(),
                    reason: "expected key.path=value".into(),
                })
            })?;
            set_path(&mut table, k.trim(), parse_value(v.trim())).map_err(base_err)?;
        }
        let scenario = Scenario::from_table(table.clone()).map_err(base_err)?;
        Ok(BaseScenario {
            path,
            text,
            set,
            table,
            scenario,
        })
    }
}

/// The case, required when the scenario has cases and applied last (as `run --case`): the
/// scenario with it applied and the keys the case sets.
fn apply_case(
    case: Option<&str>,
    scenario: Scenario,
) -> Result<(Scenario, Vec<String>), SweepError> {
    match (case, scenario.cases.is_empty()) {
        (None, false) => Err(invalid(
            "case".into(),
            format!(
                "the scenario has [[case]] tables; pick one with case = one of {}",
                scenario
                    .cases
                    .iter()
                    .map(|c| format!("\"{}\"", c.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
        (Some(c), _) => {
            let found = scenario.cases.iter().find(|k| k.name == c);
            let case_keys = found
                .map(|k| k.set.keys().cloned().collect())
                .unwrap_or_default();
            Ok((scenario.case(c).map_err(base_err)?, case_keys))
        }
        (None, true) => Ok((scenario, Vec::new())),
    }
}

/// The sweep's controllers: the listed ones (each in the scenario, none twice), or every
/// controller of the scenario.
fn check_controllers(
    list: Option<Vec<String>>,
    scenario: &Scenario,
) -> Result<Vec<String>, SweepError> {
    let Some(list) = list else {
        return Ok(scenario.controller_names());
    };
    if list.is_empty() {
        return Err(invalid(
            "controllers".into(),
            "empty list; omit the key to run every controller".into(),
        ));
    }
    let have = scenario.controller_names();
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
    Ok(list)
}

/// The keys swept so far, with the scenarios each axis applies to: a key may be swept once
/// per scenario (twice only by axes whose `scenarios` lists are disjoint), and not be one the
/// case sets.
struct SweptKeys<'a> {
    keys: Vec<(String, Option<Vec<String>>)>,
    case_keys: Vec<String>,
    case: &'a str,
}

impl SweptKeys<'_> {
    /// Claims `key` for the axis whose key field is `field`, applying to `scenarios`
    /// (`None`: every scenario).
    fn claim(
        &mut self,
        field: String,
        key: &str,
        scenarios: Option<&[String]>,
    ) -> Result<(), SweepError> {
        if key.trim().is_empty() {
            return Err(invalid(field, "empty key".into()));
        }
        let overlap = |other: &Option<Vec<String>>| match (scenarios, other) {
            (Some(a), Some(b)) => a.iter().any(|s| b.contains(s)),
            _ => true,
        };
        if self.keys.iter().any(|(k, s)| k == key && overlap(s)) {
            return Err(invalid(
                field,
                format!(
                    "key `{key}` is swept twice (two axes of one key need disjoint `scenarios` lists)"
                ),
            ));
        }
        if self.case_keys.iter().any(|k| k == key) {
            return Err(invalid(
                field,
                format!(
                    "key `{key}` is set by case `{}`, which is applied last and would hide it",
                    self.case
                ),
            ));
        }
        self.keys
            .push((key.to_string(), scenarios.map(<[String]>::to_vec)));
        Ok(())
    }
}

/// An axis' `scenarios`, `reason` and `spec`, the list checked: not empty, no empty or
/// repeated name; `field` names the axis, e.g. `random[2]`.
fn scope(
    field: &str,
    scenarios: Option<Vec<String>>,
    reason: Option<String>,
    spec: Option<String>,
) -> Result<AxisScope, SweepError> {
    if let Some(list) = &scenarios {
        if list.is_empty() {
            return Err(invalid(
                format!("{field}.scenarios"),
                "empty list; omit the key for an axis of every scenario".into(),
            ));
        }
        for (j, name) in list.iter().enumerate() {
            if name.trim().is_empty() {
                return Err(invalid(
                    format!("{field}.scenarios[{j}]"),
                    "empty name; give a scenario name".into(),
                ));
            }
            if list[..j].contains(name) {
                return Err(invalid(
                    format!("{field}.scenarios[{j}]"),
                    format!("`{name}` is listed twice"),
                ));
            }
        }
    }
    Ok(AxisScope {
        scenarios,
        reason,
        spec,
    })
}

/// The width of a list of TOML values of one shape (`None`: scalars), or the error naming
/// the first value of another shape; `field` names the list, `key` the axis' key.
fn values_width(field: &str, key: &str, values: &[Value]) -> Result<Option<usize>, SweepError> {
    if values.is_empty() {
        return Err(invalid(
            field.to_string(),
            "empty list; give at least one value".into(),
        ));
    }
    let shape = |v: &Value| v.as_array().map(Vec::len);
    let width = shape(&values[0]);
    if let Some(j) = values.iter().position(|v| shape(v) != width) {
        return Err(invalid(
            format!("{field}[{j}]"),
            format!(
                "values of `{key}` must all be scalars or all arrays of the same length (value 0 is {})",
                width.map_or("a scalar".into(), |n| format!("an array of {n}"))
            ),
        ));
    }
    Ok(width)
}

/// `[[grid]]` number `i`: a claimed key and a non-empty list of values of one shape.
fn grid_axis(i: usize, g: RawGrid, keys: &mut SweptKeys) -> Result<GridAxis, SweepError> {
    let scope = scope(&format!("grid[{i}]"), g.scenarios, g.reason, g.spec)?;
    keys.claim(format!("grid[{i}].key"), &g.key, scope.scenarios.as_deref())?;
    let width = values_width(&format!("grid[{i}].values"), &g.key, &g.values)?;
    Ok(GridAxis {
        key: g.key,
        values: g.values,
        width,
        scope,
    })
}

/// Draws per grid point: `[monte_carlo] draws` (≥ 1, required by `[[random]]` axes), else 1.
fn draws(monte_carlo: Option<&RawMonteCarlo>, has_random: bool) -> Result<u64, SweepError> {
    match (monte_carlo, has_random) {
        (Some(m), _) if m.draws == 0 => Err(invalid(
            "monte_carlo.draws".into(),
            "0 is out of range: must be ≥ 1".into(),
        )),
        (Some(m), _) => Ok(m.draws),
        (None, true) => Err(invalid(
            "monte_carlo".into(),
            "[[random]] axes need [monte_carlo] draws = N".into(),
        )),
        (None, false) => Ok(1),
    }
}

/// `[[random]]` number `i`: a claimed key, the parameters of its distribution (and only
/// those), their common width and the distribution; `resolved` is the base scenario with
/// every default written out, where `scale` finds its base value.
fn random_axis(
    i: usize,
    r: RawRandom,
    resolved: &Table,
    keys: &mut SweptKeys,
) -> Result<RandomAxis, SweepError> {
    let field = |name: &str| format!("random[{i}].{name}");
    let scope = scope(
        &format!("random[{i}]"),
        r.scenarios.clone(),
        r.reason.clone(),
        r.spec.clone(),
    )?;
    keys.claim(field("key"), &r.key, scope.scenarios.as_deref())?;
    let params = r.check_params(&field)?;
    if let Some(values) = &r.values {
        let width = values_width(&field("values"), &r.key, values)?;
        return Ok(RandomAxis {
            key: r.key,
            dist: Distribution::Choice {
                values: values.clone(),
            },
            width,
            scope,
        });
    }
    let base_value = match r.dist {
        DistKind::Scale => Some(scale_base(&r.key, resolved, &field)?),
        _ => None,
    };
    let width = r.width(&params, base_value.as_ref(), resolved, &field)?;
    let dist = r.distribution(width.unwrap_or(1), base_value, &field)?;
    Ok(RandomAxis {
        key: r.key,
        dist,
        width,
        scope,
    })
}

/// The base value of a `scale` axis at `key`: its numbers and its width (`None`: a scalar).
fn scale_base(
    key: &str,
    resolved: &Table,
    field: &dyn Fn(&str) -> String,
) -> Result<(Vec<Real>, Option<usize>), SweepError> {
    let v = get_path(resolved, key).ok_or_else(|| {
        invalid(
            field("key"),
            format!(
                "dist = \"scale\" needs a base value, but the base scenario has none at `{key}`"
            ),
        )
    })?;
    numbers(v).ok_or_else(|| {
        invalid(
            field("key"),
            format!(
                "dist = \"scale\" needs a number or an array of numbers at `{key}`, found {}",
                toml_inline(v)
            ),
        )
    })
}

impl RawRandom {
    /// The distribution's name as written in the file.
    fn dist_name(&self) -> String {
        format!("{:?}", self.dist).to_lowercase()
    }

    /// The parameters given, each finite and non-empty, after checking that they are exactly
    /// those of the distribution.
    fn check_params(
        &self,
        field: &dyn Fn(&str) -> String,
    ) -> Result<Vec<(&'static str, &OneOrMany)>, SweepError> {
        let present: [(&'static str, &Option<OneOrMany>); 5] = [
            ("low", &self.low),
            ("high", &self.high),
            ("mean", &self.mean),
            ("std", &self.std),
            ("rel", &self.rel),
        ];
        let wanted: &[&str] = match self.dist {
            DistKind::Uniform => &["low", "high"],
            DistKind::Normal => &["mean", "std"],
            DistKind::Scale => &["rel"],
            DistKind::Choice => &[],
        };
        let dist_name = self.dist_name();
        match (self.dist, &self.values) {
            (DistKind::Choice, None) => {
                return Err(invalid(
                    field("values"),
                    "missing: dist = \"choice\" needs values = [...]".into(),
                ));
            }
            (DistKind::Choice, Some(_)) => {}
            (_, Some(_)) => {
                return Err(invalid(
                    field("values"),
                    format!(
                        "not a parameter of dist = \"{dist_name}\" (it takes {}); values = [...] is for dist = \"choice\"",
                        wanted.join(", ")
                    ),
                ));
            }
            (_, None) => {}
        }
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
        let params: Vec<(&'static str, &OneOrMany)> = present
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
        Ok(params)
    }

    /// The axis' width: the common length of the vector parameters and of a `scale` base
    /// value; for scalar parameters on a vector key, the length of the base scenario's value.
    fn width(
        &self,
        params: &[(&'static str, &OneOrMany)],
        base_value: Option<&(Vec<Real>, Option<usize>)>,
        resolved: &Table,
        field: &dyn Fn(&str) -> String,
    ) -> Result<Option<usize>, SweepError> {
        let mut width = base_value.and_then(|(_, w)| *w);
        for (name, p) in params {
            if let Some(n) = p.len() {
                match width {
                    Some(w) if w != n => {
                        return Err(invalid(
                            field(name),
                            format!(
                                "has {n} components but `{}` has {w}; use a scalar or {w} values",
                                self.key
                            ),
                        ));
                    }
                    None if base_value.is_some() => {
                        return Err(invalid(
                            field(name),
                            format!("`{}` is a scalar; give a scalar", self.key),
                        ));
                    }
                    _ => width = Some(n),
                }
            }
        }
        // Scalar bounds on a vector key broadcast to the base value's length.
        if width.is_none()
            && base_value.is_none()
            && let Some((_, Some(w))) = get_path(resolved, &self.key).and_then(numbers)
        {
            width = Some(w);
        }
        Ok(width)
    }

    /// The distribution of `n` components, its parameters broadcast and range-checked.
    fn distribution(
        &self,
        n: usize,
        base_value: Option<(Vec<Real>, Option<usize>)>,
        field: &dyn Fn(&str) -> String,
    ) -> Result<Distribution, SweepError> {
        let get = |p: &Option<OneOrMany>| p.as_ref().map(|p| p.broadcast(n)).unwrap_or_default();
        let non_negative = |name: &str, xs: &[Real]| match xs.iter().find(|x| **x < 0.0) {
            Some(x) => Err(invalid(
                field(name),
                format!("{x} is out of range: must be ≥ 0"),
            )),
            None => Ok(()),
        };
        Ok(match self.dist {
            DistKind::Uniform => {
                let (low, high) = (get(&self.low), get(&self.high));
                if let Some(k) = (0..n).find(|&k| low[k] > high[k]) {
                    return Err(invalid(
                        field("high"),
                        format!("component {k}: high = {} < low = {}", high[k], low[k]),
                    ));
                }
                if let Some(k) = (0..n).find(|&k| !(high[k] - low[k]).is_finite()) {
                    return Err(invalid(
                        field("high"),
                        format!(
                            "component {k}: the width high − low = {} − ({}) overflows to infinity; low and high must be finite and less than {:e} apart",
                            high[k],
                            low[k],
                            Real::MAX
                        ),
                    ));
                }
                Distribution::Uniform { low, high }
            }
            DistKind::Normal => {
                let std = get(&self.std);
                non_negative("std", &std)?;
                Distribution::Normal {
                    mean: get(&self.mean),
                    std,
                }
            }
            DistKind::Choice => Distribution::Choice {
                values: self.values.clone().unwrap_or_default(),
            },
            DistKind::Scale => {
                let rel = get(&self.rel);
                non_negative("rel", &rel)?;
                Distribution::Scale {
                    base: base_value.map(|(xs, _)| xs).unwrap_or_default(),
                    rel,
                }
            }
        })
    }
}

/// Grid points and runs (points × draws × controllers), or an error when they overflow.
pub(super) fn run_counts(
    grid: &[GridAxis],
    draws: u64,
    controllers: usize,
) -> Result<(u64, u64), SweepError> {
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
        .and_then(|x| x.checked_mul(controllers as u64))
        .ok_or_else(too_many)?;
    Ok((points, total))
}
