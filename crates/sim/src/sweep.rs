//! Parameter sweeps: a grid of values and/or Monte Carlo draws over any scenario key, every
//! run one controller of one scenario, executed in parallel and streamed in run-id order.
//!
//! # Sweep files
//!
//! A sweep is one TOML file. Unknown keys are errors (the message names the key, its line
//! and the valid keys). Every key path is a `--set` path of the scenario format (SPEC §9):
//! `initial.q1`, `true_plant.scale.m`, `controller.proposed.k21`, `quantizer.epsilon`, …
//!
//! ```toml
//! description = "what the sweep shows"        # optional
//! scenario = "paper-sim"       # preset name, or a scenario file relative to this file
//! # case = "q0=0.30"           # required when the scenario has [[case]] tables
//! set = ["sim.duration=10", "constraint.k=0.5"]  # base overrides, as `--set` (optional)
//! controllers = ["proposed", "finite-time"]     # default: every controller of the scenario
//! seed = 42                    # master seed of the random draws (default 0)
//! settle_band = 0.005          # metrics.settle_band of every run (optional)
//!
//! [[grid]]                     # any number; the runs cover their cartesian product
//! key = "controller.proposed.k21"
//! values = [4, 8, 12]          # any TOML values: numbers, vectors, strings, tables
//!
//! [monte_carlo]
//! draws = 200                  # draws per grid point (default 1 without this table)
//!
//! [[random]]                   # any number; drawn afresh for every draw
//! key = "initial.q1"
//! dist = "uniform"             # low + (high − low)·U[0, 1)
//! low = [-0.3, -0.3]           # scalar or vector (a scalar broadcasts)
//! high = [0.3, 0.3]
//!
//! [[random]]
//! key = "true_plant.disturbance.amplitude"
//! dist = "normal"              # mean + std·N(0, 1)
//! mean = [0.05, 0.05]
//! std = 0.01
//!
//! [[random]]
//! key = "true_plant.scale.m"
//! dist = "scale"               # base·(1 + rel·U[−1, 1)), base = the scenario's value
//! rel = 0.3
//! ```
//!
//! A value is a vector when `low`/`high` (`mean`/`std`, `rel`) is, or when the base
//! scenario's value at the key is an array (scalar parameters then apply to every component,
//! each drawn independently); it is written as an array override (`initial.q1=[a, b]`), a
//! scalar otherwise.
//!
//! # Runs
//!
//! With `P` grid points (the product of the grids' lengths, 1 without grids), `D` draws and
//! `C` controllers there are `N = P·D·C` runs, numbered
//!
//! ```text
//! run_id = (point·D + draw)·C + controller
//! ```
//!
//! so the controller varies fastest, then the draw, then the grid point; grid points are in
//! odometer order (the last `[[grid]]` varies fastest), controllers in the order of
//! `controllers`. The overrides of a run are applied in this order: the base `set`, then
//! `settle_band`, then the grid values, then the random values (file order); a `case` is
//! applied last, as `helictl run --case` does, so no swept key may be one the case sets.
//!
//! # Random numbers
//!
//! The random values of draw `m = (run_id / C) mod D` come from ChaCha8 keyed by the master
//! seed and `m` alone ([`draw_rng`]), taken in file order, components in order. A run is
//! therefore reproducible from the sweep file and its run id, whatever the shard, the thread
//! count or the order in which runs finish; and every controller and grid point sees the same
//! draws (common random numbers), so their distributions compare pair by pair.
//!
//! # Failures
//!
//! [`Sweep::check`] runs before anything else: a sweep file whose base scenario does not load
//! or validate, or whose run 0 (or any single grid value) does not parse, is bad input. A
//! run whose values fail validation (e.g. an infeasible start for the constrained controller,
//! [`ScenarioError::InfeasibleStart`]) is a row with status `error` and its message; a run
//! that stops early (a non-finite state) has status `incomplete`. Either way the sweep goes
//! on.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use helictl_core::Real;
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use toml::{Table, Value};

use crate::run::{self, Summary};
use crate::scenario::{Scenario, ScenarioError, parse_value, read_source, set_path};
use crate::trace::Trace;

/// How many runs a worker may finish ahead of the oldest run not yet written: bounds the
/// reorder buffer of [`execute`] whatever the number of runs.
pub const REORDER_WINDOW: u64 = 1024;

/// Everything that can be wrong with a sweep file, or with writing its rows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// The sweep file could not be read.
    #[error("cannot read sweep file {path}: {message}")]
    Io {
        /// The path given.
        path: String,
        /// The OS error.
        message: String,
    },
    /// TOML syntax error, unknown key or wrong type; the message gives key, line and column.
    #[error("sweep file {source_name}: {message}")]
    Format {
        /// The file.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A value of the sweep file that is out of range or inconsistent.
    #[error("sweep file: {field}: {message}")]
    Invalid {
        /// The key, e.g. `random[1].std` or `grid[0].values`.
        field: String,
        /// What is wrong and what would be valid.
        message: String,
    },
    /// The base scenario, or one run's scenario, is rejected.
    #[error("{context}: {error}")]
    Scenario {
        /// Which scenario: `base scenario`, `run 0 (controller proposed)`, ….
        context: String,
        /// The scenario's error.
        error: ScenarioError,
    },
    /// A run id outside `0..N`.
    #[error("run id {run_id} is out of range: the sweep has {total} runs (0..={last})", last = total.saturating_sub(1))]
    RunId {
        /// The id asked for.
        run_id: u64,
        /// Number of runs.
        total: u64,
    },
    /// Writing a row or a trace failed.
    #[error("run {run_id}: {message}")]
    Output {
        /// The run being written.
        run_id: u64,
        /// The error.
        message: String,
    },
}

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

/// One `[[grid]]` axis.
#[derive(Debug, Clone, PartialEq)]
pub struct GridAxis {
    /// Scenario key path.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<Value>,
    /// Length of the vector values, `None` for scalars.
    pub width: Option<usize>,
}

/// The distribution of one `[[random]]` axis, per component.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// `low + (high − low)·U`, `U` uniform in `[0, 1)`.
    Uniform {
        /// Lower bounds.
        low: Vec<Real>,
        /// Upper bounds (≥ low).
        high: Vec<Real>,
    },
    /// `mean + std·Z`, `Z` standard normal (Box–Muller).
    Normal {
        /// Means.
        mean: Vec<Real>,
        /// Standard deviations (≥ 0).
        std: Vec<Real>,
    },
    /// `base·(1 + rel·(2U − 1))`: relative ±rel around the base scenario's value.
    Scale {
        /// The base scenario's value.
        base: Vec<Real>,
        /// Relative half-widths (≥ 0).
        rel: Vec<Real>,
    },
}

/// One `[[random]]` axis.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomAxis {
    /// Scenario key path.
    pub key: String,
    /// The distribution.
    pub dist: Distribution,
    /// Length of the vector value, `None` for a scalar.
    pub width: Option<usize>,
}

impl RandomAxis {
    fn draw(&self, rng: &mut ChaCha8Rng) -> Value {
        let unit = |rng: &mut ChaCha8Rng| (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        let n = self.width.unwrap_or(1);
        let xs: Vec<Real> = (0..n)
            .map(|i| match &self.dist {
                Distribution::Uniform { low, high } => low[i] + (high[i] - low[i]) * unit(rng),
                Distribution::Normal { mean, std } => {
                    // Box–Muller with u1 in (0, 1] so the logarithm is finite.
                    let u1 = 1.0 - unit(rng);
                    let u2 = unit(rng);
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    mean[i] + std[i] * z
                }
                Distribution::Scale { base, rel } => {
                    base[i] * (1.0 + rel[i] * (2.0 * unit(rng) - 1.0))
                }
            })
            .collect();
        match self.width {
            None => Value::Float(xs[0]),
            Some(_) => Value::Array(xs.into_iter().map(Value::Float).collect()),
        }
    }
}

/// The ChaCha8 generator of draw `draw` under master seed `seed`: keyed by the 32 bytes
/// `seed (LE) ‖ draw (LE) ‖ "helictl-sweep\0\0\0"`, so distinct draws are independent streams.
pub fn draw_rng(seed: u64, draw: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&draw.to_le_bytes());
    key[16..29].copy_from_slice(b"helictl-sweep");
    ChaCha8Rng::from_seed(key)
}

/// What one run is: its position in the sweep and its overrides.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Run id, `0..N`.
    pub run_id: u64,
    /// Grid point, `0..P`.
    pub point: u64,
    /// Monte Carlo draw, `0..D`.
    pub draw: u64,
    /// Controller name.
    pub controller: String,
    /// The swept keys and their values for this run: grid axes, then random axes.
    pub values: Vec<(String, Value)>,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunStatus {
    /// Every sample computed.
    Ok,
    /// Stopped early (non-finite state, integrator failure); metrics of the samples so far.
    Incomplete,
    /// The run's scenario was rejected; no metrics.
    Error,
}

impl RunStatus {
    /// `ok`, `incomplete` or `error`, as in the `status` column.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Incomplete => "incomplete",
            RunStatus::Error => "error",
        }
    }
}

/// The result of one run: one row of `sweep.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// What was run.
    pub spec: RunSpec,
    /// How it ended.
    pub status: RunStatus,
    /// The error or the termination reason; empty when ok.
    pub message: String,
    /// The run's summary (none when the scenario was rejected).
    pub summary: Option<Summary>,
}

/// The metric columns of a row, after the swept keys (see [`metric_cells`]).
pub const METRIC_COLUMNS: [&str; 40] = [
    "theta.rms",
    "theta.iae",
    "theta.ise",
    "theta.itae",
    "theta.max_abs",
    "theta.rms_last_half",
    "theta.settling_time",
    "theta.control_energy",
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

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Looks up a `--set` key path in a resolved scenario table (`controller.NAME.key` by name,
/// kind or index, as [`set_path`] does).
fn get_path<'a>(table: &'a Table, path: &str) -> Option<&'a Value> {
    let parts: Vec<&str> = path.split('.').collect();
    let mut cur = table;
    let mut i = 0;
    while i + 1 < parts.len() {
        if parts[i] == "controller" {
            let list = cur.get("controller")?.as_array()?;
            let sel = parts[i + 1];
            let name = |v: &Value| {
                let t = v.as_table();
                let get = |k| t.and_then(|t| t.get(k)).and_then(|v| v.as_str());
                get("name").or_else(|| get("kind")).map(str::to_string)
            };
            let idx = list
                .iter()
                .position(|v| name(v).as_deref() == Some(sel))
                .or_else(|| sel.parse::<usize>().ok().filter(|&k| k < list.len()))?;
            cur = list[idx].as_table()?;
            i += 2;
            if i >= parts.len() {
                return None;
            }
            continue;
        }
        cur = cur.get(parts[i])?.as_table()?;
        i += 1;
    }
    cur.get(parts[parts.len() - 1])
}

fn numbers(v: &Value) -> Option<(Vec<Real>, Option<usize>)> {
    let num = |v: &Value| match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as Real),
        _ => None,
    };
    match v {
        Value::Array(a) => Some((a.iter().map(num).collect::<Option<_>>()?, Some(a.len()))),
        other => Some((vec![num(other)?], None)),
    }
}

/// A parsed, consistent sweep file (see the module docs). Build one with [`Sweep::load`],
/// then [`check`](Sweep::check) it.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file as given (for messages and reproduction commands).
    pub source: String,
    /// One line saying what it shows.
    pub description: String,
    /// The base scenario: a preset name, or the file path (joined to the sweep file's folder).
    pub scenario: String,
    /// The `[[case]]` of the base scenario, if it has cases.
    pub case: Option<String>,
    /// Base overrides (`key=value`), `settle_band` appended as `metrics.settle_band=…`.
    pub set: Vec<String>,
    /// Controllers, in run order.
    pub controllers: Vec<String>,
    /// Master seed.
    pub seed: u64,
    /// Grid axes.
    pub grid: Vec<GridAxis>,
    /// Monte Carlo draws per grid point (1 without `[monte_carlo]`).
    pub draws: u64,
    /// Random axes.
    pub random: Vec<RandomAxis>,
    /// SHA-256 (hex) of the sweep file's bytes.
    pub file_sha256: String,
    /// SHA-256 (hex) of the base scenario's text.
    pub scenario_sha256: String,
    /// Base scenario table with `set` applied.
    base: Table,
    total: u64,
    points: u64,
}

impl Sweep {
    /// Reads and parses the sweep file at `path`; a relative scenario path is resolved
    /// against the file's folder.
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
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

    /// Number of runs `N = P·D·C`.
    pub fn total_runs(&self) -> u64 {
        self.total
    }

    /// Number of grid points `P`.
    pub fn grid_points(&self) -> u64 {
        self.points
    }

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

    /// The random values of draw `m` (independent of everything but the seed and `m`).
    pub fn draw_values(&self, draw: u64) -> Vec<(String, Value)> {
        let mut rng = draw_rng(self.seed, draw);
        self.random
            .iter()
            .map(|a| (a.key.clone(), a.draw(&mut rng)))
            .collect()
    }

    /// The grid values of point `p` (odometer order, last axis fastest).
    pub fn point_values(&self, point: u64) -> Vec<(String, Value)> {
        let mut rest = point;
        let mut idx = vec![0usize; self.grid.len()];
        for (i, g) in self.grid.iter().enumerate().rev() {
            let n = g.values.len() as u64;
            idx[i] = (rest % n) as usize;
            rest /= n;
        }
        self.grid
            .iter()
            .zip(idx)
            .map(|(g, i)| (g.key.clone(), g.values[i].clone()))
            .collect()
    }

    /// What run `run_id` is.
    pub fn spec(&self, run_id: u64) -> Result<RunSpec, SweepError> {
        if run_id >= self.total {
            return Err(SweepError::RunId {
                run_id,
                total: self.total,
            });
        }
        let c = self.controllers.len() as u64;
        let controller = self.controllers[(run_id % c) as usize].clone();
        let sample = run_id / c;
        let (point, draw) = (sample / self.draws, sample % self.draws);
        let mut values = self.point_values(point);
        values.extend(self.draw_values(draw));
        Ok(RunSpec {
            run_id,
            point,
            draw,
            controller,
            values,
        })
    }

    /// The `key=value` overrides that turn the base scenario into this run's (base `set`,
    /// then the run's values): `Scenario::load(scenario, &overrides)`, then the case and the
    /// controller, is this run.
    pub fn overrides(&self, spec: &RunSpec) -> Vec<String> {
        let mut o = self.set.clone();
        o.extend(
            spec.values
                .iter()
                .map(|(k, v)| format!("{k}={}", toml_inline(v))),
        );
        o
    }

    /// The single-controller scenario of a run (not yet validated).
    pub fn scenario_for(&self, spec: &RunSpec) -> Result<Scenario, ScenarioError> {
        let mut t = self.base.clone();
        for (k, v) in &spec.values {
            set_path(&mut t, k, v.clone())?;
        }
        let mut s = Scenario::from_table(t)?;
        if let Some(c) = &self.case {
            s = s.case(c)?;
        }
        s.select_controller(&spec.controller)?;
        Ok(s)
    }

    /// The pre-flight check: the base scenario validates (an infeasible start is let through,
    /// since the swept values may move it), run 0 and every single grid value parse.
    pub fn check(&self) -> Result<(), SweepError> {
        let ctx = |context: String| move |error| SweepError::Scenario { context, error };
        let mut base =
            Scenario::from_table(self.base.clone()).map_err(ctx("base scenario".into()))?;
        if let Some(c) = &self.case {
            base = base.case(c).map_err(ctx("base scenario".into()))?;
        }
        base.controllers
            .retain(|c| self.controllers.contains(&c.name));
        match base.validate() {
            Ok(()) | Err(ScenarioError::InfeasibleStart { .. }) => {}
            Err(e) => return Err(ctx("base scenario".into())(e)),
        }
        if self.total == 0 {
            return Ok(());
        }
        let first = self.spec(0)?;
        self.scenario_for(&first)
            .map_err(ctx(format!("run 0 (controller {})", first.controller)))?;
        for (i, g) in self.grid.iter().enumerate() {
            for (j, v) in g.values.iter().enumerate().skip(1) {
                let mut spec = first.clone();
                spec.values[i].1 = v.clone();
                self.scenario_for(&spec).map_err(ctx(format!(
                    "grid[{i}] `{}` value {j} ({})",
                    g.key,
                    toml_inline(v)
                )))?;
            }
        }
        Ok(())
    }

    /// Runs run `run_id`; the trace is returned too when `keep_trace`.
    pub fn run(
        &self,
        run_id: u64,
        keep_trace: bool,
    ) -> Result<(RunRecord, Option<Trace>), SweepError> {
        let spec = self.spec(run_id)?;
        let error = |spec: RunSpec, e: String| RunRecord {
            spec,
            status: RunStatus::Error,
            message: e,
            summary: None,
        };
        let scenario = match self
            .scenario_for(&spec)
            .and_then(|s| s.validate().map(|()| s))
        {
            Ok(s) => s,
            Err(e) => return Ok((error(spec, e.to_string()), None)),
        };
        let entry = &scenario.controllers[0];
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run::run(&scenario, entry, None)
        }));
        Ok(match outcome {
            Ok(Ok(r)) => {
                let complete = r.summary.complete;
                let record = RunRecord {
                    spec,
                    status: if complete {
                        RunStatus::Ok
                    } else {
                        RunStatus::Incomplete
                    },
                    message: if complete {
                        String::new()
                    } else {
                        r.summary.termination.to_string()
                    },
                    summary: Some(r.summary),
                };
                (record, keep_trace.then_some(r.trace))
            }
            Ok(Err(e)) => (error(spec, e.to_string()), None),
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                (error(spec, format!("the run panicked: {what}")), None)
            }
        })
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

/// Which run ids to execute: `first, first + step, …` (`len` of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Selection {
    /// First run id.
    pub first: u64,
    /// Distance between run ids.
    pub step: u64,
    /// Number of runs.
    pub len: u64,
}

impl Selection {
    /// Every run of a sweep of `total` runs.
    pub fn all(total: u64) -> Selection {
        Selection {
            first: 0,
            step: 1,
            len: total,
        }
    }

    /// Shard `index` of `count`: the runs `r` with `r mod count = index`.
    pub fn shard(total: u64, index: u64, count: u64) -> Selection {
        assert!(count > 0 && index < count, "shard {index} of {count}");
        Selection {
            first: index,
            step: count,
            len: if index >= total {
                0
            } else {
                (total - index - 1) / count + 1
            },
        }
    }

    /// Run `run_id` alone.
    pub fn only(run_id: u64) -> Selection {
        Selection {
            first: run_id,
            step: 1,
            len: 1,
        }
    }

    /// The `k`-th run id.
    pub fn get(&self, k: u64) -> u64 {
        self.first + k * self.step
    }

    /// The run ids in order.
    pub fn iter(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.len).map(|k| self.get(k))
    }
}

/// Writes one kept trace (`run_id`, trace); an error stops the sweep.
pub type TraceSink<'a> = &'a (dyn Fn(u64, &Trace) -> Result<(), String> + Sync);

/// Called on a worker thread as each run finishes (any order), e.g. to advance a bar.
pub type DoneHook<'a> = &'a (dyn Fn(&RunRecord) + Sync);

/// Runs the selected runs on `pool` and hands every record to `sink` in run-id order, on the
/// calling thread. Traces, if `traces` is given, are written by the workers as runs finish.
///
/// Workers take run ids in order from a shared counter and never get more than
/// [`REORDER_WINDOW`] runs ahead of the oldest unwritten one, so memory does not grow with the
/// number of runs. Results do not depend on the pool size: each run is a pure function of the
/// sweep and its id.
pub fn execute<F>(
    sweep: &Sweep,
    selection: &Selection,
    pool: &rayon::ThreadPool,
    traces: Option<TraceSink<'_>>,
    done: Option<DoneHook<'_>>,
    mut sink: F,
) -> Result<(), SweepError>
where
    F: FnMut(RunRecord) -> Result<(), String>,
{
    let next = AtomicU64::new(0);
    let written = AtomicU64::new(0);
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Result<(u64, RunRecord), SweepError>>();
    std::thread::scope(|scope| {
        let (next, written, abort) = (&next, &written, &abort);
        scope.spawn(move || {
            pool.broadcast(|_| {
                let tx = tx.clone();
                loop {
                    if abort.load(Ordering::Relaxed) {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= selection.len {
                        break;
                    }
                    while k >= written.load(Ordering::Acquire) + REORDER_WINDOW {
                        if abort.load(Ordering::Relaxed) {
                            return;
                        }
                        std::thread::sleep(Duration::from_millis(2));
                    }
                    let id = selection.get(k);
                    let msg = sweep.run(id, traces.is_some()).and_then(|(rec, trace)| {
                        if let (Some(write), Some(trace)) = (traces, &trace) {
                            write(id, trace).map_err(|message| SweepError::Output {
                                run_id: id,
                                message,
                            })?;
                        }
                        if let Some(d) = done {
                            d(&rec);
                        }
                        Ok((k, rec))
                    });
                    let failed = msg.is_err();
                    if tx.send(msg).is_err() || failed {
                        abort.store(true, Ordering::Relaxed);
                        break;
                    }
                }
            });
            drop(tx);
        });
        let mut pending: BTreeMap<u64, RunRecord> = BTreeMap::new();
        let mut want = 0u64;
        let result = (|| {
            for msg in rx.iter() {
                let (k, rec) = msg?;
                pending.insert(k, rec);
                while let Some(rec) = pending.remove(&want) {
                    let id = rec.spec.run_id;
                    sink(rec).map_err(|message| SweepError::Output {
                        run_id: id,
                        message,
                    })?;
                    want += 1;
                    written.store(want, Ordering::Release);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            abort.store(true, Ordering::Relaxed);
        }
        result
    })
}
