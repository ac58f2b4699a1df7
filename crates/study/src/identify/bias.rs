//! The closed-loop bias correction of the open-loop segments (step 2c of the module docs).
//!
//! The segments are driven by the recorded voltages. In closed loop those voltages carry
//! the measurement error (the controller turns every encoder count into a voltage at the
//! same sample), and the quantization error, a sawtooth correlated over several samples, is
//! then correlated with the regressors of the next samples: the segments' estimate is
//! biased (J_f about +0.5 % on the synthetic records, docs/identify.md). The bias is a
//! property of the experiment (plant, controller, reference, dither, encoder), so it is
//! measured by re-running that experiment: the record's scenario is simulated in closed
//! loop with the segments' estimate `p̂` as the true plant, `R` times with independent
//! encoder-noise realizations, each replicate record is identified exactly as the record
//! was (same segments, same yaw decision), and with `p̄*` the replicates' mean estimate the
//! corrected estimate is
//!
//! ```text
//! p̃ = p̂ − (p̄* − p̂)          Cov(p̃) ≈ (1 + 1/R) Cov(p̂)
//! ```
//!
//! (the parametric bootstrap's bias correction; `p̄* − p̂` estimates the bias at `p̂`, which
//! is close enough to the truth that the bias is the same, and its own noise adds `1/R` of
//! the estimate's variance).
//!
//! **Replicate records.** The angles are the simulated encoder's counts of the simulated
//! angles (the same seeded encoder the simulated controller read, so the record holds what
//! the controller saw, as a rig's does) when the record's own angles lie on the encoder's
//! grid, the exact simulated angles otherwise (a `run` trace records the true state). The
//! noise is the scenario's `noise_std` with seeds other than the scenario's; with no noise
//! in the scenario, 1e-3 of a count (nothing physical, but enough to make the replicates'
//! count flips, and so their quantization errors, independent of each other).

use helictl_core::Real;
use helictl_core::plant::PlantScale;
use rayon::prelude::*;

use super::{IdentifyConfig, IdentifyError, Record, set};
use helictl_control::sensor::{Encoder, SensorKind, resolution};
use helictl_control::uncertainty::{Disturbance, TruePlant};
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run;
use helictl_sim::simulation::Recorder;

/// Whether every angle of `rec` lies on the encoder grid of `counts_per_rev` (within 1e-6
/// of a count).
pub(super) fn on_grid(rec: &Record, counts_per_rev: [u32; 2]) -> bool {
    let res = resolution(counts_per_rev);
    [&rec.theta, &rec.psi].iter().zip(res).all(|(v, r)| {
        v.iter().all(|x| {
            let c = x / r;
            (c - c.round()).abs() < 1e-6
        })
    })
}

/// Why the correction does not apply to a record of `scenario` (prepared by
/// `cl::prepare`), or `None` when it does: the controller must see an encoder.
pub(super) fn not_applicable(scenario: &Scenario) -> Option<String> {
    (scenario.sensor.kind != SensorKind::Encoder).then(|| {
        "the record's scenario has an ideal sensor: the measurement error does not reach the voltages, so the segments are not biased by it".to_string()
    })
}

/// The replicate records' segment estimates (see the module docs): `replicates` closed-loop
/// simulations of the prepared `scenario` with the plant `values`, each identified by
/// `estimate` (the record's own procedure).
#[allow(clippy::too_many_arguments)]
pub(super) fn replicate_estimates<F>(
    rec: &Record,
    cfg: &IdentifyConfig,
    scenario: &Scenario,
    entry: &ControllerEntry,
    original_noise: [Real; 2],
    values: &[Real; 8],
    replicates: usize,
    estimate: F,
) -> Result<Vec<[Real; 8]>, IdentifyError>
where
    F: Fn(&Record) -> Result<[Real; 8], IdentifyError> + Sync,
{
    let quantized = on_grid(rec, scenario.sensor.counts_per_rev);
    let res = resolution(scenario.sensor.counts_per_rev);
    let mut params = cfg.prior;
    params.m = cfg.m;
    params.l = cfg.l;
    for (i, &v) in values.iter().enumerate() {
        set(&mut params, i, v);
    }
    (0..replicates)
        .into_par_iter()
        .map(|m| {
            let mut s = scenario.clone();
            s.sensor.noise_std = [0, 1].map(|i| {
                if original_noise[i] > 0.0 {
                    original_noise[i]
                } else {
                    1e-3 * res[i]
                }
            });
            s.sensor.seed = scenario
                .sensor
                .seed
                .wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(m as u64 + 1));
            let fail = |message: String| IdentifyError::Fit {
                message: format!("closed-loop bias correction, replicate {m}: {message}"),
            };
            let mut sim = run::build(&s, entry).map_err(|e| fail(e.to_string()))?;
            sim.plant = TruePlant::new(&params, &PlantScale::default(), &Disturbance::None);
            sim.samples = rec.len();
            let mut recorder = Recorder::with_capacity(rec.sample_period, rec.len());
            let report = sim.run(&mut recorder);
            if !report.termination.is_complete() {
                return Err(fail(format!(
                    "the re-simulation with the segments' estimate did not complete ({})",
                    report.termination
                )));
            }
            let mut r = Record::from_trace(&recorder.trace);
            r.t.clone_from(&rec.t);
            if quantized {
                // the counts the simulated controller read: the same seeded encoder, one
                // reading per sample in order
                let mut enc = Encoder::new(&s.sensor);
                for k in 0..r.len() {
                    let c = enc.counts([r.theta[k], r.psi[k]]);
                    r.theta[k] = c[0] as Real * res[0];
                    r.psi[k] = c[1] as Real * res[1];
                }
            }
            estimate(&r)
        })
        .collect()
}
