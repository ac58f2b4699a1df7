//! The closed-loop output-error refinement (step 2b of the module docs): when the record's
//! scenario is known and its controller closes the loop, every residual evaluation
//! re-simulates the whole record as it was recorded (the scenario's controller, reference,
//! `[excitation]` dither, sensor model, quantizer and integrator) with the candidate plant
//! as the true plant, and compares the simulated angles with the measured ones.
//!
//! **What the simulated controller sees.** The scenario's kind of measurement: the encoder's
//! quantization and rate filter (or the ideal state), applied to the *simulated* angles; the
//! sensor's random noise is switched off (`noise_std = 0`), and `[true_plant]`'s disturbance
//! too. The record's own noise realization is not reproducible in general (on a rig it is
//! the encoder's and the air's, not a seeded generator's), and re-simulating with the same
//! seed would reproduce it only for a record that helictl itself simulated, which would make
//! synthetic tests look better than the method is. So the re-simulation predicts the
//! noise-free closed loop, and the residuals hold the measurement error *plus* the closed
//! loop's response to the record's noise and quantization (which the simulated loop does
//! not share once the trajectories differ by a count). Those residuals are coloured over
//! the loop's time constants: the standard errors are `s²(JᵀJ)⁻¹` times the correlation
//! factor `1 + 2Σρ_k` of the residuals over lags up to 2 s, not `s²(JᵀJ)⁻¹` alone.
//!
//! **What it buys, and what it costs.** The inputs of this fit are the reference and the
//! dither, which the measurement noise does not reach; the open-loop segments are driven by
//! the recorded voltages, which it does (the controller turns every encoder count into a
//! voltage at the same sample), and that correlation biases them slightly (docs/identify.md,
//! "The J_f bias"). But the re-simulation is not differentiable: an encoder count or a
//! quantizer level (Eq. 8) that switches one sample earlier moves the trajectory by a
//! fraction of a count, and the loop passes that on. The cost is therefore rough on the
//! scale of one count, the Jacobian is a central difference in the scaled parameters with a
//! step of [`IdentifyConfig::closed_loop_step`] (0.5 % of the prior), its columns simulated
//! in parallel (rayon; each column is its own deterministic simulation, so the result does
//! not depend on the scheduling), and Levenberg–Marquardt stops after a few iterations on
//! that roughness. Measured on the synthetic records the estimates are within 1.1 % of the
//! truth but less accurate than the segments', and the standard errors, from a Jacobian
//! the roughness inflates, are too small (docs/identify.md): the refinement is available,
//! not the default. The default use of the closed loop is to measure the segments' bias
//! (module `bias`), which needs no derivative of the re-simulation.
//!
//! Feeding the simulated controller the unquantized angles instead (through the same rate
//! filter) makes the cost smooth in the encoder but not in the quantizer, and biases the
//! estimates (K_pp by about −1 %): the real loop's response to its quantized measurement
//! is part of the closed loop, so the re-simulation keeps the scenario's sensor kind.

use helictl_core::Real;
use helictl_core::controller::ControllerParams;
use helictl_core::plant::{PlantParams, PlantScale};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::lm::{self, LmOptions};
use super::oe::{self, OeOutput};
use super::{IdentifyConfig, IdentifyError, Record, get, set};
use helictl_control::trace::Sample;
use helictl_control::uncertainty::{Disturbance, TruePlant};
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run;
use helictl_sim::simulation::Observer;

/// Why a record's scenario cannot be re-simulated in closed loop (`Err`), or the scenario
/// prepared for it (`Ok`): noise and disturbance off, the record's length, validated.
pub(super) fn prepare(
    rec: &Record,
    scenario: &Scenario,
) -> Result<(Scenario, ControllerEntry), String> {
    let entry = scenario
        .controllers
        .first()
        .cloned()
        .ok_or_else(|| "the record's scenario has no controller".to_string())?;
    if matches!(entry.params(), Some(ControllerParams::OpenLoop(_))) {
        return Err(format!(
            "the record's controller `{}` is open loop: the recorded voltages are the input, so the open-loop segments are the output-error fit",
            entry.name
        ));
    }
    if !scenario.cases.is_empty() {
        return Err(format!(
            "the record's scenario has {} [[case]] entries; a record is one run (use the scenario.toml written beside its trace)",
            scenario.cases.len()
        ));
    }
    let ts = scenario.sim.sample_period;
    if (ts - rec.sample_period).abs() > 1e-9 * ts {
        return Err(format!(
            "the record's sample period {} s differs from its scenario's sim.sample_period {ts} s",
            rec.sample_period
        ));
    }
    if rec.t[0].abs() > 0.5 * ts {
        return Err(format!(
            "the record starts at t = {} s, its scenario at t = 0 s: the reference and the dither could not be aligned",
            rec.t[0]
        ));
    }
    let mut s = scenario.clone();
    s.sensor.noise_std = [0.0; 2];
    s.true_plant.scale = PlantScale::default();
    s.true_plant.disturbance = Disturbance::None;
    s.sim.duration = rec.len() as Real * ts;
    s.validate().map_err(|e| e.to_string())?;
    run::build(&s, &entry).map_err(|e| e.to_string())?;
    Ok((s, entry))
}

/// Keeps the simulated angles of every sample.
struct Angles(Vec<[Real; 2]>);

impl Observer for Angles {
    fn on_sample(&mut self, _k: usize, s: &Sample) {
        self.0.push([s.x[0], s.x[1]]);
    }
}

/// The closed-loop problem.
struct Problem<'a> {
    rec: &'a Record,
    scenario: &'a Scenario,
    entry: &'a ControllerEntry,
    prior: PlantParams,
    base: [Real; 8],
    free: Vec<usize>,
    dec: usize,
    weights: [Real; 2],
}

impl Problem<'_> {
    fn params(&self, p: &DVector<Real>) -> PlantParams {
        let mut q = self.prior;
        for (i, &v) in self.base.iter().enumerate() {
            set(&mut q, i, v);
        }
        for (k, &i) in self.free.iter().enumerate() {
            set(&mut q, i, p[k] * get(&self.prior, i));
        }
        q
    }

    /// The simulated `[θ, ψ]` of every sample of the record with the plant of `p`; `None`
    /// when the run does not complete (diverged, non-finite).
    fn simulate(&self, p: &DVector<Real>) -> Option<Vec<[Real; 2]>> {
        let mut sim = run::build(self.scenario, self.entry).ok()?;
        sim.plant = TruePlant::new(&self.params(p), &PlantScale::default(), &Disturbance::None);
        sim.samples = self.rec.len();
        let mut angles = Angles(Vec::with_capacity(self.rec.len()));
        let report = sim.run(&mut angles);
        (report.termination.is_complete() && angles.0.len() == self.rec.len()).then_some(angles.0)
    }

    fn rows(&self) -> usize {
        2 * self.rec.len().div_ceil(self.dec)
    }

    fn residuals_of(&self, sim: &[[Real; 2]]) -> DVector<Real> {
        let mut r = DVector::zeros(self.rows());
        for (row, k) in (0..self.rec.len()).step_by(self.dec).enumerate() {
            r[2 * row] = self.weights[0] * (sim[k][0] - self.rec.theta[k]);
            r[2 * row + 1] = self.weights[1] * (sim[k][1] - self.rec.psi[k]);
        }
        r
    }

    fn residuals(&self, p: &DVector<Real>) -> Option<DVector<Real>> {
        self.simulate(p).map(|s| self.residuals_of(&s))
    }

    /// Central differences of step `h` (scaled parameters), one column per parameter in
    /// parallel.
    fn jacobian(&self, p: &DVector<Real>, h: Real) -> Option<DMatrix<Real>> {
        let cols: Vec<Option<DVector<Real>>> = (0..p.len())
            .into_par_iter()
            .map(|i| {
                let (mut up, mut down) = (p.clone(), p.clone());
                up[i] += h;
                down[i] -= h;
                let (a, b) = rayon::join(|| self.residuals(&up), || self.residuals(&down));
                Some((a? - b?) / (2.0 * h))
            })
            .collect();
        let mut j = DMatrix::zeros(self.rows(), p.len());
        for (i, c) in cols.into_iter().enumerate() {
            j.set_column(i, &c?);
        }
        Some(j)
    }
}

/// The closed-loop output-error fit from `start` (the open-loop segments' estimate) with the
/// prepared `scenario` (see [`prepare`]); `fix_j_d` holds `J_d` at the prior.
pub(super) fn fit(
    rec: &Record,
    cfg: &IdentifyConfig,
    scenario: &Scenario,
    entry: &ControllerEntry,
    start: &[Real; 8],
    fix_j_d: bool,
) -> Result<OeOutput, IdentifyError> {
    let n = rec.len();
    let free: Vec<usize> = (0..8).filter(|&i| !(fix_j_d && i == 4)).collect();
    let mut base = *start;
    if fix_j_d {
        base[4] = cfg.prior.j_d;
    }
    let mut pb = Problem {
        rec,
        scenario,
        entry,
        prior: cfg.prior,
        base,
        free,
        dec: (2 * n).div_ceil(cfg.max_rows.max(1)).max(1),
        weights: [1.0, 1.0],
    };
    let ng = pb.free.len();
    let mut p = DVector::zeros(ng);
    let mut lower = DVector::zeros(ng);
    let mut upper = DVector::zeros(ng);
    for (k, &i) in pb.free.iter().enumerate() {
        let (lo, hi) = oe::bounds(i);
        lower[k] = lo;
        upper[k] = hi;
        p[k] = (base[i] / get(&cfg.prior, i)).clamp(lo, hi);
    }
    let diverged = || {
        IdentifyError::Fit {
        message: "closed-loop output error: the re-simulation of the record's scenario with the open-loop estimate does not complete (it diverges); check that the scenario.toml is the record's".into(),
    }
    };
    // each axis weighted by the inverse RMS of its residuals at the start
    let r0 = pb.residuals(&p).ok_or_else(diverged)?;
    pb.weights = oe::axis_weights(r0.as_slice());
    let h = cfg.closed_loop_step;
    let opts = LmOptions {
        max_iterations: cfg.max_iterations,
        // the cost is rough on the scale of one encoder count: a relative gain below 1e-6
        // is within that roughness
        cost_tolerance: 1e-6,
        ..LmOptions::default()
    };
    let pbr = &pb;
    let out = lm::levenberg_marquardt(
        &p,
        &lower,
        &upper,
        |q| pbr.residuals(q),
        |q, _| pbr.jacobian(q, h),
        &opts,
    )
    .map_err(|_| diverged())?;
    // residual correlation over lags up to 2 s (the closed loop's response to what it does
    // not reproduce lasts about its settling time)
    let max_lag = ((2.0 / (rec.sample_period * pb.dec as Real)).ceil() as usize).max(2);
    let seq = |axis: usize| -> Vec<Real> {
        (0..out.residuals.len() / 2)
            .map(|k| out.residuals[2 * k + axis])
            .collect()
    };
    let factors = [0, 1].map(|axis| oe::correlation_factor_of(&[seq(axis)], max_lag));
    let sim = pb.simulate(&out.p).ok_or_else(diverged)?;
    let simulated = [
        sim.iter().map(|y| y[0]).collect(),
        sim.iter().map(|y| y[1]).collect(),
    ];
    Ok(OeOutput::of_fit(
        cfg, base, &pb.free, &out, factors, 1, simulated,
    ))
}
