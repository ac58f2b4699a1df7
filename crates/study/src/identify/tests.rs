//! Identification on synthetic records of `identify-excitation` (Quanser plant with scaled
//! true parameters, encoder-quantized angles).

use helictl_core::Real;
use helictl_core::plant::{PlantParams, PlantPreset};

use super::*;
use helictl_control::sensor::{Encoder, SensorConfig};

/// True-plant scale factors of the synthetic records: every estimated parameter off its
/// nominal value by 5–10 %.
pub(crate) const SCALE: [(&str, Real); 8] = helictl_testkit::identify::TRUE_PLANT_SCALE;

/// A record of `identify-excitation` with `extra` overrides and dither seed `seed`, its
/// angles quantized by the scenario's encoder; returns it, the scenario and the true plant.
pub(crate) fn synthetic(
    seed: u64,
    duration: Real,
    extra: &[&str],
) -> (Record, Scenario, PlantParams) {
    let mut sets: Vec<String> = SCALE
        .iter()
        .map(|(k, v)| format!("true_plant.scale.{k}={v}"))
        .collect();
    sets.push(format!("excitation.seed={seed}"));
    sets.push(format!("sim.duration={duration}"));
    sets.extend(extra.iter().map(|s| s.to_string()));
    let s = Scenario::load("identify-excitation", &sets).unwrap();
    s.validate().unwrap();
    let r = run::run(&s, &s.controllers[0], None).unwrap();
    assert!(r.summary.complete, "{:?}", r.summary.termination);
    let mut rec = Record::from_trace(&r.trace);
    let mut enc = Encoder::new(&SensorConfig {
        noise_std: [0.0; 2],
        ..s.sensor
    });
    let res = helictl_control::sensor::resolution(s.sensor.counts_per_rev);
    for k in 0..rec.len() {
        let c = enc.counts([rec.theta[k], rec.psi[k]]);
        rec.theta[k] = c[0] as Real * res[0];
        rec.psi[k] = c[1] as Real * res[1];
    }
    let truth = s.plant.params().scaled(&s.true_plant.scale);
    (rec, s, truth)
}

/// Estimate `i` (`e`) of seed `seed` within 2 % of the truth `t` for a pitch parameter (the
/// first four), within 5 % for a yaw one.
fn assert_within_tolerance(seed: u64, i: usize, e: &ParamEstimate, t: Real) {
    let rel = (e.value - t).abs() / t.abs();
    let tol = if i < 4 { 0.02 } else { 0.05 };
    assert!(
        rel < tol,
        "seed {seed} {}: {} vs {t} ({rel})",
        e.name,
        e.value
    );
}

/// The synthetic 20 s record of `seed` identified with `cfg`, its scenario known, which must
/// take the refinement `want`: the record, the identification and the true plant.
fn identified_as(
    seed: u64,
    cfg: &IdentifyConfig,
    want: Refinement,
) -> (Record, Identification, PlantParams) {
    let (rec, s, truth) = synthetic(seed, 20.0, &[]);
    let id = identify_with(&rec, cfg, Some(&s)).unwrap();
    assert_eq!(id.refinement, want, "seed {seed}: {}", id.refinement_note);
    (rec, id, truth)
}

/// `e` is within three standard errors of the true value `t` (record seed `seed`).
fn assert_within_3_sigma(seed: u64, e: &ParamEstimate, t: Real) {
    assert!(
        (e.value - t).abs() < 3.0 * e.std_error,
        "seed {seed} {}: {} vs {t}, 3 sigma = {}",
        e.name,
        e.value,
        3.0 * e.std_error
    );
}

#[test]
fn recovers_the_quanser_parameters_within_tolerance_and_3_sigma() {
    // 20 s records: long enough for 2 % on every pitch parameter (the weakest, K_py, has a
    // relative standard error near 0.3 % at 20 s) and short enough for three seeds in a few
    // seconds of release time.
    for seed in [1, 2, 3] {
        let (rec, _, truth) = synthetic(seed, 20.0, &[]);
        let id = identify(&rec, &IdentifyConfig::new(PlantPreset::Quanser)).unwrap();
        assert!(
            id.identifiability.yaw_identifiable,
            "{}",
            id.identifiability.message
        );
        for (i, e) in id.estimates.iter().enumerate() {
            let t = get(&truth, i);
            let rel = (e.value - t).abs() / t.abs();
            eprintln!(
                "seed {seed} {}: {:.6} true {:.6} rel err {:.2e} se {:.2e} ({:.2} sigma)",
                e.name,
                e.value,
                t,
                rel,
                e.std_error,
                (e.value - t).abs() / e.std_error
            );
            assert_within_tolerance(seed, i, e, t);
            assert_within_3_sigma(seed, e, t);
        }
        eprintln!(
            "seed {seed} fit {:?} cond {:.3e} cf {:.2}",
            id.fit, id.condition_number, id.correlation_factor
        );
    }
}

#[test]
fn the_paper_preset_yaw_is_flagged_not_identifiable() {
    let (rec, _, truth) = synthetic(1, 20.0, &["plant.preset=paper"]);
    let id = identify(&rec, &IdentifyConfig::new(PlantPreset::Paper)).unwrap();
    eprintln!("{}", id.identifiability.message);
    assert!(!id.identifiability.yaw_identifiable);
    assert!(id.identifiability.message.contains("not identifiable"));
    assert!(id.estimates[4].fixed && id.estimates[4].std_error == 0.0);
    assert_eq!(id.params.j_d, PlantParams::paper().j_d);
    // the ratios are what the record determines
    let jy = truth.j_d + truth.m * truth.l * truth.l;
    for (r, i) in id.ratios.iter().zip([5, 6, 7]) {
        let t = get(&truth, i) / jy;
        eprintln!("{}: {} vs {t} (se {})", r.name, r.value, r.std_error);
    }
}

#[test]
fn the_identified_plant_reproduces_the_closed_loop_record() {
    let (rec, s, _) = synthetic(2, 20.0, &[]);
    let id = identify(&rec, &IdentifyConfig::new(PlantPreset::Quanser)).unwrap();
    let (_, fit) = resimulate(&s, &id.params, &rec).unwrap();
    eprintln!("closed loop {fit:?}, segments {:?}", id.fit);
    assert!(fit.nrmse[0] < 0.05 && fit.nrmse[1] < 0.05, "{fit:?}");
}

#[test]
fn the_closed_loop_refinement_is_used_when_asked_for_and_recovers_within_tolerance() {
    let mut cfg = IdentifyConfig::new(PlantPreset::Quanser);
    cfg.closed_loop = true;
    for seed in [1, 2, 3] {
        let (rec, id, truth) = identified_as(seed, &cfg, Refinement::ClosedLoop);
        assert!(
            id.refinement_note.contains("pd-gravity"),
            "{}",
            id.refinement_note
        );
        let sim = id.simulated_closed_loop.as_ref().unwrap();
        assert_eq!(sim[0].len(), rec.len());
        assert!(
            id.fit.nrmse[0] < 0.01 && id.fit.nrmse[1] < 0.01,
            "{:?}",
            id.fit
        );
        for (i, e) in id.estimates.iter().enumerate() {
            let t = get(&truth, i);
            let rel = (e.value - t).abs() / t.abs();
            let seg = (e.open_loop_segments - t).abs() / t.abs();
            eprintln!(
                "seed {seed} {}: closed loop {rel:.2e} ({:.2} sigma), segments {seg:.2e}",
                e.name,
                (e.value - t).abs() / e.std_error
            );
            assert_within_tolerance(seed, i, e, t);
        }
    }
}

/// [`identify_with`] on `rec` with `scenario`, asserting that it refines on the open-loop
/// segments and says `why` in its note.
fn identify_on_segments(
    rec: &Record,
    cfg: &IdentifyConfig,
    scenario: Option<&Scenario>,
    why: &str,
) -> Identification {
    let id = identify_with(rec, cfg, scenario).unwrap();
    assert_eq!(id.refinement, Refinement::OpenLoopSegments);
    assert!(id.refinement_note.contains(why), "{}", id.refinement_note);
    id
}

#[test]
fn the_refinement_falls_back_to_the_segments_and_says_why() {
    let (rec, s, _) = synthetic(1, 20.0, &[]);
    let mut cfg = IdentifyConfig::new(PlantPreset::Quanser);
    // the bias correction switched off
    cfg.bias_replicates = 0;
    let id = identify_on_segments(&rec, &cfg, Some(&s), "off");
    assert!(id.simulated_closed_loop.is_none());
    assert_eq!(id.fit, id.segments_fit);
    assert_eq!(id.bias_replicates, 0);
    for e in &id.estimates {
        assert_eq!((e.value, e.bias_correction), (e.open_loop_segments, 0.0));
    }
    // an ideal sensor: the measurement error never reaches the voltages
    cfg.bias_replicates = 4;
    let mut ideal = s.clone();
    ideal.sensor.kind = helictl_control::sensor::SensorKind::Ideal;
    identify_on_segments(&rec, &cfg, Some(&ideal), "ideal sensor");
    cfg.closed_loop = true;
    // no scenario (a plain CSV)
    let id = identify_on_segments(&rec, &cfg, None, "no scenario");
    for e in &id.estimates {
        assert_eq!(e.value, e.open_loop_segments);
    }
    // a scenario whose sample period is not the record's
    let mut other = s.clone();
    other.sim.sample_period = 0.002;
    let why = cl::prepare(&rec, &other).unwrap_err();
    assert!(why.contains("sample period"), "{why}");
    // an open-loop controller: the recorded voltages are the input
    let mut open = s.clone();
    open.controllers[0].spec = helictl_scenario::ControllerSpec::BuiltIn(
        helictl_core::controller::ControllerParams::OpenLoop(
            helictl_core::controller::OpenLoopParams::default(),
        ),
    );
    identify_on_segments(&rec, &cfg, Some(&open), "open loop");
}

#[test]
fn the_method_is_exact_on_exact_angles_and_the_j_f_bias_needs_the_encoder_in_the_loop() {
    // exact (unquantized) angles: every parameter back to rounding error, so neither the
    // filter, the interpolation nor the integrator biases the fit
    let (_, s, truth) = synthetic(1, 20.0, &[]);
    let r = run::run(&s, &s.controllers[0], None).unwrap();
    let id = identify(
        &Record::from_trace(&r.trace),
        &IdentifyConfig::new(PlantPreset::Quanser),
    )
    .unwrap();
    for (i, e) in id.estimates.iter().enumerate() {
        let t = get(&truth, i);
        assert!(
            (e.value - t).abs() < 1e-9 * t.abs(),
            "{}: {} vs {t}",
            e.name,
            e.value
        );
    }
    // quantized angles, with the encoder in the loop and with the controller fed the true
    // state: the J_f error over 4 seeds, its mean against the standard error of that mean
    let mean_error = |extra: &[&str]| {
        let (mut sum, mut se2) = (0.0, 0.0);
        for seed in [1, 2, 3, 4] {
            let (rec, _, truth) = synthetic(seed, 20.0, extra);
            let id = identify(&rec, &IdentifyConfig::new(PlantPreset::Quanser)).unwrap();
            let e = &id.estimates[0];
            sum += (e.value - truth.j_f) / truth.j_f / 4.0;
            se2 += (e.rel_std_error / 4.0).powi(2);
            eprintln!(
                "{extra:?} seed {seed}: J_f {:+.3e}",
                (e.value - truth.j_f) / truth.j_f
            );
        }
        (sum, se2.sqrt())
    };
    let (enc, enc_se) = mean_error(&[]);
    let (ideal, ideal_se) = mean_error(&["sensor.kind=ideal"]);
    eprintln!(
        "J_f mean error: encoder loop {enc:+.3e} (se {enc_se:.1e}), ideal {ideal:+.3e} (se {ideal_se:.1e})"
    );
    // the encoder loop's bias stands out of the noise; without it there is none to see
    assert!(enc > 3.0 * enc_se, "{enc} vs {enc_se}");
    assert!(ideal.abs() < 2.0 * ideal_se, "{ideal} vs {ideal_se}");
}

#[test]
fn the_bias_corrected_segments_recover_within_tolerance_and_3_sigma_without_the_j_f_bias() {
    // the default with the record's scenario known: the segments with their closed-loop
    // bias, estimated by re-simulating the record's closed loop, subtracted
    let cfg = IdentifyConfig::new(PlantPreset::Quanser);
    let (mut mean, mut se2, mut mean_before) = (0.0, 0.0, 0.0);
    let seeds = [1, 2, 3, 4];
    for seed in seeds {
        let (_, id, truth) = identified_as(seed, &cfg, Refinement::OpenLoopSegmentsBiasCorrected);
        assert_eq!(id.bias_replicates, 4);
        assert!(id.identifiability.yaw_identifiable);
        for (i, e) in id.estimates.iter().enumerate() {
            let t = get(&truth, i);
            eprintln!(
                "seed {seed} {}: corrected {:+.2e} ({:.2} sigma), segments {:+.2e}",
                e.name,
                (e.value - t) / t,
                (e.value - t).abs() / e.std_error,
                (e.open_loop_segments - t) / t
            );
            assert!((e.open_loop_segments - e.bias_correction - e.value).abs() < 1e-15);
            assert_within_tolerance(seed, i, e, t);
            assert_within_3_sigma(seed, e, t);
        }
        let e = &id.estimates[0];
        let n = seeds.len() as Real;
        mean += (e.value - truth.j_f) / truth.j_f / n;
        mean_before += (e.open_loop_segments - truth.j_f) / truth.j_f / n;
        se2 += (e.rel_std_error / n).powi(2);
    }
    let se = se2.sqrt();
    eprintln!("J_f mean error: corrected {mean:+.3e}, segments {mean_before:+.3e} (se {se:.1e})");
    // the segments' bias stands out of the noise; corrected, it does not
    assert!(mean_before > 3.0 * se / (1.0 + 1.0 / 4.0 as Real).sqrt());
    assert!(mean.abs() < 2.0 * se, "{mean} vs {se}");
}
