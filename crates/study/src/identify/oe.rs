//! The output-error refinement (step 2 of the module docs): segments simulated from their
//! own initial states, Levenberg–Marquardt over the scaled parameters and those states.

use helictl_core::Real;
use helictl_core::Vec2;
use helictl_core::plant::{PlantParams, PlantScale};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::lm::{self, LmOptions, condition_sym};
use super::{IdentifyConfig, IdentifyError, Record, get, set};
use helictl_control::integrate::Rk4;
use helictl_control::uncertainty::{Disturbance, TruePlant};

/// What [`fit`] returns.
pub(super) struct OeOutput {
    /// All 8 parameters (the prior's `J_d` when fixed).
    pub values: [Real; 8],
    /// Indices (into `PARAM_NAMES`) of the estimated parameters.
    pub free: Vec<usize>,
    /// Standard errors of the free parameters (physical units).
    pub std_errors: Vec<Real>,
    /// Their correlations.
    pub correlations: DMatrix<Real>,
    /// Their covariance (physical units).
    pub covariance: DMatrix<Real>,
    /// Condition number of their information matrix (scaled).
    pub condition: Real,
    /// Residual variance of the weighted residuals.
    pub s2: Real,
    /// The correlation factor applied.
    pub correlation_factor: Real,
    /// LM iterations.
    pub iterations: usize,
    /// Whether LM converged.
    pub converged: bool,
    /// Number of segments.
    pub segments: usize,
    /// Simulated angles per sample.
    pub simulated: [Vec<Real>; 2],
}

/// The problem: record, segments, which rows are compared, weights.
struct Problem<'a> {
    rec: &'a Record,
    prior: PlantParams,
    free: Vec<usize>,
    /// `[start, end)` sample ranges.
    segments: Vec<(usize, usize)>,
    /// Decimation of the compared samples.
    dec: usize,
    /// Row offset of each segment (2 rows per compared sample).
    offsets: Vec<usize>,
    rows: usize,
    substeps: u32,
    weights: [Real; 2],
}

impl Problem<'_> {
    fn ng(&self) -> usize {
        self.free.len()
    }

    fn params(&self, p: &DVector<Real>, base: &[Real; 8]) -> PlantParams {
        let mut q = self.prior;
        for (i, &v) in base.iter().enumerate() {
            set(&mut q, i, v);
        }
        for (k, &i) in self.free.iter().enumerate() {
            set(&mut q, i, p[k] * get(&self.prior, i));
        }
        q
    }

    fn x0(&self, p: &DVector<Real>, s: usize) -> [Real; 4] {
        let o = self.ng() + 4 * s;
        [p[o], p[o + 1], p[o + 2], p[o + 3]]
    }

    /// Simulated `[θ, ψ]` at every sample of segment `s` from `x0`, the recorded voltages
    /// held over each sample.
    fn simulate(&self, plant: &TruePlant, x0: [Real; 4], s: usize) -> Option<Vec<[Real; 2]>> {
        let (a, b) = self.segments[s];
        let ts = self.rec.sample_period;
        let rk = Rk4 {
            substeps: self.substeps,
        };
        let mut x = x0;
        let mut out = Vec::with_capacity(b - a);
        for k in a..b {
            out.push([x[0], x[1]]);
            if k + 1 == b {
                break;
            }
            let mut rhs = plant.with_input(&Vec2::new(self.rec.v_f[k], self.rec.v_d[k]));
            let t0 = (k - a) as Real * ts;
            rk.advance(&mut rhs, t0, t0 + ts, &mut x).ok()?;
        }
        Some(out)
    }

    /// Writes segment `s`'s weighted residual rows into `r`.
    fn seg_rows(&self, sim: &[[Real; 2]], s: usize, r: &mut [Real]) {
        let (a, b) = self.segments[s];
        let mut row = 0;
        for k in (a..b).step_by(self.dec) {
            let y = sim[k - a];
            r[row] = self.weights[0] * (y[0] - self.rec.theta[k]);
            r[row + 1] = self.weights[1] * (y[1] - self.rec.psi[k]);
            row += 2;
        }
    }

    fn seg_len(&self, s: usize) -> usize {
        let (a, b) = self.segments[s];
        2 * (b - a).div_ceil(self.dec)
    }

    fn plant(&self, p: &DVector<Real>, base: &[Real; 8]) -> TruePlant {
        TruePlant::new(
            &self.params(p, base),
            &PlantScale::default(),
            &Disturbance::None,
        )
    }

    fn residuals(&self, p: &DVector<Real>, base: &[Real; 8]) -> Option<DVector<Real>> {
        let plant = self.plant(p, base);
        let parts: Vec<Option<Vec<Real>>> = (0..self.segments.len())
            .into_par_iter()
            .map(|s| {
                let sim = self.simulate(&plant, self.x0(p, s), s)?;
                let mut r = vec![0.0; self.seg_len(s)];
                self.seg_rows(&sim, s, &mut r);
                Some(r)
            })
            .collect();
        let mut r = DVector::zeros(self.rows);
        for (s, part) in parts.into_iter().enumerate() {
            let part = part?;
            r.rows_mut(self.offsets[s], part.len())
                .copy_from_slice(&part);
        }
        Some(r)
    }

    /// Forward differences, block-sparse: a global parameter moves every row, a segment's
    /// initial state only that segment's.
    fn jacobian(
        &self,
        p: &DVector<Real>,
        r0: &DVector<Real>,
        base: &[Real; 8],
    ) -> Option<DMatrix<Real>> {
        let ng = self.ng();
        let n = p.len();
        let mut j = DMatrix::zeros(self.rows, n);
        let globals: Vec<Option<DVector<Real>>> = (0..ng)
            .into_par_iter()
            .map(|i| {
                let h = 1e-6 * p[i].abs().max(1.0);
                let mut q = p.clone();
                q[i] += h;
                let r = self.residuals(&q, base)?;
                Some((r - r0) / h)
            })
            .collect();
        for (i, c) in globals.into_iter().enumerate() {
            j.set_column(i, &c?);
        }
        let plant = self.plant(p, base);
        let blocks: Vec<Option<Vec<Vec<Real>>>> = (0..self.segments.len())
            .into_par_iter()
            .map(|s| {
                let x0 = self.x0(p, s);
                let len = self.seg_len(s);
                let r0s = &r0.as_slice()[self.offsets[s]..self.offsets[s] + len];
                (0..4)
                    .map(|c| {
                        let h = 1e-7 * x0[c].abs().max(1.0);
                        let mut x = x0;
                        x[c] += h;
                        let sim = self.simulate(&plant, x, s)?;
                        let mut r = vec![0.0; len];
                        self.seg_rows(&sim, s, &mut r);
                        Some(r.iter().zip(r0s).map(|(a, b)| (a - b) / h).collect())
                    })
                    .collect()
            })
            .collect();
        for (s, cols) in blocks.into_iter().enumerate() {
            for (c, col) in cols?.into_iter().enumerate() {
                let o = self.offsets[s];
                for (k, v) in col.into_iter().enumerate() {
                    j[(o + k, ng + 4 * s + c)] = v;
                }
            }
        }
        Some(j)
    }
}

/// `1 + 2 Σ_k ρ_k` of the residual rows of one axis within segments, summed over the lags
/// until the autocorrelation first drops below 0.05 (at most 200 lags).
fn correlation_factor(pb: &Problem, r: &DVector<Real>, axis: usize) -> Real {
    let seqs: Vec<Vec<Real>> = (0..pb.segments.len())
        .map(|s| {
            let o = pb.offsets[s];
            (0..pb.seg_len(s) / 2)
                .map(|k| r[o + 2 * k + axis])
                .collect()
        })
        .collect();
    correlation_factor_of(&seqs, 200)
}

/// `1 + 2 Σ_k ρ_k` of residual sequences `seqs` (their autocorrelation pooled over the
/// sequences), summed over the lags `1..max_lag` until `ρ_k` first drops below 0.05: the
/// factor by which correlated residuals inflate the variance of a least-squares estimate
/// over what `s²(JᵀJ)⁻¹` (independent residuals) says.
pub(super) fn correlation_factor_of(seqs: &[Vec<Real>], max_lag: usize) -> Real {
    let var: Real = seqs.iter().flatten().map(|x| x * x).sum::<Real>()
        / seqs.iter().map(Vec::len).sum::<usize>().max(1) as Real;
    if var <= 0.0 {
        return 1.0;
    }
    let mut f = 1.0;
    for lag in 1..max_lag {
        let (mut num, mut cnt) = (0.0, 0usize);
        for s in seqs {
            for k in lag..s.len() {
                num += s[k] * s[k - lag];
                cnt += 1;
            }
        }
        if cnt == 0 {
            break;
        }
        let rho = num / cnt as Real / var;
        if rho < 0.05 {
            break;
        }
        f += 2.0 * rho;
    }
    f
}

/// The record cut into segments of `cfg.segment` seconds (`len` samples, at least 10), a
/// last segment shorter than half of `len` merged into the one before it: `[start, end)`
/// sample ranges.
fn segment_ranges(n: usize, ts: Real, cfg: &IdentifyConfig) -> Vec<(usize, usize)> {
    let len = ((cfg.segment / ts).round() as usize).clamp(10, n);
    let mut segments: Vec<(usize, usize)> =
        (0..n).step_by(len).map(|a| (a, (a + len).min(n))).collect();
    if segments.len() > 1
        && segments[segments.len() - 1].1 - segments[segments.len() - 1].0 < len / 2
    {
        let last = segments.pop().map_or(n, |s| s.1);
        if let Some(prev) = segments.last_mut() {
            prev.1 = last;
        }
    }
    segments
}

impl<'a> Problem<'a> {
    /// The segments' problem of `rec` with the parameters `free` estimated: at most
    /// `cfg.max_rows` compared rows, both axes weighted 1 (the first pass).
    fn new(rec: &'a Record, cfg: &IdentifyConfig, free: Vec<usize>) -> Problem<'a> {
        let n = rec.len();
        let segments = segment_ranges(n, rec.sample_period, cfg);
        let dec = (2 * n).div_ceil(cfg.max_rows.max(1)).max(1);
        let mut pb = Problem {
            rec,
            prior: cfg.prior,
            free,
            segments,
            dec,
            offsets: Vec::new(),
            rows: 0,
            substeps: cfg.substeps,
            weights: [1.0, 1.0],
        };
        let mut off = 0;
        for s in 0..pb.segments.len() {
            pb.offsets.push(off);
            off += pb.seg_len(s);
        }
        pb.rows = off;
        pb
    }
}

/// The LM start and bounds: the free parameters scaled by the prior (the `start` values,
/// clamped to [`bounds`]), then each segment's initial state `(θ, ψ, θ̇, ψ̇)` from the record
/// and its slopes `rates` (unbounded).
fn initial_point(
    pb: &Problem,
    cfg: &IdentifyConfig,
    rates: &[Vec<Real>; 2],
    start: &[Real; 8],
) -> (DVector<Real>, DVector<Real>, DVector<Real>) {
    let rec = pb.rec;
    let ng = pb.ng();
    let nseg = pb.segments.len();
    let mut p = DVector::zeros(ng + 4 * nseg);
    let mut lower = DVector::from_element(p.len(), -Real::INFINITY);
    let mut upper = DVector::from_element(p.len(), Real::INFINITY);
    for (k, &i) in pb.free.iter().enumerate() {
        let pr = get(&cfg.prior, i);
        let (lo, hi) = bounds(i);
        lower[k] = lo;
        upper[k] = hi;
        p[k] = (start[i] / pr).clamp(lo, hi);
    }
    for (s, &(a, _)) in pb.segments.iter().enumerate() {
        let o = ng + 4 * s;
        p[o] = rec.theta[a];
        p[o + 1] = rec.psi[a];
        p[o + 2] = rates[0][a];
        p[o + 3] = rates[1][a];
    }
    (p, lower, upper)
}

/// Levenberg–Marquardt from `p` in two passes: pass 1 unweighted, pass 2 with each axis
/// weighted by 1/RMS of its pass-1 residuals (left in `pb.weights`). Returns the last
/// pass's output with the iterations of both.
fn two_pass_lm(
    pb: &mut Problem,
    cfg: &IdentifyConfig,
    base: &[Real; 8],
    mut p: DVector<Real>,
    lower: &DVector<Real>,
    upper: &DVector<Real>,
) -> Result<lm::LmResult, IdentifyError> {
    let opts = LmOptions {
        max_iterations: cfg.max_iterations,
        ..LmOptions::default()
    };
    let fail = |e: lm::LmError| IdentifyError::Fit {
        message: format!(
            "output error: {e} (the equation-error start simulates to non-finite angles; check the record's units and the known m, l)"
        ),
    };
    let mut iterations = 0;
    let mut result = None;
    // pass 1 unweighted, pass 2 with each axis weighted by 1/RMS of its pass-1 residuals
    for pass in 0..2 {
        let pbr = &*pb;
        let out = lm::levenberg_marquardt(
            &p,
            lower,
            upper,
            |q| pbr.residuals(q, base),
            |q, r| pbr.jacobian(q, r, base),
            &opts,
        )
        .map_err(fail)?;
        iterations += out.iterations;
        p = out.p.clone();
        if pass == 0 {
            pb.weights = axis_weights(out.residuals.as_slice());
        }
        result = Some(out);
    }
    let mut out = result.ok_or_else(|| IdentifyError::Fit {
        message: "no LM pass ran".into(),
    })?;
    out.iterations = iterations;
    Ok(out)
}

/// The simulated angles of every segment from its estimated initial state, with the
/// estimated plant; NaN where a segment's simulation fails.
fn simulated_segments(pb: &Problem, p: &DVector<Real>, base: &[Real; 8]) -> [Vec<Real>; 2] {
    let n = pb.rec.len();
    let plant = pb.plant(p, base);
    let mut simulated = [vec![Real::NAN; n], vec![Real::NAN; n]];
    for s in 0..pb.segments.len() {
        if let Some(sim) = pb.simulate(&plant, pb.x0(p, s), s) {
            let a = pb.segments[s].0;
            for (k, y) in sim.iter().enumerate() {
                simulated[0][a + k] = y[0];
                simulated[1][a + k] = y[1];
            }
        }
    }
    simulated
}

/// The output-error fit from the equation-error `start` (see the module docs).
pub(super) fn fit(
    rec: &Record,
    cfg: &IdentifyConfig,
    rates: &[Vec<Real>; 2],
    start: &[Real; 8],
    fix_j_d: bool,
) -> Result<OeOutput, IdentifyError> {
    let free: Vec<usize> = (0..8).filter(|&i| !(fix_j_d && i == 4)).collect();
    let mut pb = Problem::new(rec, cfg, free);
    let nseg = pb.segments.len();
    let mut base = *start;
    base[4] = if fix_j_d { cfg.prior.j_d } else { base[4] };
    let (p, lower, upper) = initial_point(&pb, cfg, rates, start);
    let out = two_pass_lm(&mut pb, cfg, &base, p, &lower, &upper)?;
    let factors = [0, 1].map(|axis| correlation_factor(&pb, &out.residuals, axis));
    let simulated = simulated_segments(&pb, &out.p, &base);
    Ok(OeOutput::of_fit(
        cfg, base, &pb.free, &out, factors, nseg, simulated,
    ))
}

impl OeOutput {
    /// The output of a fit of the parameters `free` (scaled by the prior: the first
    /// `free.len()` of `out.p`, any initial states after them) that ended at `out`: the
    /// covariance `s²(JᵀJ)⁻¹` of the free parameters times the correlation factor (the mean
    /// of the two axes' `factors`, at least 1), in physical units with its standard errors,
    /// correlations and condition; the values `base` with the free ones unscaled; the
    /// `simulated` angles over `segments` segments.
    pub(super) fn of_fit(
        cfg: &IdentifyConfig,
        base: [Real; 8],
        free: &[usize],
        out: &lm::LmResult,
        factors: [Real; 2],
        segments: usize,
        simulated: [Vec<Real>; 2],
    ) -> OeOutput {
        let ng = free.len();
        let cov = lm::covariance(&out.jacobian, &out.residuals);
        let cf = 0.5 * (factors[0] + factors[1]);
        let cf = cf.max(1.0);
        let cov_g = cov.cov.view((0, 0), (ng, ng)).into_owned() * cf;
        let (covariance, std_errors, correlations, condition) = uncertainty(&cov_g, free, cfg);
        let values = unscaled(base, free, out.p.as_slice(), cfg);
        OeOutput {
            values,
            free: free.to_vec(),
            std_errors,
            correlations,
            covariance,
            condition,
            s2: cov.s2,
            correlation_factor: cf,
            iterations: out.iterations,
            converged: out.converged,
            segments,
            simulated,
        }
    }
}

/// Each axis's weight, 1/RMS of its rows of the interleaved residuals `[θ₀, ψ₀, θ₁, …]` (1
/// where an axis's residuals are all 0): the fits' second pass weighs the two axes equally.
pub(super) fn axis_weights(residuals: &[Real]) -> [Real; 2] {
    let mut ss = [0.0; 2];
    for (k, r) in residuals.iter().enumerate() {
        ss[k % 2] += r * r;
    }
    let rms = ss.map(|s| (s / (residuals.len() / 2).max(1) as Real).sqrt());
    rms.map(|r| if r > 0.0 { 1.0 / r } else { 1.0 })
}

/// The parameters in their units: `base` with each free parameter `free[k]` set to the
/// scaled estimate `p[k]` times its prior.
fn unscaled(base: [Real; 8], free: &[usize], p: &[Real], cfg: &IdentifyConfig) -> [Real; 8] {
    let mut values = base;
    for (k, &i) in free.iter().enumerate() {
        values[i] = p[k] * get(&cfg.prior, i);
    }
    values
}

/// The physical covariance, standard errors and correlations of the free parameters from
/// the covariance `cov_g` of their scaled values (each scaled by the prior's value), and the
/// condition number of the scaled information matrix.
fn uncertainty(
    cov_g: &DMatrix<Real>,
    free: &[usize],
    cfg: &IdentifyConfig,
) -> (DMatrix<Real>, Vec<Real>, DMatrix<Real>, Real) {
    let ng = free.len();
    let prior: Vec<Real> = free.iter().map(|&i| get(&cfg.prior, i)).collect();
    let covariance = DMatrix::from_fn(ng, ng, |a, b| cov_g[(a, b)] * prior[a] * prior[b]);
    let std_errors: Vec<Real> = (0..ng)
        .map(|a| covariance[(a, a)].max(0.0).sqrt())
        .collect();
    let correlations = DMatrix::from_fn(ng, ng, |a, b| {
        let d = std_errors[a] * std_errors[b];
        if d > 0.0 {
            covariance[(a, b)] / d
        } else if a == b {
            1.0
        } else {
            0.0
        }
    });
    let condition = condition_sym(cov_g);
    (covariance, std_errors, correlations, condition)
}

/// Bounds of parameter `i` (of `PARAM_NAMES`) scaled by its prior: inertias positive,
/// frictions non-negative, thrust constants of either sign, all within 1e3 of the prior.
pub(super) fn bounds(i: usize) -> (Real, Real) {
    match i {
        0 | 4 => (1e-3, 1e3),
        1 | 5 => (0.0, 1e3),
        _ => (-1e3, 1e3),
    }
}
