//! Gain tuning (`helictl tune`): CMA-ES ([`cmaes`]) over a controller's gains, every
//! evaluation a full closed-loop simulation of the scenario ([`run::run`]), optionally on
//! the same N Monte Carlo plants for every candidate (a sweep file's `[[random]]` axes, or
//! draws from an identification's covariance), then the winner and the starting gains
//! scored on fresh held-out draws.
//!
//! **Search space.** Each `--param KEY=LO..HI` is one coordinate in `[0, 1]`: linear, or
//! logarithmic when `LO > 0` and `HI/LO ≥ 10` (a range spanning a decade). CMA-ES starts at
//! the scenario's gains (clipped into the ranges) with `σ = 0.3`; a sample outside `[0, 1]`
//! is evaluated at its projection and ranked with the penalty `(1 + ‖x − proj x‖²)`.
//!
//! **Objective.** A weighted sum of the summary metrics (the `sweep.csv` metric columns,
//! e.g. `theta.rms`), on one draw; over the draws the mean or the worst case
//! ([`Robust`]). A run that did not complete, or (for a constrained controller) has any
//! sample with ‖z1‖ ≥ c, is infeasible: infeasible candidates rank below every feasible one,
//! among themselves by their violations, so a tuned constrained controller never trades the
//! bound for error.
//!
//! **Draws.** Each run is `Sweep::scenario_for` of the base sweep with the candidate's gains
//! and the draw's values as the run's values, so the sweep's override order and its
//! random-number streams ([`crate::sweep::draw_rng`]) apply; training draws are `0..N`,
//! held-out draws `N..N+H`.

pub mod cmaes;

use std::path::Path;

use helictl_core::Real;
use nalgebra::{DMatrix, DVector};
use rand_core::Rng;
use rayon::prelude::*;
use serde::Serialize;
use toml::Value;

use crate::sweep::{
    METRIC_COLUMNS, RunSpec, Sweep, SweepError, draw_rng, metric_cells, toml_inline,
};
use helictl_scenario::{ControllerEntry, Scenario, ScenarioError};
use helictl_sim::run;

/// Everything that can be wrong with a tuning request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TuneError {
    /// A bad option value; the message says what is valid.
    #[error("--{option}: {message}")]
    BadOption {
        /// The option.
        option: String,
        /// What is wrong.
        message: String,
    },
    /// The scenario is rejected.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
    /// The sweep (base or `[[random]]` file) is rejected.
    #[error("{0}")]
    Sweep(#[from] SweepError),
    /// `--from-identify` cannot be used.
    #[error("--from-identify {path}: {message}")]
    Identify {
        /// The directory.
        path: String,
        /// What is wrong.
        message: String,
    },
}

fn bad(option: &str, message: String) -> TuneError {
    TuneError::BadOption {
        option: option.into(),
        message,
    }
}

/// One tuned coordinate: `controller.NAME.FIELD` or one component `FIELD[i]` of a vector gain.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamRange {
    /// As given, e.g. `kp[0]`.
    pub label: String,
    /// The scenario field, e.g. `kp`.
    pub field: String,
    /// The component of a vector field (none: a scalar, or every component of a vector).
    pub index: Option<usize>,
    /// Lower bound.
    pub lo: Real,
    /// Upper bound.
    pub hi: Real,
    /// Searched on a log scale.
    pub log: bool,
}

impl ParamRange {
    /// Parses `KEY=LO..HI`; KEY is `FIELD`, `FIELD[i]`, or either with a
    /// `controller.NAME.` prefix (which must name `controller`).
    pub fn parse(controller: &str, spec: &str) -> Result<ParamRange, TuneError> {
        let err = |m: String| bad("param", format!("`{spec}`: {m}"));
        let (key, range) = spec
            .split_once('=')
            .ok_or_else(|| err("expected KEY=LO..HI, e.g. kp[0]=1..200".into()))?;
        let (lo, hi) = range
            .split_once("..")
            .ok_or_else(|| err("the range must be LO..HI".into()))?;
        let num = |s: &str| {
            s.trim()
                .parse::<Real>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(format!("`{}` is not a finite number", s.trim())))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if lo >= hi {
            return Err(err(format!("LO = {lo} must be below HI = {hi}")));
        }
        let mut key = key.trim().to_string();
        let prefix = format!("controller.{controller}.");
        if let Some(rest) = key.strip_prefix(&prefix) {
            key = rest.to_string();
        } else if key.starts_with("controller.") {
            return Err(err(format!(
                "the key addresses another controller; --controller is `{controller}`"
            )));
        }
        let (field, index) = match key.split_once('[') {
            Some((f, rest)) => {
                let i = rest
                    .strip_suffix(']')
                    .and_then(|s| s.parse::<usize>().ok())
                    .ok_or_else(|| err("an index is written FIELD[i], i = 0 or 1".into()))?;
                (f.to_string(), Some(i))
            }
            None => (key.clone(), None),
        };
        // a plugin's parameters are one level down: `params.kp`
        let nested = field.strip_prefix("params.").unwrap_or(&field);
        if nested.is_empty() || nested.contains('.') {
            return Err(err(format!("`{field}` is not a field of the controller")));
        }
        Ok(ParamRange {
            label: key,
            field,
            index,
            lo,
            hi,
            log: lo > 0.0 && hi / lo >= 10.0,
        })
    }

    /// The value at search coordinate `x ∈ [0, 1]`.
    pub fn value(&self, x: Real) -> Real {
        let x = x.clamp(0.0, 1.0);
        if self.log {
            (self.lo.ln() + x * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + x * (self.hi - self.lo)
        }
    }

    /// The search coordinate of `v` (clipped into the range).
    pub fn coord(&self, v: Real) -> Real {
        let v = v.clamp(self.lo, self.hi);
        if self.log {
            (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }
}

/// A weighted sum of metric columns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Objective {
    /// `(metric column, weight ≥ 0)`.
    pub terms: Vec<(String, Real)>,
}

impl Default for Objective {
    /// `theta.rms + psi.rms + 1e-5 (theta.control_energy + psi.control_energy)`: the two RMS
    /// errors plus a small weight on applied-voltage energy (V²·s; 1e-5 makes the paper
    /// plant's hover energy over 20 s, about 1e3 V²·s, weigh 0.01 rad).
    fn default() -> Self {
        Objective {
            terms: vec![
                ("theta.rms".into(), 1.0),
                ("psi.rms".into(), 1.0),
                ("theta.control_energy".into(), 1e-5),
                ("psi.control_energy".into(), 1e-5),
            ],
        }
    }
}

impl Objective {
    /// Parses `metric=weight,metric=weight,…` (metric columns of `sweep.csv`).
    pub fn parse(spec: &str) -> Result<Objective, TuneError> {
        let mut terms = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, w) = item.split_once('=').unwrap_or((item, "1"));
            let k = k.trim();
            if !METRIC_COLUMNS.contains(&k) {
                return Err(bad(
                    "objective",
                    format!(
                        "`{k}` is not a metric; valid: {}",
                        METRIC_COLUMNS.join(", ")
                    ),
                ));
            }
            let w: Real = w
                .trim()
                .parse()
                .ok()
                .filter(|w: &Real| w.is_finite() && *w >= 0.0)
                .ok_or_else(|| {
                    bad(
                        "objective",
                        format!("weight `{}` of {k}: must be a finite number >= 0", w.trim()),
                    )
                })?;
            terms.push((k.to_string(), w));
        }
        if terms.is_empty() {
            return Err(bad(
                "objective",
                "no term; e.g. theta.rms=1,psi.rms=1".into(),
            ));
        }
        Ok(Objective { terms })
    }

    /// The objective of one run's summary (`∞` where a term has no value).
    pub fn of(&self, summary: &run::Summary) -> Real {
        let cells = metric_cells(summary);
        let duration = summary_duration(summary);
        self.terms
            .iter()
            .map(|(k, w)| {
                let i = METRIC_COLUMNS.iter().position(|c| c == k).unwrap_or(0);
                let v = cells[i].parse::<Real>().unwrap_or(
                    // a settling time that never came counts as the whole run
                    if k.ends_with("settling_time") {
                        duration
                    } else {
                        Real::INFINITY
                    },
                );
                w * v
            })
            .sum()
    }
}

/// The simulated duration of a run (s): samples × Ts, recovered from its timing fields.
fn summary_duration(s: &run::Summary) -> Real {
    s.real_time_factor * s.wall_time.max(1e-9)
}

/// Mean or worst case over the draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Robust {
    /// The mean objective.
    Mean,
    /// The largest objective.
    Worst,
}

/// Plants drawn from an identification (`identify.json`): `N(θ̂, Σ)` over its free
/// parameters (`free`, their `estimates` and the `covariance` of the output-error fit,
/// `s²(JᵀJ)⁻¹` with the residuals' correlation factor), as `true_plant.scale` factors over
/// the scenario's nominal model. The parameters `identify` held fixed (`J_d` when the yaw
/// axis is not identifiable) are not drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifiedDraws {
    /// The free parameters' names (`J_f`, …).
    pub names: Vec<String>,
    /// Their estimates.
    pub mean: Vec<Real>,
    /// The lower Cholesky factor `L` of their covariance (`Σ = L Lᵀ`).
    pub chol: DMatrix<Real>,
}

/// An `identify.json` being read: its directory and file name, for the errors.
struct IdentifyFile<'a> {
    dir: &'a Path,
    file: String,
}

impl IdentifyFile<'_> {
    /// An error about the file.
    fn err(&self, message: String) -> TuneError {
        TuneError::Identify {
            path: self.dir.display().to_string(),
            message,
        }
    }

    /// An error about field `name` of the file: it `what`.
    fn field(&self, name: &str, what: &str) -> TuneError {
        self.err(format!("{}: field `{name}` {what}", self.file))
    }

    /// The `free` parameters' names: a non-empty list of [`crate::identify::PARAM_NAMES`].
    fn free_names(&self, v: &serde_json::Value) -> Result<Vec<String>, TuneError> {
        let free = v["free"]
            .as_array()
            .ok_or_else(|| self.field("free", "is missing or not a list of parameter names"))?;
        let mut names = Vec::with_capacity(free.len());
        for (k, n) in free.iter().enumerate() {
            let n = n
                .as_str()
                .filter(|n| crate::identify::PARAM_NAMES.contains(n))
                .ok_or_else(|| {
                    self.field(
                        &format!("free[{k}]"),
                        &format!(
                            "= {n} is not an identified parameter (valid: {})",
                            crate::identify::PARAM_NAMES.join(", ")
                        ),
                    )
                })?;
            names.push(n.to_string());
        }
        if names.is_empty() {
            return Err(self.field("free", "is empty: no parameter was estimated"));
        }
        Ok(names)
    }

    /// The finite `value` of each of `names` in `estimates`.
    fn estimates(&self, v: &serde_json::Value, names: &[String]) -> Result<Vec<Real>, TuneError> {
        let est = v["estimates"]
            .as_array()
            .ok_or_else(|| self.field("estimates", "is missing or not a list"))?;
        names
            .iter()
            .map(|n| {
                est.iter()
                    .find(|e| e["name"].as_str() == Some(n))
                    .and_then(|e| e["value"].as_f64())
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        self.field(
                            "estimates",
                            &format!("has no finite `value` for {n}, which `free` lists"),
                        )
                    })
            })
            .collect()
    }

    /// The `covariance`: a `k × k` matrix of finite numbers, symmetric to `1e-9` of the
    /// geometric mean of the two variances.
    fn covariance(&self, v: &serde_json::Value, k: usize) -> Result<DMatrix<Real>, TuneError> {
        let field = |name: &str, what: &str| self.field(name, what);
        let rows = v["covariance"]
            .as_array()
            .ok_or_else(|| field("covariance", "is missing or not a matrix"))?;
        let shape_ok = rows.len() == k
            && rows
                .iter()
                .all(|r| r.as_array().is_some_and(|r| r.len() == k));
        if !shape_ok {
            return Err(field(
                "covariance",
                &format!("must be a {k} x {k} matrix (one row and column per `free` parameter)"),
            ));
        }
        let mut cov = DMatrix::zeros(k, k);
        for i in 0..k {
            for j in 0..k {
                cov[(i, j)] = rows[i][j]
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        field(
                            &format!("covariance[{i}][{j}]"),
                            &format!("= {} is not a finite number", rows[i][j]),
                        )
                    })?;
            }
        }
        for i in 0..k {
            for j in 0..i {
                let scale = (cov[(i, i)].abs() * cov[(j, j)].abs()).sqrt();
                if (cov[(i, j)] - cov[(j, i)]).abs() > 1e-9 * scale {
                    return Err(field(
                        "covariance",
                        &format!(
                            "is not symmetric: [{i}][{j}] = {} but [{j}][{i}] = {}",
                            cov[(i, j)],
                            cov[(j, i)]
                        ),
                    ));
                }
            }
        }
        Ok(cov)
    }

    /// The lower Cholesky factor of `cov` (of the parameters `names`), which must be
    /// positive definite.
    fn cholesky(&self, cov: DMatrix<Real>, names: &[String]) -> Result<DMatrix<Real>, TuneError> {
        let k = names.len();
        // positive definite, judged on the correlation matrix (scale-free: the parameters'
        // variances span decades) with a margin for rounding, so that a singular covariance
        // that Cholesky passes on a rounding-error pivot is refused too
        let not_pd = |why: String| {
            self.field(
                "covariance",
                &format!("is not positive definite ({why}): no Gaussian can be drawn from it"),
            )
        };
        if let Some(i) = (0..k).find(|&i| cov[(i, i)] <= 0.0) {
            return Err(not_pd(format!(
                "the variance of {} is {:e}",
                names[i],
                cov[(i, i)]
            )));
        }
        let corr = DMatrix::from_fn(k, k, |i, j| {
            cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt()
        });
        let lo = nalgebra::SymmetricEigen::new(corr)
            .eigenvalues
            .iter()
            .cloned()
            .fold(Real::INFINITY, Real::min);
        if lo.is_nan() || lo < 1e-10 {
            return Err(not_pd(format!(
                "the smallest eigenvalue of its correlation matrix is {lo:e}"
            )));
        }
        let chol = cov
            .cholesky()
            .ok_or_else(|| not_pd("Cholesky factorization failed".into()))?;
        Ok(chol.l())
    }
}

impl IdentifiedDraws {
    /// Reads `DIR/identify.json`; an error names the file, the field and what is wrong.
    pub fn load(dir: &Path) -> Result<IdentifiedDraws, TuneError> {
        let path = dir.join("identify.json");
        let f = IdentifyFile {
            dir,
            file: path.display().to_string(),
        };
        let file = &f.file;
        let text = std::fs::read_to_string(&path).map_err(|e| {
            f.err(format!(
                "cannot read {file}: {e} (the --out directory of `helictl identify`)"
            ))
        })?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| f.err(format!("{file} is not valid JSON: {e}")))?;
        let names = f.free_names(&v)?;
        let mean = f.estimates(&v, &names)?;
        let cov = f.covariance(&v, names.len())?;
        let chol = f.cholesky(cov, &names)?;
        Ok(IdentifiedDraws { names, mean, chol })
    }

    /// The physical values of the free parameters in draw `draw`: `θ̂ + L z` with `z`
    /// standard normal (Box–Muller on the sweep's stream of that draw,
    /// [`crate::sweep::draw_rng`]`(seed, draw)`), so every candidate sees the same plants.
    pub fn sample(&self, seed: u64, draw: u64) -> Vec<Real> {
        let mut rng = draw_rng(seed, draw);
        let mut normal = || {
            let u1 = 1.0 - (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
            let u2 = (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let z = DVector::from_fn(self.names.len(), |_, _| normal());
        let x = &self.chol * z;
        (0..self.names.len()).map(|i| self.mean[i] + x[i]).collect()
    }

    /// The `true_plant.scale.NAME` values of draw `draw`: [`sample`](Self::sample) over the
    /// nominal model's values (a scale factor at least 1e-6: a draw cannot flip a sign).
    fn values(&self, seed: u64, draw: u64, nominal: &Scenario) -> Vec<(String, Value)> {
        let x = self.sample(seed, draw);
        let p = nominal.plant.params();
        self.names
            .iter()
            .zip(x)
            .map(|(n, v)| {
                let idx = crate::identify::PARAM_NAMES
                    .iter()
                    .position(|m| m == n)
                    .unwrap_or(0);
                let nom = crate::identify::get(&p, idx);
                let scale = (v / nom).max(1e-6);
                (format!("true_plant.scale.{n}"), Value::Float(scale))
            })
            .collect()
    }
}

/// Where the Monte Carlo plants come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Draws {
    /// The scenario as it is (one draw).
    Nominal,
    /// The base sweep's `[[random]]` axes.
    Random,
    /// An identification's covariance.
    Identified(IdentifiedDraws),
}

/// A tuning request.
#[derive(Debug, Clone)]
pub struct TuneConfig {
    /// The base: a sweep whose scenario, `set`, seed and `[[random]]` axes apply.
    pub sweep: Sweep,
    /// The controller tuned.
    pub controller: String,
    /// The coordinates.
    pub params: Vec<ParamRange>,
    /// The objective.
    pub objective: Objective,
    /// CMA-ES seed.
    pub seed: u64,
    /// Generations.
    pub generations: usize,
    /// Population (default `4 + ⌊3 ln n⌋`).
    pub population: Option<usize>,
    /// Training draws N.
    pub draws: u64,
    /// Held-out draws H.
    pub holdout: u64,
    /// Mean or worst over the draws.
    pub robust: Robust,
    /// The source of the draws.
    pub source: Draws,
}

/// The base sweep of a scenario without random axes: `scenario`, `--set`, one controller.
pub fn base_sweep(
    scenario: &str,
    sets: &[String],
    controller: &str,
    seed: u64,
) -> Result<Sweep, TuneError> {
    let mut t = toml::Table::new();
    t.insert("scenario".into(), Value::String(scenario.into()));
    t.insert(
        "set".into(),
        Value::Array(sets.iter().map(|s| Value::String(s.clone())).collect()),
    );
    t.insert(
        "controllers".into(),
        Value::Array(vec![Value::String(controller.into())]),
    );
    t.insert("seed".into(), Value::Integer(seed as i64));
    let text = toml::to_string(&t).map_err(|e| bad("set", e.to_string()))?;
    Ok(Sweep::from_toml(&text, "tune", Path::new("."))?)
}

/// The result of one candidate on one draw.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawResult {
    /// The objective.
    pub objective: Real,
    /// Whether it is feasible (complete, and no violation for a constrained controller).
    pub feasible: bool,
    /// Samples with ‖z1‖ ≥ c.
    pub violations: u64,
    /// Whether the run completed.
    pub complete: bool,
    /// `theta.rms`.
    pub theta_rms: Real,
    /// `psi.rms`.
    pub psi_rms: Real,
    /// Applied-voltage energy, both channels (V²·s).
    pub energy: Real,
    /// The error message of a rejected run.
    pub error: Option<String>,
}

/// One candidate's evaluation over the draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Generation (0: the starting gains).
    pub generation: usize,
    /// Index within the generation.
    pub index: usize,
    /// The gains (one per coordinate).
    pub values: Vec<Real>,
    /// Mean or worst objective over the draws (the ranked score, before the bound penalty).
    pub score: Real,
    /// Whether every draw is feasible.
    pub feasible: bool,
    /// Total violations over the draws.
    pub violations: u64,
    /// Mean objective.
    pub mean: Real,
    /// Worst objective.
    pub worst: Real,
    /// Mean `theta.rms`.
    pub theta_rms: Real,
    /// Mean `psi.rms`.
    pub psi_rms: Real,
    /// Mean applied-voltage energy.
    pub energy: Real,
}

/// Summary of one gain set on the held-out draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Holdout {
    /// The gains.
    pub values: Vec<Real>,
    /// Per draw.
    pub draws: Vec<DrawResult>,
    /// Mean objective.
    pub mean: Real,
    /// Worst objective.
    pub worst: Real,
    /// Draws with a violation or an incomplete run.
    pub infeasible: usize,
    /// Largest violation count.
    pub max_violations: u64,
}

/// What [`tune`] returns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneResult {
    /// The coordinates.
    pub params: Vec<ParamRange>,
    /// Every evaluation, in order.
    pub evaluations: Vec<Evaluation>,
    /// The best evaluation (feasible first).
    pub best: Evaluation,
    /// The starting gains' evaluation.
    pub start: Evaluation,
    /// Best score so far after each generation (0 = start).
    pub convergence: Vec<Real>,
    /// The starting gains on the held-out draws.
    pub holdout_start: Holdout,
    /// The tuned gains on the held-out draws.
    pub holdout_best: Holdout,
    /// The `--set` overrides of the tuned gains.
    pub overrides: Vec<String>,
}

/// Ranking key: feasible before infeasible; among feasible by score, among infeasible by
/// violations (incomplete runs last), then score.
fn rank_key(e: &Evaluation, penalty: Real) -> (u8, Real, Real) {
    if e.feasible {
        (0, e.score * penalty, 0.0)
    } else {
        (1, e.violations as Real, e.score * penalty)
    }
}

fn better(a: &Evaluation, b: &Evaluation) -> bool {
    let (ka, kb) = (rank_key(a, 1.0), rank_key(b, 1.0));
    ka.0.cmp(&kb.0)
        .then(ka.1.total_cmp(&kb.1))
        .then(ka.2.total_cmp(&kb.2))
        .is_lt()
}

/// The tuner: the request plus what every evaluation shares.
struct Tuner<'a> {
    cfg: &'a TuneConfig,
    base_fields: Vec<Value>,
    constrained: bool,
    nominal: Scenario,
}

impl Tuner<'_> {
    /// The `(key, value)` overrides of gains `values`.
    fn gain_values(&self, values: &[Real]) -> Vec<(String, Value)> {
        let mut fields: Vec<(String, Value)> = Vec::new();
        for (k, p) in self.cfg.params.iter().enumerate() {
            let key = format!("controller.{}.{}", self.cfg.controller, p.field);
            let pos = fields.iter().position(|(f, _)| *f == key);
            let cur = match pos {
                Some(i) => fields[i].1.clone(),
                None => self.base_fields[k].clone(),
            };
            let v = values[k];
            let new = match (cur, p.index) {
                (Value::Array(mut a), Some(i)) => {
                    if i < a.len() {
                        a[i] = Value::Float(v);
                    }
                    Value::Array(a)
                }
                (Value::Array(a), None) => {
                    Value::Array(a.iter().map(|_| Value::Float(v)).collect())
                }
                _ => Value::Float(v),
            };
            match pos {
                Some(i) => fields[i].1 = new,
                None => fields.push((key, new)),
            }
        }
        fields
    }

    fn draw_values(&self, draw: u64) -> Vec<(String, Value)> {
        match &self.cfg.source {
            Draws::Nominal => Vec::new(),
            Draws::Random => self.cfg.sweep.draw_values(draw),
            Draws::Identified(d) => d.values(self.cfg.sweep.seed, draw, &self.nominal),
        }
    }

    fn run_one(&self, values: &[Real], draw: u64) -> DrawResult {
        let mut spec_values = self.draw_values(draw);
        spec_values.extend(self.gain_values(values));
        let spec = RunSpec {
            run_id: draw,
            point: 0,
            draw,
            controller: self.cfg.controller.clone(),
            values: spec_values,
        };
        let failed = |e: String| DrawResult {
            objective: Real::INFINITY,
            feasible: false,
            violations: u64::MAX / 1024,
            complete: false,
            theta_rms: Real::NAN,
            psi_rms: Real::NAN,
            energy: Real::NAN,
            error: Some(e),
        };
        let s = match self
            .cfg
            .sweep
            .scenario_for(&spec)
            .and_then(|s| s.validate().map(|_| s))
        {
            Ok(s) => s,
            Err(e) => return failed(e.to_string()),
        };
        match run::run(&s, &s.controllers[0], None) {
            Ok(r) => {
                let m = &r.summary.metrics;
                let violations = if self.constrained { m.violations } else { 0 };
                let complete = r.summary.complete;
                DrawResult {
                    objective: self.cfg.objective.of(&r.summary),
                    feasible: complete && violations == 0,
                    violations: if complete {
                        violations
                    } else {
                        violations + u64::MAX / 2048
                    },
                    complete,
                    theta_rms: m.theta.rms,
                    psi_rms: m.psi.rms,
                    energy: m.theta.control_energy + m.psi.control_energy,
                    error: None,
                }
            }
            Err(e) => failed(e.to_string()),
        }
    }

    fn summarize(
        &self,
        generation: usize,
        index: usize,
        values: &[Real],
        rs: &[DrawResult],
    ) -> Evaluation {
        let n = rs.len().max(1) as Real;
        let (mean, worst) = mean_and_worst(rs);
        let avg = |f: fn(&DrawResult) -> Real| rs.iter().map(f).sum::<Real>() / n;
        Evaluation {
            generation,
            index,
            values: values.to_vec(),
            score: match self.cfg.robust {
                Robust::Mean => mean,
                Robust::Worst => worst,
            },
            feasible: rs.iter().all(|r| r.feasible),
            violations: rs
                .iter()
                .map(|r| r.violations)
                .fold(0u64, u64::saturating_add),
            mean,
            worst,
            theta_rms: avg(|r| r.theta_rms),
            psi_rms: avg(|r| r.psi_rms),
            energy: avg(|r| r.energy),
        }
    }

    fn holdout(&self, values: &[Real], progress: Option<&(dyn Fn() + Sync)>) -> Holdout {
        let n = self.cfg.draws;
        let draws: Vec<DrawResult> = (0..self.cfg.holdout)
            .into_par_iter()
            .map(|h| {
                let r = self.run_one(values, n + h);
                if let Some(p) = progress {
                    p();
                }
                r
            })
            .collect();
        let (mean, worst) = mean_and_worst(&draws);
        Holdout {
            values: values.to_vec(),
            mean,
            worst,
            infeasible: draws.iter().filter(|r| !r.feasible).count(),
            max_violations: draws.iter().map(|r| r.violations).max().unwrap_or(0),
            draws,
        }
    }
}

/// The mean and the worst (largest) objective of the draws `rs` (the mean of none is 0).
fn mean_and_worst(rs: &[DrawResult]) -> (Real, Real) {
    let n = rs.len().max(1) as Real;
    let mean = rs.iter().map(|r| r.objective).sum::<Real>() / n;
    let worst = rs
        .iter()
        .map(|r| r.objective)
        .fold(Real::NEG_INFINITY, Real::max);
    (mean, worst)
}

impl TuneConfig {
    /// Total simulations [`tune`] runs.
    pub fn total_runs(&self) -> u64 {
        let lambda = self
            .population
            .unwrap_or(4 + (3.0 * (self.params.len().max(1) as Real).ln()).floor() as usize)
            .max(2);
        (1 + self.generations as u64 * lambda as u64) * self.draws + 2 * self.holdout
    }
}

/// Refuses a request without coordinates or without (held-out) draws.
fn check_request(cfg: &TuneConfig) -> Result<(), TuneError> {
    if cfg.params.is_empty() {
        return Err(bad(
            "param",
            "at least one --param KEY=LO..HI is needed".into(),
        ));
    }
    if cfg.draws == 0 || cfg.holdout == 0 {
        return Err(bad(
            "draws",
            "the numbers of draws and held-out draws must be >= 1".into(),
        ));
    }
    Ok(())
}

/// The controller's current value of the field of each coordinate, and the coordinate's
/// start: the field's value (its component `index`, or its first for a whole vector)
/// clamped to the range.
fn gains_start(
    cfg: &TuneConfig,
    entry: &ControllerEntry,
) -> Result<(Vec<Value>, Vec<Real>), TuneError> {
    let table = entry.to_toml();
    let mut base_fields = Vec::new();
    let mut start = Vec::new();
    for p in &cfg.params {
        let field = p.field.split('.').try_fold(&table, |t, k| t.get(k));
        let v = field.cloned().ok_or_else(|| {
            let valid: Vec<String> = table
                .as_table()
                .map(|t| {
                    t.iter()
                        .filter(|(k, _)| *k != "kind" && *k != "name")
                        .flat_map(|(k, v)| match (k.as_str(), v) {
                            ("params", Value::Table(p)) => {
                                p.keys().map(|q| format!("params.{q}")).collect()
                            }
                            _ => vec![k.clone()],
                        })
                        .collect()
                })
                .unwrap_or_default();
            bad(
                "param",
                format!(
                    "controller `{}` ({}) has no field `{}`; its fields: {}",
                    cfg.controller,
                    entry.kind_name(),
                    p.field,
                    valid.join(", ")
                ),
            )
        })?;
        let x = start_value(p, &v)?;
        base_fields.push(v);
        start.push(x.clamp(p.lo, p.hi));
    }
    Ok((base_fields, start))
}

/// The number coordinate `p` starts from in the controller's field value `v`.
fn start_value(p: &ParamRange, v: &Value) -> Result<Real, TuneError> {
    let num = |v: &Value| v.as_float().or_else(|| v.as_integer().map(|i| i as Real));
    let x = match (v, p.index) {
        (Value::Array(a), Some(i)) => a.get(i).and_then(num).ok_or_else(|| {
            bad(
                "param",
                format!("`{}`: {} has {} components", p.label, p.field, a.len()),
            )
        })?,
        (Value::Array(a), None) => a.first().and_then(num).unwrap_or(p.lo),
        (other, None) => num(other).ok_or_else(|| {
            bad(
                "param",
                format!("`{}` is not a number ({})", p.field, toml_inline(other)),
            )
        })?,
        (_, Some(_)) => {
            return Err(bad(
                "param",
                format!("`{}` is a scalar: drop the index", p.field),
            ));
        }
    };
    Ok(x)
}

impl Tuner<'_> {
    /// Evaluates the candidates `cands` of generation `generation` on the training draws
    /// (every candidate on every draw, in parallel).
    fn eval_all(
        &self,
        generation: usize,
        cands: &[Vec<Real>],
        progress: Option<&(dyn Fn() + Sync)>,
    ) -> Vec<Evaluation> {
        let draws = self.cfg.draws;
        let jobs: Vec<(usize, u64)> = (0..cands.len())
            .flat_map(|c| (0..draws).map(move |d| (c, d)))
            .collect();
        let results: Vec<DrawResult> = jobs
            .par_iter()
            .map(|&(c, d)| {
                let r = self.run_one(&cands[c], d);
                if let Some(p) = progress {
                    p();
                }
                r
            })
            .collect();
        (0..cands.len())
            .map(|c| {
                let rs = &results[c * draws as usize..(c + 1) * draws as usize];
                self.summarize(generation, c, &cands[c], rs)
            })
            .collect()
    }
}

/// The gains of the CMA-ES samples `xs` (coordinates in `[0, 1]` mapped onto the ranges).
fn candidates(cfg: &TuneConfig, xs: &[DVector<Real>]) -> Vec<Vec<Real>> {
    xs.iter()
        .map(|x| {
            cfg.params
                .iter()
                .enumerate()
                .map(|(i, p)| p.value(x[i]))
                .collect()
        })
        .collect()
}

/// The samples `xs` best first by [`rank_key`], each score multiplied by the penalty
/// `1 + Σ (x − clamp(x, 0, 1))²` of a sample outside the unit box.
fn ranking(xs: &[DVector<Real>], evals: &[Evaluation]) -> Vec<usize> {
    let penalty: Vec<Real> = xs
        .iter()
        .map(|x| {
            1.0 + x
                .iter()
                .map(|v| (v - v.clamp(0.0, 1.0)).powi(2))
                .sum::<Real>()
        })
        .collect();
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| {
        let (ka, kb) = (
            rank_key(&evals[a], penalty[a]),
            rank_key(&evals[b], penalty[b]),
        );
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
    });
    order
}

/// Runs the tuning of the module docs; `progress` is called after every simulation.
pub fn tune(
    cfg: &TuneConfig,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<TuneResult, TuneError> {
    check_request(cfg)?;
    cfg.sweep.check()?;
    let spec0 = RunSpec {
        run_id: 0,
        point: 0,
        draw: 0,
        controller: cfg.controller.clone(),
        values: Vec::new(),
    };
    let nominal = cfg.sweep.scenario_for(&spec0)?;
    let entry = nominal
        .controllers
        .first()
        .ok_or_else(|| bad("controller", format!("no controller `{}`", cfg.controller)))?;
    let (base_fields, start) = gains_start(cfg, entry)?;
    let tuner = Tuner {
        cfg,
        base_fields,
        constrained: entry.is_constrained(),
        nominal: nominal.clone(),
    };
    let start_eval = tuner
        .eval_all(0, std::slice::from_ref(&start), progress)
        .remove(0);
    let mut evaluations = vec![start_eval.clone()];
    let mut best = start_eval.clone();
    let mut convergence = vec![best.score];
    let x0: Vec<Real> = cfg
        .params
        .iter()
        .zip(&start)
        .map(|(p, v)| p.coord(*v))
        .collect();
    let mut es = cmaes::CmaEs::new(&x0, 0.3, cfg.seed, cfg.population);
    for generation in 1..=cfg.generations {
        let xs = es.ask();
        let evals = tuner.eval_all(generation, &candidates(cfg, &xs), progress);
        es.tell(&xs, &ranking(&xs, &evals));
        for e in &evals {
            if better(e, &best) {
                best = e.clone();
            }
        }
        convergence.push(best.score);
        evaluations.extend(evals);
    }
    let holdout_start = tuner.holdout(&start, progress);
    let holdout_best = tuner.holdout(&best.values, progress);
    let overrides = tuner
        .gain_values(&best.values)
        .iter()
        .map(|(k, v)| format!("{k}={}", toml_inline(v)))
        .collect();
    Ok(TuneResult {
        params: cfg.params.clone(),
        evaluations,
        best,
        start: start_eval,
        convergence,
        holdout_start,
        holdout_best,
        overrides,
    })
}

impl TuneResult {
    /// `best.toml`: the tuned gains as an overlay (a `set` table of `--set` paths, as a
    /// `[[case]]` holds) and, in a comment, the equivalent command-line flags.
    pub fn overlay_toml(&self, scenario: &str, controller: &str) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "# Tuned by `helictl tune` for controller `{controller}` of {scenario}.\n# helictl run {scenario} --controller {controller} {}\n",
            self.set_line()
        ));
        s.push_str("[set]\n");
        for o in &self.overrides {
            if let Some((k, v)) = o.split_once('=') {
                s.push_str(&format!("\"{k}\" = {v}\n"));
            }
        }
        s
    }

    /// The `--set KEY=VALUE` flags of the tuned gains.
    pub fn set_line(&self) -> String {
        self.overrides
            .iter()
            .map(|o| format!("--set '{o}'"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh empty directory under the system's temp dir (removed on drop).
    struct TempDir(std::path::PathBuf);

    impl TempDir {
        fn new() -> TempDir {
            static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
            let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let p =
                std::env::temp_dir().join(format!("helictl-tune-test-{}-{n}", std::process::id()));
            let _ = std::fs::remove_dir_all(&p);
            std::fs::create_dir_all(&p).unwrap();
            TempDir(p)
        }

        fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Writes an `identify.json` into a fresh directory.
    fn write(json: &str) -> TempDir {
        let d = TempDir::new();
        std::fs::write(d.path().join("identify.json"), json).unwrap();
        d
    }

    fn json(cov: &str) -> String {
        format!(
            r#"{{"free": ["J_f", "D_f", "K_pp"],
                "estimates": [{{"name": "J_f", "value": 0.04}}, {{"name": "D_f", "value": 0.7}},
                              {{"name": "K_pp", "value": 0.2}}, {{"name": "J_d", "value": 0.04}}],
                "covariance": {cov}}}"#
        )
    }

    #[test]
    fn draws_have_the_identified_mean_and_covariance() {
        // strongly correlated, scales a decade apart, as identify's are
        let sigma = [4e-4, 3e-3, 1e-3];
        let rho = [[1.0, 0.8, -0.5], [0.8, 1.0, -0.3], [-0.5, -0.3, 1.0]];
        let cov: Vec<Vec<Real>> = (0..3)
            .map(|i| (0..3).map(|j| rho[i][j] * sigma[i] * sigma[j]).collect())
            .collect();
        let d = write(&json(&serde_json::to_string(&cov).unwrap()));
        let draws = IdentifiedDraws::load(d.path()).unwrap();
        assert_eq!(draws.names, ["J_f", "D_f", "K_pp"]);
        let n = 4000;
        let xs: Vec<Vec<Real>> = (0..n).map(|k| draws.sample(7, k)).collect();
        // deterministic: the same (seed, draw) is the same plant
        assert_eq!(draws.sample(7, 3), xs[3]);
        assert_ne!(draws.sample(8, 3), xs[3]);
        let mean: Vec<Real> = (0..3)
            .map(|i| xs.iter().map(|x| x[i]).sum::<Real>() / n as Real)
            .collect();
        for (i, m) in mean.iter().enumerate() {
            // the sample mean of n draws has standard error σ/√n; 4 of them: a false alarm
            // once in 16 000 runs
            let se = sigma[i] / (n as Real).sqrt();
            assert!((m - draws.mean[i]).abs() < 4.0 * se, "{i}: {m}");
        }
        for i in 0..3 {
            for j in 0..3 {
                let c = xs
                    .iter()
                    .map(|x| (x[i] - mean[i]) * (x[j] - mean[j]))
                    .sum::<Real>()
                    / (n - 1) as Real;
                // a sample covariance of n Gaussian draws has standard error
                // √((Σii Σjj + Σij²)/n) ≤ √(2/n) σi σj = 0.022 σi σj; 4 of them
                let scale = sigma[i] * sigma[j];
                let se = ((1.0 + rho[i][j] * rho[i][j]) / n as Real).sqrt() * scale;
                assert!(
                    (c - cov[i][j]).abs() < 4.0 * se,
                    "{i},{j}: {c} vs {}",
                    cov[i][j]
                );
            }
        }
    }

    fn load_err(json: Option<&str>) -> String {
        let d = match json {
            Some(j) => write(j),
            None => TempDir::new(),
        };
        IdentifiedDraws::load(d.path()).unwrap_err().to_string()
    }

    #[test]
    fn bad_identify_json_is_an_error_naming_the_file_and_the_field() {
        let e = load_err(None);
        assert!(
            e.contains("identify.json") && e.contains("cannot read"),
            "{e}"
        );
        let e = load_err(Some("{ not json"));
        assert!(e.contains("identify.json is not valid JSON"), "{e}");
        let e = load_err(Some(r#"{"estimates": [], "covariance": []}"#));
        assert!(e.contains("field `free`"), "{e}");
        let e = load_err(Some(&json("[[1e-8, 0], [0, 1e-8]]")));
        assert!(
            e.contains("field `covariance`") && e.contains("3 x 3"),
            "{e}"
        );
        let e = load_err(Some(&json("[[1e-8, 0, 0], [0, 1e-8, 0], [0, 0, \"x\"]]")));
        assert!(e.contains("field `covariance[2][2]`"), "{e}");
        // rank 2: not positive definite
        let e = load_err(Some(&json(
            "[[1e-8, 1e-8, 0], [1e-8, 1e-8, 0], [0, 0, 1e-8]]",
        )));
        assert!(
            e.contains("field `covariance`") && e.contains("not positive definite"),
            "{e}"
        );
        let e = load_err(Some(&json("[[1e-8, 0, 0], [0, -1e-8, 0], [0, 0, 1e-8]]")));
        assert!(e.contains("not positive definite"), "{e}");
        let e = load_err(Some(&json("[[1e-8, 5e-9, 0], [0, 1e-8, 0], [0, 0, 1e-8]]")));
        assert!(e.contains("not symmetric"), "{e}");
        let e = load_err(Some(
            r#"{"free": ["J_f", "mass"], "estimates": [], "covariance": []}"#,
        ));
        assert!(
            e.contains("field `free[1]`") && e.contains("\"mass\""),
            "{e}"
        );
        let e = load_err(Some(
            r#"{"free": ["J_f"], "estimates": [{"name": "D_f", "value": 1}], "covariance": [[1]]}"#,
        ));
        assert!(e.contains("field `estimates`") && e.contains("J_f"), "{e}");
    }
}
