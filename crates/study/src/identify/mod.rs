//! Grey-box identification of the plant of Eq. 1–7 from a record of measured angles and
//! applied voltages (`helictl identify`).
//!
//! With the mass `m` and the arm `l` known (weighed and measured) the two equations of
//! motion are linear in the other parameters:
//!
//! ```text
//! pitch (Eq. 1):  J_f θ̈ + D_f θ̇ − K_pp V_f − K_py V_d = −m g l cos θ − m l² (θ̈ + ψ̇² sin θ cos θ)
//! yaw   (Eq. 2):  J_d ψ̈ + D_d ψ̇ − K_yp V_f − K_yy V_d = −m l² d/dt(cos²θ ψ̇)
//! ```
//!
//! (the yaw form is Eq. 2 with `m l² cos²θ ψ̈ − 2 m l² ψ̇ θ̇ sin θ cos θ = m l² d/dt(cos²θ ψ̇)`).
//!
//! 1. **Equation error.** Both sides are filtered by the state-variable filter
//!    `λ³/(s + λ)³` ([`svf`]: angles interpolated linearly inside the filter, voltages held),
//!    which gives θ̈, θ̇ without differentiating the data; the products (`cos θ`,
//!    `ψ̇² sin θ cos θ`, `cos²θ ψ̇`) are formed before filtering, with ψ̇ from a centred
//!    local-line slope. A least-squares fit per axis ([`lm::linear_least_squares`], columns
//!    scaled by the prior's values) gives the start.
//! 2. **Output error.** Levenberg–Marquardt ([`lm::levenberg_marquardt`]) on the simulated
//!    response, in two forms:
//!
//!    a. *Open-loop segments* (the default, and always the start of b): the record is cut
//!    into segments of [`IdentifyConfig::segment`] seconds, each simulated from its own
//!    initial state (estimated along with the parameters) with the recorded voltages held
//!    over each sample, by the simulator's RK4 and the true-plant model
//!    (`uncertainty::TruePlant`, the code every run integrates). The residuals are the
//!    simulated minus the measured angles, each axis weighted by the inverse of its residual
//!    RMS. Segments because a 40 s open-loop simulation of the yaw axis, which has no
//!    restoring torque, drifts away from the record on any parameter error.
//!
//!    b. *Closed loop* ([`IdentifyConfig::closed_loop`], with the record's scenario given to
//!    [`identify_with`] and a controller that is not open loop): every residual evaluation
//!    re-simulates the whole record with the scenario's controller, reference, excitation,
//!    sensor model (its noise off) and quantizer, the candidate plant as the true plant
//!    (module `cl`). Its inputs are the reference and the dither, which the measurement
//!    noise does not reach; but the re-simulation is not differentiable (an encoder count
//!    or a quantizer level that switches one sample earlier moves the trajectory), so its
//!    Jacobian is a central difference of step [`IdentifyConfig::closed_loop_step`] over a
//!    cost that is rough on the scale of one count. Measured on the synthetic records it
//!    is less accurate than a (docs/identify.md), hence not the default.
//!
//!    c. *Bias-corrected segments* (the default when [`identify_with`] is given the record's
//!    scenario, its controller closes the loop and its sensor is an encoder): the segments
//!    are driven by recorded voltages that carry the encoder's error (the controller turns
//!    every count into a voltage at the same sample), which biases them (J_f about
//!    +0.5 %). Module `bias` measures that bias by re-simulating the record's closed loop
//!    [`IdentifyConfig::bias_replicates`] times with the segments' estimate and
//!    re-identifying each replicate, and subtracts it; the covariance grows by `1 + 1/R`.
//!
//!    The closed-loop re-simulation ([`resimulate`]) judges the fit either way.
//! 3. **Uncertainty.** `s² (JᵀJ)⁻¹` over all estimated quantities (so the segments' initial
//!    states are accounted for), its parameter block multiplied by the residuals' correlation
//!    factor `1 + 2 Σ_k ρ_k` (encoder quantization makes consecutive residuals correlated, and
//!    `s²(JᵀJ)⁻¹` alone assumes them independent), standard errors, correlations, and the
//!    condition number of the parameters' information matrix.
//!
//! **Identifiability.** The pitch equation is anchored by the known gravity torque `m g l`.
//! The yaw equation is homogeneous in its unknowns except for the `m l²` term: when
//! `m l² ≪ J_d` (the `paper` preset, `l = 0.0025 m`: `m l²/J_d = 2.8e-4`) only the ratios
//! `D_d/(J_d + m l²)`, `K_yp/(J_d + m l²)`, `K_yy/(J_d + m l²)` are determined. The yaw axis
//! is declared not identifiable when `m l²/J_d` (prior) is below
//! [`IdentifyConfig::min_anchor`] or the relative standard error of `J_d` exceeds
//! [`IdentifyConfig::max_rel_std_error`]; `J_d` is then held at the prior, the other yaw
//! values are reported as ratios, and the absolute values are marked as fixed by that choice.

mod bias;
mod cl;
pub mod lm;
mod oe;
pub mod record;
pub mod svf;
#[cfg(test)]
mod tests;

use helictl_core::Real;
use helictl_core::plant::{PlantParams, PlantPreset, PlantScale};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use helictl_scenario::{ControllerEntry, Scenario, ScenarioError};
use helictl_sim::run::{self, RunResult};

pub use record::{Columns, MIN_DURATION, Record};

/// The estimated parameters, pitch then yaw, as named in scenario files.
pub const PARAM_NAMES: [&str; 8] = ["J_f", "D_f", "K_pp", "K_py", "J_d", "D_d", "K_yp", "K_yy"];

/// Everything that can make an identification fail (all of them the user's input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        message: String,
    },
    /// The CSV is malformed.
    #[error("CSV error: {message}")]
    Csv {
        /// The parser's message.
        message: String,
    },
    /// A column is not in the header.
    #[error(
        "the record has no column `{column}` (columns: {available}); name it with --columns ROLE=NAME"
    )]
    MissingColumn {
        /// The missing column.
        column: String,
        /// The header's columns.
        available: String,
    },
    /// A cell that is not a number.
    #[error("line {line}, column `{column}`: `{value}` is not a number")]
    BadNumber {
        /// 1-based line.
        line: u64,
        /// The column.
        column: String,
        /// The text.
        value: String,
    },
    /// A NaN or infinite value.
    #[error("non-finite value {value} in column `{column}` at t = {t} s (row {row})")]
    NonFinite {
        /// The column.
        column: String,
        /// 0-based data row.
        row: usize,
        /// Its time.
        t: Real,
        /// The value.
        value: Real,
    },
    /// Missing, repeated or irregular samples.
    #[error(
        "non-uniform sampling after t = {t} s: step {step} s, expected {expected} s (a missing, repeated or irregular sample; resample the record uniformly)"
    )]
    NonUniform {
        /// Time of the sample before the bad step.
        t: Real,
        /// The step found.
        step: Real,
        /// The record's step `t[1] − t[0]`.
        expected: Real,
    },
    /// Too short to identify anything.
    #[error(
        "the record is too short: {duration} s ({samples} samples); at least {min_duration} s are needed"
    )]
    TooShort {
        /// Its duration.
        duration: Real,
        /// Its samples.
        samples: usize,
        /// The minimum.
        min_duration: Real,
    },
    /// The input does not excite the plant.
    #[error("the record does not excite the plant: {reason}")]
    NotExciting {
        /// What is missing.
        reason: String,
    },
    /// A bad option value.
    #[error("--{option}: {message}")]
    BadOption {
        /// The option.
        option: String,
        /// What is wrong and what is valid.
        message: String,
    },
    /// The fit failed numerically.
    #[error("the fit failed: {message}")]
    Fit {
        /// What failed.
        message: String,
    },
    /// The scenario of a closed-loop re-simulation is rejected.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
}

/// Settings of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyConfig {
    /// The prior: the scale of each parameter, and `J_d` when the yaw axis is not
    /// identifiable (and `g`).
    pub prior: PlantParams,
    /// The preset the prior came from (written into `plant.toml`).
    pub preset: PlantPreset,
    /// Known mass `m` (kg).
    pub m: Real,
    /// Known arm `l` (m).
    pub l: Real,
    /// Bandwidth λ of the state-variable filter (rad/s).
    pub lambda: Real,
    /// Output-error segment length (s).
    pub segment: Real,
    /// Most residual rows per axis in the output-error fit (the record is decimated to it).
    pub max_rows: usize,
    /// RK4 steps per sample period in the output-error simulation.
    pub substeps: u32,
    /// Most Levenberg–Marquardt iterations per pass.
    pub max_iterations: usize,
    /// Refine by re-simulating the record's closed loop (step 2b of the module docs) when
    /// [`identify_with`] is given a scenario whose controller closes the loop. Off by
    /// default: on encoder-quantized records that refinement is measured to be less
    /// accurate than the open-loop segments (docs/identify.md, "Closed-loop refinement").
    pub closed_loop: bool,
    /// Closed-loop re-simulations of the segments' bias correction (step 2c of the module
    /// docs; 0: no correction).
    pub bias_replicates: usize,
    /// Step of the closed-loop refinement's central-difference Jacobian, in parameters
    /// scaled by the prior (0.005: 0.5 % of each prior value).
    pub closed_loop_step: Real,
    /// Smallest `m l² (max cos²θ − min cos²θ)/J_d` for which the yaw axis counts as
    /// anchored.
    pub min_anchor: Real,
    /// Largest relative standard error of `J_d` for which the yaw axis counts as
    /// identifiable.
    pub max_rel_std_error: Real,
}

impl IdentifyConfig {
    /// The defaults around a prior preset (its `m` and `l` as the known values).
    pub fn new(preset: PlantPreset) -> Self {
        let prior = preset.params();
        IdentifyConfig {
            prior,
            preset,
            m: prior.m,
            l: prior.l,
            lambda: 25.0,
            segment: 2.0,
            max_rows: 10_000,
            substeps: 2,
            max_iterations: 40,
            closed_loop: false,
            bias_replicates: 4,
            closed_loop_step: 5e-3,
            min_anchor: 1e-2,
            max_rel_std_error: 0.1,
        }
    }

    /// Checks the settings; errors name the option.
    pub fn validate(&self) -> Result<(), IdentifyError> {
        let bad = |option: &str, message: String| IdentifyError::BadOption {
            option: option.into(),
            message,
        };
        for (name, v) in [("known m", self.m), ("known l", self.l)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(
                    "known",
                    format!("{name} = {v}: must be finite and >= 0"),
                ));
            }
        }
        if self.m <= 0.0 {
            return Err(bad("known", format!("m = {}: must be > 0", self.m)));
        }
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return Err(bad(
                "lambda",
                format!("{}: must be finite and > 0 (rad/s)", self.lambda),
            ));
        }
        if !(self.closed_loop_step.is_finite()
            && self.closed_loop_step > 0.0
            && self.closed_loop_step < 0.5)
        {
            return Err(bad(
                "closed-loop-step",
                format!(
                    "{}: must be finite, > 0 and < 0.5 (a fraction of each prior value)",
                    self.closed_loop_step
                ),
            ));
        }
        if !(self.segment.is_finite() && self.segment > 0.0) {
            return Err(bad(
                "segment",
                format!("{}: must be finite and > 0 (s)", self.segment),
            ));
        }
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            let v = get(&self.prior, i);
            if !(v.is_finite() && v != 0.0) {
                return Err(bad(
                    "prior",
                    format!(
                        "{name} = {v}: a prior must be finite and non-zero (it sets the parameter's scale)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

pub(crate) fn get(p: &PlantParams, i: usize) -> Real {
    [p.j_f, p.d_f, p.k_pp, p.k_py, p.j_d, p.d_d, p.k_yp, p.k_yy][i]
}

pub(crate) fn set(p: &mut PlantParams, i: usize, v: Real) {
    let slot = match i {
        0 => &mut p.j_f,
        1 => &mut p.d_f,
        2 => &mut p.k_pp,
        3 => &mut p.k_py,
        4 => &mut p.j_d,
        5 => &mut p.d_d,
        6 => &mut p.k_yp,
        _ => &mut p.k_yy,
    };
    *slot = v;
}

/// One parameter's estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamEstimate {
    /// Its name (`J_f`, …).
    pub name: String,
    /// The output-error estimate (the prior's value when fixed).
    pub value: Real,
    /// Its standard error (0 when fixed).
    pub std_error: Real,
    /// `std_error / |value|`.
    pub rel_std_error: Real,
    /// The equation-error (start) estimate (for `J_d` the prior, which that stage holds).
    pub equation_error: Real,
    /// The open-loop segments' estimate before any bias correction (the start of the
    /// closed-loop refinement; `value` itself when the refinement is the plain segments').
    pub open_loop_segments: Real,
    /// The closed-loop bias of the segments, estimated by re-simulation and subtracted
    /// (`open_loop_segments − value`; 0 without the correction).
    pub bias_correction: Real,
    /// The prior's value.
    pub prior: Real,
    /// Whether it was held at the prior (not identifiable from the record).
    pub fixed: bool,
}

/// An identifiable ratio of the yaw axis when its absolute scale is not.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RatioEstimate {
    /// `D_d/(J_d + m l²)`, ….
    pub name: String,
    /// Its value (1/s for the damping, rad/(s²·V) for the thrust ratios).
    pub value: Real,
    /// Its standard error.
    pub std_error: Real,
}

/// How well the simulated angles follow the measured ones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fit {
    /// `‖y − ŷ‖ / ‖y − ȳ‖` per axis `[θ, ψ]` (0: perfect).
    pub nrmse: [Real; 2],
    /// RMS of `y − ŷ` per axis (rad).
    pub rms: [Real; 2],
    /// Samples compared.
    pub samples: usize,
}

impl Fit {
    /// The fit of `sim` to `meas` per axis over the samples where `sim` is finite.
    pub fn of(meas: [&[Real]; 2], sim: [&[Real]; 2]) -> Fit {
        let mut nrmse = [0.0; 2];
        let mut rms = [0.0; 2];
        let mut samples = 0;
        for a in 0..2 {
            let pairs: Vec<(Real, Real)> = meas[a]
                .iter()
                .zip(sim[a])
                .filter(|(_, s)| s.is_finite())
                .map(|(m, s)| (*m, *s))
                .collect();
            let n = pairs.len().max(1) as Real;
            let mean = pairs.iter().map(|p| p.0).sum::<Real>() / n;
            let se: Real = pairs.iter().map(|(m, s)| (m - s) * (m - s)).sum();
            let sv: Real = pairs.iter().map(|(m, _)| (m - mean) * (m - mean)).sum();
            nrmse[a] = if sv > 0.0 {
                (se / sv).sqrt()
            } else {
                Real::INFINITY
            };
            rms[a] = (se / n).sqrt();
            samples = pairs.len();
        }
        Fit {
            nrmse,
            rms,
            samples,
        }
    }
}

/// What is and is not identifiable from the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identifiability {
    /// Whether `J_d` (and with it the yaw axis' absolute values) is identifiable.
    pub yaw_identifiable: bool,
    /// `m l² (max cos²θ − min cos²θ) / J_d` (prior) over the record: the weight of the
    /// known, θ-dependent part of the yaw inertia, which alone fixes the yaw axis' scale.
    pub yaw_anchor: Real,
    /// The relative standard error of `J_d` when it was estimated.
    pub j_d_rel_std_error: Option<Real>,
    /// A sentence saying why.
    pub message: String,
}

/// Which output-error fit gave the estimates (`identify.json`, `refinement`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Refinement {
    /// The record's closed loop re-simulated with its scenario's controller, reference and
    /// excitation (step 2b of the module docs).
    ClosedLoop,
    /// Open-loop segments driven by the recorded voltages (step 2a).
    OpenLoopSegments,
    /// The segments with their closed-loop bias, estimated by re-simulating the record's
    /// closed loop, subtracted (step 2c).
    OpenLoopSegmentsBiasCorrected,
}

/// The result of [`identify`] (`identify.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identification {
    /// The identified plant (known `m`, `l`, the prior's `g`; `J_d` the prior's when the yaw
    /// axis is not identifiable).
    pub params: PlantParams,
    /// The preset of the prior.
    pub prior_preset: String,
    /// Known `[m, l]`.
    pub known: [Real; 2],
    /// One estimate per parameter of [`PARAM_NAMES`].
    pub estimates: Vec<ParamEstimate>,
    /// The estimated (free) parameters, in the order of `correlations` and `covariance`.
    pub free: Vec<String>,
    /// Correlations of the free parameters.
    pub correlations: Vec<Vec<Real>>,
    /// Covariance of the free parameters (physical units).
    pub covariance: Vec<Vec<Real>>,
    /// Condition number of the free parameters' information matrix (scaled parameters).
    pub condition_number: Real,
    /// The residual variance `s²` of the weighted output error (≈ 1 by the weighting).
    pub s2: Real,
    /// The correlation factor `1 + 2Σρ_k` applied to `s²(JᵀJ)⁻¹`.
    pub correlation_factor: Real,
    /// Identifiability of the yaw axis.
    pub identifiability: Identifiability,
    /// Identifiable yaw ratios (always reported; the only yaw result when not identifiable).
    pub ratios: Vec<RatioEstimate>,
    /// Which output-error fit gave the estimates and their uncertainty.
    pub refinement: Refinement,
    /// Why that one: the closed loop was re-simulated, or why it could not be.
    pub refinement_note: String,
    /// Replicates of the closed-loop bias correction (0: none).
    pub bias_replicates: usize,
    /// Output-error fit of the refinement's simulation (the closed loop's, or the segments').
    pub fit: Fit,
    /// Fit of the open-loop segment simulations (the same as `fit` without closed loop).
    pub segments_fit: Fit,
    /// Equation-error fit (the filtered equations' residual relative to their left side).
    pub equation_error_nrmse: [Real; 2],
    /// Levenberg–Marquardt iterations of the refinement (both passes of the segments, or
    /// the closed loop's).
    pub iterations: usize,
    /// Whether LM met a tolerance.
    pub converged: bool,
    /// Segments and their length (s).
    pub segments: usize,
    /// Segment length (s).
    pub segment_seconds: Real,
    /// The segment-simulated angles `[θ, ψ]` per sample (for figures; not in the JSON).
    #[serde(skip)]
    pub simulated: [Vec<Real>; 2],
    /// The closed-loop simulated angles per sample with the estimates, when that was the
    /// refinement (for figures; not in the JSON).
    #[serde(skip)]
    pub simulated_closed_loop: Option<[Vec<Real>; 2]>,
}

impl Identification {
    /// `plant.toml`: a `[plant]` section with every parameter, usable in a scenario.
    pub fn plant_toml(&self, source: &str) -> String {
        let p = &self.params;
        let mut s = String::new();
        s.push_str(&format!(
            "# Identified by `helictl identify` from {source}.\n"
        ));
        if !self.identifiability.yaw_identifiable {
            s.push_str("# The yaw axis is not identifiable from this record: J_d is the prior's value and\n# D_d, K_yp, K_yy are only right relative to it (see identify.json, ratios).\n");
        }
        s.push_str("[plant]\n");
        s.push_str(&format!("preset = \"{}\"\n", self.prior_preset));
        for (name, v) in p.named() {
            s.push_str(&format!("{name} = {v:?}\n"));
        }
        s
    }
}

/// A centred local-line slope of `y` over `±h` samples (one-sided near the ends): the
/// derivative estimate used for the rates inside the products of the regressors and for the
/// segments' initial states.
pub fn slope(y: &[Real], ts: Real, h: usize) -> Vec<Real> {
    let n = y.len();
    (0..n)
        .map(|k| {
            let lo = k.saturating_sub(h);
            let hi = (k + h).min(n - 1);
            let m = (hi - lo + 1) as Real;
            let tc = (lo + hi) as Real / 2.0;
            let (mut num, mut den) = (0.0, 0.0);
            for (j, yj) in y.iter().enumerate().take(hi + 1).skip(lo) {
                let dt = j as Real - tc;
                num += dt * yj;
                den += dt * dt;
            }
            let _ = m;
            if den > 0.0 { num / den / ts } else { 0.0 }
        })
        .collect()
}

/// The equation-error start and its fit (see the module docs, step 1).
struct EquationError {
    /// Estimates of the 8 parameters (physical).
    values: [Real; 8],
    /// Residual over left side per axis.
    nrmse: [Real; 2],
}

fn equation_error(
    rec: &Record,
    cfg: &IdentifyConfig,
    rates: &[Vec<Real>; 2],
    fix_j_d: bool,
) -> Result<EquationError, IdentifyError> {
    use svf::{Interp, Svf};
    let ts = rec.sample_period;
    let f = Svf::new(cfg.lambda, ts);
    let (m, l, g) = (cfg.m, cfg.l, cfg.prior.g);
    let ml2 = m * l * l;
    let n = rec.len();
    let [_, d_th, dd_th] = f.filter(&rec.theta, Interp::Linear);
    let [_, d_ps, dd_ps] = f.filter(&rec.psi, Interp::Linear);
    let cos: Vec<Real> = rec.theta.iter().map(|t| t.cos()).collect();
    let [f_cos, _, _] = f.filter(&cos, Interp::Linear);
    let cent: Vec<Real> = (0..n)
        .map(|k| rates[1][k] * rates[1][k] * rec.theta[k].sin() * cos[k])
        .collect();
    let [f_cent, _, _] = f.filter(&cent, Interp::Linear);
    let mom: Vec<Real> = (0..n).map(|k| cos[k] * cos[k] * rates[1][k]).collect();
    let [_, d_mom, _] = f.filter(&mom, Interp::Linear);
    let [f_vf, _, _] = f.filter(&rec.v_f, Interp::Hold);
    let [f_vd, _, _] = f.filter(&rec.v_d, Interp::Hold);
    // skip the filter's start-up (its initial state is not the signals' past)
    let k0 = ((12.0 / cfg.lambda) / ts).ceil() as usize;
    let rows: Vec<usize> = (k0..n).step_by((n / cfg.max_rows.max(1)).max(1)).collect();
    if rows.len() < 20 {
        return Err(IdentifyError::TooShort {
            duration: n as Real * ts,
            samples: n,
            min_duration: MIN_DURATION,
        });
    }
    let pr = |i: usize| get(&cfg.prior, i);
    let fit = |cols: Vec<(usize, &Vec<Real>, Real)>, y: Vec<Real>| {
        let x = DMatrix::from_fn(rows.len(), cols.len(), |r, c| {
            let (i, v, sign) = cols[c];
            sign * v[rows[r]] * pr(i)
        });
        let y = DVector::from_vec(y);
        let fit = lm::linear_least_squares(&x, &y).ok_or_else(|| IdentifyError::Fit {
            message: "the equation-error regression is degenerate".into(),
        })?;
        let nrmse = fit.residuals.norm() / y.norm().max(Real::MIN_POSITIVE);
        Ok::<_, IdentifyError>((fit, nrmse))
    };
    let mut values = [0.0; 8];
    // pitch
    let y: Vec<Real> = rows
        .iter()
        .map(|&k| -m * g * l * f_cos[k] - ml2 * (dd_th[k] + f_cent[k]))
        .collect();
    let (pf, p_nrmse) = fit(
        vec![
            (0, &dd_th, 1.0),
            (1, &d_th, 1.0),
            (2, &f_vf, -1.0),
            (3, &f_vd, -1.0),
        ],
        y,
    )?;
    for (i, v) in values.iter_mut().enumerate().take(4) {
        *v = pf.p[i] * pr(i);
    }
    // yaw
    let jd = pr(4);
    let y: Vec<Real> = rows
        .iter()
        .map(|&k| -ml2 * d_mom[k] - if fix_j_d { jd * dd_ps[k] } else { 0.0 })
        .collect();
    let mut cols = vec![(5, &d_ps, 1.0), (6, &f_vf, -1.0), (7, &f_vd, -1.0)];
    if !fix_j_d {
        cols.insert(0, (4, &dd_ps, 1.0));
    }
    let (yf, y_nrmse) = fit(cols.clone(), y)?;
    for (c, &(i, _, _)) in cols.iter().enumerate() {
        values[i] = yf.p[c] * pr(i);
    }
    if fix_j_d {
        values[4] = jd;
    }
    Ok(EquationError {
        values,
        nrmse: [p_nrmse, y_nrmse],
    })
}

/// The segments' estimate of `rec` by the procedure of [`identify_with`] with the yaw
/// decision `fix_j_d` already taken (a replicate of the bias correction).
fn segments_estimate(
    rec: &Record,
    cfg: &IdentifyConfig,
    fix_j_d: bool,
) -> Result<[Real; 8], IdentifyError> {
    let ts = rec.sample_period;
    let h = ((0.01 / ts).round() as usize).max(1);
    let rates = [slope(&rec.theta, ts, h), slope(&rec.psi, ts, h)];
    let ee = equation_error(rec, cfg, &rates, true)?;
    Ok(oe::fit(rec, cfg, &rates, &ee.values, fix_j_d)?.values)
}

/// Identifies the plant from `rec` alone (no scenario: the open-loop segments are the
/// output-error fit); [`identify_with`] with `None`.
pub fn identify(rec: &Record, cfg: &IdentifyConfig) -> Result<Identification, IdentifyError> {
    identify_with(rec, cfg, None)
}

/// The yaw axis's anchor `m l² (max cos²θ − min cos²θ) / J_d` (prior `J_d`): how much the
/// known `m l² cos²θ` terms of Eq. 2 vary over the record (see the module docs,
/// identifiability).
fn yaw_anchor(rec: &Record, cfg: &IdentifyConfig) -> Real {
    let ml2 = cfg.m * cfg.l * cfg.l;
    let (c2_lo, c2_hi) = rec
        .theta
        .iter()
        .fold((Real::INFINITY, 0.0 as Real), |(lo, hi), t| {
            let c2 = t.cos() * t.cos();
            (lo.min(c2), hi.max(c2))
        });
    ml2 * (c2_hi - c2_lo) / cfg.prior.j_d
}

/// The relative standard error of `J_d` in a fit that estimated it.
fn rel_j_d(o: &oe::OeOutput) -> Real {
    std_error_of(o, 4) / o.values[4].abs()
}

/// The yaw decision (see the module docs, identifiability): whether `J_d` is held at the
/// prior, and its relative standard error in the last fit that estimated it.
struct Yaw {
    fix_j_d: bool,
    j_d_rel: Option<Real>,
}

/// What the refinement (step 2b or 2c) made of the segments' estimate.
struct Refined {
    refinement: Refinement,
    note: String,
    /// The closed-loop fit (step 2b).
    closed: Option<oe::OeOutput>,
    /// The closed-loop bias of each parameter (step 2c; 0 without it).
    bias: [Real; 8],
    bias_replicates: usize,
}

impl Refined {
    /// The plain segments' estimate, for the reason `note`.
    fn segments(note: String) -> Refined {
        Refined {
            refinement: Refinement::OpenLoopSegments,
            note,
            closed: None,
            bias: [0.0; 8],
            bias_replicates: 0,
        }
    }
}

/// What every step of [`identify_with`] starts from: the record, the request, the record's
/// slopes and the equation-error start (step 1).
struct Steps<'a> {
    rec: &'a Record,
    cfg: &'a IdentifyConfig,
    rates: &'a [Vec<Real>; 2],
    ee: &'a EquationError,
}

impl Steps<'_> {
    /// Step 2a, the open-loop segments from the equation-error start, `J_d` free unless the
    /// yaw axis is unanchored; refitted with `J_d` at the prior when its relative standard
    /// error exceeds [`IdentifyConfig::max_rel_std_error`].
    fn segments(&self, yaw: &mut Yaw) -> Result<oe::OeOutput, IdentifyError> {
        let (rec, cfg, rates) = (self.rec, self.cfg, self.rates);
        let mut seg = oe::fit(rec, cfg, rates, &self.ee.values, yaw.fix_j_d)?;
        if !yaw.fix_j_d {
            let rel = rel_j_d(&seg);
            yaw.j_d_rel = Some(rel);
            if rel > cfg.max_rel_std_error {
                yaw.fix_j_d = true;
                seg = oe::fit(rec, cfg, rates, &self.ee.values, true)?;
            }
        }
        Ok(seg)
    }

    /// The refinement of the segments' estimate `seg` with the record's `scenario`: the
    /// bias correction (step 2c) by default, the closed-loop fit (step 2b) with
    /// [`IdentifyConfig::closed_loop`], none (with the reason) when the scenario is not
    /// known, cannot be aligned with the record or does not call for it.
    fn refine(
        &self,
        scenario: Option<&Scenario>,
        seg: &mut oe::OeOutput,
        yaw: &mut Yaw,
    ) -> Result<Refined, IdentifyError> {
        let cfg = self.cfg;
        let prepared = match scenario {
            Some(sc) => cl::prepare(self.rec, sc),
            None => Err("no scenario is known for the record (a plain CSV; a helictl trace has its scenario.toml beside it)".to_string()),
        };
        match prepared {
            Ok((sc, entry)) if !cfg.closed_loop => match bias::not_applicable(&sc) {
                _ if cfg.bias_replicates == 0 => Ok(Refined::segments(
                    "open-loop segments: the closed-loop bias correction is off (--bias-replicates 0)"
                        .to_string(),
                )),
                Some(why) => Ok(Refined::segments(format!("open-loop segments: {why}"))),
                None => {
                    let noise = scenario.map_or([0.0; 2], |s| s.sensor.noise_std);
                    self.bias_corrected(&sc, &entry, noise, seg, yaw.fix_j_d)
                }
            },
            Ok((sc, entry)) => self.closed_loop(&sc, &entry, seg, yaw),
            Err(why) => Ok(Refined::segments(format!("open-loop segments: {why}"))),
        }
    }

    /// Step 2c: the closed-loop bias of the segments' estimate `seg`, measured on
    /// [`IdentifyConfig::bias_replicates`] re-simulations of the prepared scenario `sc`
    /// (module `bias`); `seg`'s covariance grows by `1 + 1/R`.
    fn bias_corrected(
        &self,
        sc: &Scenario,
        entry: &ControllerEntry,
        noise: [Real; 2],
        seg: &mut oe::OeOutput,
        fix_j_d: bool,
    ) -> Result<Refined, IdentifyError> {
        let (rec, cfg) = (self.rec, self.cfg);
        let estimate = |r: &Record| segments_estimate(r, cfg, fix_j_d);
        let reps = bias::replicate_estimates(
            rec,
            cfg,
            sc,
            entry,
            noise,
            &seg.values,
            cfg.bias_replicates,
            estimate,
        )?;
        let mut bias = [0.0; 8];
        let r = reps.len() as Real;
        for &i in &seg.free {
            let mean = reps.iter().map(|v| v[i]).sum::<Real>() / r;
            bias[i] = mean - seg.values[i];
        }
        let inflate = 1.0 + 1.0 / r;
        seg.covariance *= inflate;
        for se in &mut seg.std_errors {
            *se *= inflate.sqrt();
        }
        Ok(Refined {
            refinement: Refinement::OpenLoopSegmentsBiasCorrected,
            note: format!(
                "open-loop segments, bias-corrected: the record's closed loop (controller `{}`) re-simulated {} times with the segments' estimate and re-identified; the mean difference (estimates' `bias_correction`) is subtracted and the covariance multiplied by 1 + 1/{}",
                entry.name,
                reps.len(),
                reps.len()
            ),
            closed: None,
            bias,
            bias_replicates: reps.len(),
        })
    }

    /// Step 2b: the closed-loop fit of the prepared scenario `sc` from the segments'
    /// estimate; with `J_d` free and its relative standard error too large, the segments and
    /// the closed loop are refitted with `J_d` at the prior.
    fn closed_loop(
        &self,
        sc: &Scenario,
        entry: &ControllerEntry,
        seg: &mut oe::OeOutput,
        yaw: &mut Yaw,
    ) -> Result<Refined, IdentifyError> {
        let (rec, cfg) = (self.rec, self.cfg);
        let mut c = cl::fit(rec, cfg, sc, entry, &seg.values, yaw.fix_j_d)?;
        if !yaw.fix_j_d {
            let rel = rel_j_d(&c);
            yaw.j_d_rel = Some(rel);
            if rel > cfg.max_rel_std_error {
                yaw.fix_j_d = true;
                *seg = oe::fit(rec, cfg, self.rates, &self.ee.values, true)?;
                c = cl::fit(rec, cfg, sc, entry, &seg.values, true)?;
            }
        }
        Ok(Refined {
            refinement: Refinement::ClosedLoop,
            note: format!(
                "closed loop: the record re-simulated with its scenario's controller `{}`, reference, excitation and sensor model (sensor noise off), from the open-loop segments' estimate",
                entry.name
            ),
            closed: Some(c),
            bias: [0.0; 8],
            bias_replicates: 0,
        })
    }
}

/// The standard error of parameter `i` in `out` (0 when it was held fixed).
fn std_error_of(out: &oe::OeOutput, i: usize) -> Real {
    out.free
        .iter()
        .position(|&f| f == i)
        .map_or(0.0, |k| out.std_errors[k])
}

/// One estimate per parameter of [`PARAM_NAMES`]: the refinement's value `out` with its
/// standard error, beside the equation-error start, the segments' estimate `seg_values`
/// before the bias correction `bias`, and the prior.
fn param_estimates(
    cfg: &IdentifyConfig,
    out: &oe::OeOutput,
    ee: &EquationError,
    seg_values: &[Real; 8],
    bias: &[Real; 8],
) -> Vec<ParamEstimate> {
    (0..8)
        .map(|i| {
            let se = std_error_of(out, i);
            ParamEstimate {
                name: PARAM_NAMES[i].to_string(),
                value: out.values[i],
                std_error: se,
                rel_std_error: se / out.values[i].abs().max(Real::MIN_POSITIVE),
                equation_error: ee.values[i],
                open_loop_segments: seg_values[i],
                bias_correction: bias[i],
                prior: get(&cfg.prior, i),
                fixed: !out.free.contains(&i),
            }
        })
        .collect()
}

/// The yaw ratios over `J_d + m l²` (`ml2 = m l²`), always identifiable.
fn ratio_estimates(out: &oe::OeOutput, ml2: Real) -> Vec<RatioEstimate> {
    let jy = out.values[4] + ml2;
    [
        (5, "D_d/(J_d + m l²)"),
        (6, "K_yp/(J_d + m l²)"),
        (7, "K_yy/(J_d + m l²)"),
    ]
    .iter()
    .map(|&(i, name)| RatioEstimate {
        name: name.to_string(),
        value: out.values[i] / jy,
        // with J_d fixed the ratio's error is the parameter's over the fixed inertia;
        // with J_d free this neglects the (small) J_d term: a lower bound
        std_error: std_error_of(out, i) / jy,
    })
    .collect()
}

/// The sentence of [`Identifiability::message`]: why the yaw axis is or is not identifiable.
fn identifiability_message(cfg: &IdentifyConfig, anchor: Real, yaw: &Yaw) -> String {
    if yaw.fix_j_d {
        if anchor < cfg.min_anchor {
            format!(
                "the yaw axis is not identifiable: it is anchored only through the m l² cos²θ terms of Eq. 2, and their variation over the record, m l² (max cos²θ − min cos²θ)/J_d = {anchor:.3e}, is below {:.0e}; J_d is held at the prior ({}) and only the ratios D_d, K_yp, K_yy over J_d + m l² are determined",
                cfg.min_anchor, cfg.prior.j_d
            )
        } else {
            format!(
                "the yaw axis is not identifiable from this record: the relative standard error of J_d ({:.3}) exceeds {}; J_d is held at the prior ({}) and only the ratios D_d, K_yp, K_yy over J_d + m l² are determined",
                yaw.j_d_rel.unwrap_or(Real::INFINITY),
                cfg.max_rel_std_error,
                cfg.prior.j_d
            )
        }
    } else {
        format!(
            "every parameter is identifiable: the yaw axis is anchored through the m l² cos²θ terms (m l² (max cos²θ − min cos²θ)/J_d = {anchor:.3}), J_d has a relative standard error of {:.2e}",
            yaw.j_d_rel.unwrap_or(0.0)
        )
    }
}

/// The rows of a matrix, for the JSON.
fn matrix_rows(m: &DMatrix<Real>) -> Vec<Vec<Real>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// Identifies the plant from `rec` (see the module docs). With the record's `scenario`
/// (the `scenario.toml` beside a helictl trace) whose controller closes the loop, the
/// open-loop segments' estimate is bias-corrected by re-simulating that closed loop (step
/// 2c; an encoder sensor), or with [`IdentifyConfig::closed_loop`] refined by it (step 2b);
/// otherwise, or when the scenario cannot be aligned with the record (the reason is in
/// [`Identification::refinement_note`]), the segments' estimate is the result.
pub fn identify_with(
    rec: &Record,
    cfg: &IdentifyConfig,
    scenario: Option<&Scenario>,
) -> Result<Identification, IdentifyError> {
    cfg.validate()?;
    rec.check()?;
    let ts = rec.sample_period;
    let h = ((0.01 / ts).round() as usize).max(1);
    let rates = [slope(&rec.theta, ts, h), slope(&rec.psi, ts, h)];
    let ml2 = cfg.m * cfg.l * cfg.l;
    let anchor = yaw_anchor(rec, cfg);
    let mut yaw = Yaw {
        fix_j_d: anchor < cfg.min_anchor,
        j_d_rel: None,
    };
    // The equation-error start holds J_d at the prior: its yaw regression determines the
    // ratios over J_d + m l² well, the absolute scale only through the small θ-dependent
    // part, which the filtered products bias; the output error frees J_d.
    let ee = equation_error(rec, cfg, &rates, true)?;
    let steps = Steps {
        rec,
        cfg,
        rates: &rates,
        ee: &ee,
    };
    let mut seg = steps.segments(&mut yaw)?;
    let refined = steps.refine(scenario, &mut seg, &mut yaw)?;
    let bias = refined.bias;
    let segments_fit = Fit::of(
        [&rec.theta, &rec.psi],
        [&seg.simulated[0], &seg.simulated[1]],
    );
    let seg_values = seg.values;
    for (v, b) in seg.values.iter_mut().zip(bias) {
        *v -= b;
    }
    let segments = seg.segments;
    let (out, simulated, simulated_closed_loop) = match refined.closed {
        Some(mut c) => {
            let sim = std::mem::take(&mut c.simulated);
            (c, seg.simulated, Some(sim))
        }
        None => {
            let sim = std::mem::take(&mut seg.simulated);
            (seg, sim, None)
        }
    };

    let mut params = cfg.prior;
    params.m = cfg.m;
    params.l = cfg.l;
    for i in 0..8 {
        set(&mut params, i, out.values[i]);
    }
    let fit = match &simulated_closed_loop {
        Some(c) => Fit::of([&rec.theta, &rec.psi], [&c[0], &c[1]]),
        None => segments_fit.clone(),
    };
    Ok(Identification {
        params,
        prior_preset: cfg.preset.name().to_string(),
        known: [cfg.m, cfg.l],
        estimates: param_estimates(cfg, &out, &ee, &seg_values, &bias),
        free: out
            .free
            .iter()
            .map(|&i| PARAM_NAMES[i].to_string())
            .collect(),
        correlations: matrix_rows(&out.correlations),
        covariance: matrix_rows(&out.covariance),
        condition_number: out.condition,
        s2: out.s2,
        correlation_factor: out.correlation_factor,
        identifiability: Identifiability {
            yaw_identifiable: !yaw.fix_j_d,
            yaw_anchor: anchor,
            j_d_rel_std_error: yaw.j_d_rel,
            message: identifiability_message(cfg, anchor, &yaw),
        },
        ratios: ratio_estimates(&out, ml2),
        refinement: refined.refinement,
        refinement_note: refined.note,
        bias_replicates: refined.bias_replicates,
        fit,
        segments_fit,
        equation_error_nrmse: ee.nrmse,
        iterations: out.iterations,
        converged: out.converged,
        segments,
        segment_seconds: cfg.segment,
        simulated,
        simulated_closed_loop,
    })
}

/// Re-simulates the closed loop of `scenario` (the record's, with its controller, reference,
/// sensor and excitation) with `params` as the true plant: the scenario's nominal model stays
/// the controller's, the true plant's scale factors become `params / nominal` (no
/// disturbance). Returns the run and the fit of its angles to `rec`'s.
pub fn resimulate(
    scenario: &Scenario,
    params: &PlantParams,
    rec: &Record,
) -> Result<(RunResult, Fit), IdentifyError> {
    let mut s = scenario.clone();
    let nominal = s.plant.params();
    let ratio = |name: &str, v: Real, n: Real| {
        let r = v / n;
        if r.is_finite() && r > 0.0 {
            Ok(r)
        } else {
            Err(IdentifyError::Fit {
                message: format!(
                    "{name}: the identified value {v} and the scenario's nominal {n} differ in sign (or the nominal is 0), so it cannot be a [true_plant] scale factor"
                ),
            })
        }
    };
    s.true_plant.scale = PlantScale::try_between(params, &nominal, ratio)?;
    s.true_plant.disturbance = Default::default();
    s.validate()?;
    let entry = s
        .controllers
        .first()
        .cloned()
        .ok_or_else(|| IdentifyError::Fit {
            message: "the record's scenario has no controller".into(),
        })?;
    let r = run::run(&s, &entry, None)?;
    let n = rec.len().min(r.trace.samples.len());
    let th: Vec<Real> = r.trace.samples[..n].iter().map(|s| s.x[0]).collect();
    let ps: Vec<Real> = r.trace.samples[..n].iter().map(|s| s.x[1]).collect();
    let fit = Fit::of([&rec.theta[..n], &rec.psi[..n]], [&th, &ps]);
    Ok((r, fit))
}
