//! paper-sim through the library: the proposed controller stays inside c, PD shows its
//! steady offset, every controller and both plant presets run. (The integrators' agreement
//! is pinned to fourth order in `paper_bounds.rs`.)

mod common;

use common::{load, run_named};
use helictl_core::controller::ControllerParams;
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run::{RunResult, run};

#[test]
fn proposed_stays_inside_c_with_zero_violations() {
    let s = load(&[]);
    let r = run_named(&s, "proposed");
    assert!(r.summary.complete);
    assert_eq!(r.trace.samples.len(), 20_000);
    assert_eq!(r.summary.metrics.violations, 0);
    assert_eq!(r.summary.controller_violations, 0);
    assert!(r.summary.metrics.min_margin > 0.0);
    for smp in &r.trace.samples {
        assert!(
            (smp.z1[0].powi(2) + smp.z1[1].powi(2)).sqrt() < smp.c,
            "t = {}",
            smp.t
        );
    }
}

#[test]
fn pd_as_printed_shows_a_steady_offset_that_gravity_compensation_removes() {
    let mut s = load(&[]);
    s.controllers.push(ControllerEntry::built_in(
        "pd-gravity",
        ControllerParams::PdGravity(Default::default()),
    ));
    let pd = run_named(&s, "pd");
    let pdg = run_named(&s, "pd-gravity");
    // without gravity compensation the pitch error settles around an offset of tenths of a
    // rad (mean over the last 5 s, i.e. with the sine's own error averaged out)
    let mean_pitch_error = |r: &RunResult| {
        let last = &r.trace.samples[r.trace.samples.len() - 5000..];
        last.iter().map(|x| x.z1[0]).sum::<f64>() / last.len() as f64
    };
    let (m_pd, m_pdg) = (mean_pitch_error(&pd), mean_pitch_error(&pdg));
    assert!(m_pd.abs() > 0.05, "PD mean pitch error {m_pd}");
    assert!(
        m_pdg.abs() < 0.2 * m_pd.abs(),
        "pd-gravity {m_pdg} vs pd {m_pd}"
    );
}

#[test]
fn every_controller_runs_on_both_plant_presets() {
    for preset in ["paper", "quanser"] {
        let mut s = load(&["sim.duration=2", &format!("plant.preset={preset}")]);
        s.actuator.v_max = None; // the preset's limits
        for (name, params) in [
            (
                "proposed-unconstrained",
                ControllerParams::ProposedUnconstrained(Default::default()),
            ),
            (
                "pd-gravity",
                ControllerParams::PdGravity(Default::default()),
            ),
            ("open-loop", ControllerParams::OpenLoop(Default::default())),
        ] {
            s.controllers.push(ControllerEntry::built_in(name, params));
        }
        s.validate().unwrap();
        for c in &s.controllers {
            let r = run(&s, c, None).unwrap();
            assert!(
                r.summary.complete,
                "{preset}/{}: {}",
                c.name, r.summary.termination
            );
            assert_eq!(r.trace.samples.len(), 2000);
            let vmax = s.v_max();
            for smp in &r.trace.samples {
                assert!(smp.v_app[0].abs() <= vmax[0] && smp.v_app[1].abs() <= vmax[1]);
            }
        }
    }
}

#[test]
fn encoder_sensor_quantizes_what_the_controller_sees() {
    // With the PD controller u = −Kp z1 − Kd ż1 and a constant reference, the controller's
    // input is a function of the measured angles: coarse encoders make u_cmd take few values.
    let s = load(&[
        "sim.duration=1",
        "sensor.kind=encoder",
        "sensor.counts_per_rev=[64, 64]",
        "reference={ kind = \"constant\", value = [0.0, 0.0] }",
        "initial.q1=[0.0, 0.0]",
        "initial.q2=[0.0, 0.0]",
    ]);
    let r = run_named(&s, "pd");
    let res = std::f64::consts::TAU / 64.0;
    // the true pitch falls under gravity; PD acts only once the encoder sees a count
    let first_move = r
        .trace
        .samples
        .iter()
        .position(|x| x.u_cmd[0] != 0.0)
        .unwrap();
    let theta = r.trace.samples[first_move].x[0];
    assert!(
        theta.abs() >= res / 2.0 - 1e-12,
        "PD reacted at θ = {theta} before one count ({res})"
    );
}

mod no_panic {
    use helictl_scenario::Scenario;
    use proptest::prelude::*;

    const KEYS: [&str; 12] = [
        "sim.duration",
        "sim.sample_period",
        "sim.substeps",
        "quantizer.epsilon",
        "quantizer.kind",
        "controller.proposed.nodes",
        "controller.proposed.centers",
        "initial.q1",
        "reference.kind",
        "constraint.h",
        "sensor.counts_per_rev",
        "true_plant.disturbance",
    ];

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Arbitrary text never panics the parser.
        #[test]
        fn arbitrary_text_is_an_error_or_a_scenario(text in "\\PC{0,200}") {
            if let Ok(s) = Scenario::from_toml(&text, "fuzz", &[]) {
                let _ = s.validate();
            }
        }

        /// Arbitrary override values on real keys are accepted or rejected, never a panic.
        #[test]
        fn arbitrary_overrides_never_panic(
            k in 0usize..12,
            v in prop_oneof![
                Just("nan".to_string()), Just("-inf".to_string()), Just("1e308".to_string()),
                Just("-1".to_string()), Just("0".to_string()), Just("[]".to_string()),
                Just("[1e-300, 2]".to_string()), Just("{ kind = \"noise\" }".to_string()),
                Just("\"grid\"".to_string()), "[a-z0-9.,\\[\\] ]{0,12}",
            ],
        ) {
            if let Ok(s) = Scenario::load("paper-sim", &[format!("{}={}", KEYS[k], v)])
                && s.validate().is_ok()
            {
                let _ = s.to_resolved_toml();
            }
        }
    }
}

#[test]
fn live_metrics_observer_agrees_with_the_summary() {
    use helictl_sim::simulation::{LiveMetrics, Observers, Recorder};
    let s = load(&["sim.duration=2", "initial.q1=[0.015, 0.013]"]);
    let pd = s.controllers.iter().find(|c| c.name == "pd").unwrap();
    let mut sim = helictl_sim::run::build(&s, pd).unwrap();
    let mut rec = Recorder::with_capacity(s.sim.sample_period, sim.samples);
    let mut live = LiveMetrics::default();
    sim.run(&mut Observers(vec![&mut rec, &mut live]));
    let m = helictl_sim::metrics::compute(&rec.trace, &helictl_sim::run::metrics_config(&s));
    assert!(m.violations > 0, "PD leaves c = 0.02 on paper-sim");
    assert_eq!(live.violations, m.violations);
    assert_eq!(live.first_violation, m.first_violation);
    assert!((live.min_margin - m.min_margin).abs() < 1e-15);
}

#[test]
fn building_an_unvalidated_scenario_names_the_full_field() {
    let s = Scenario::load("paper-sim", &["quantizer.epsilon=2".into()]).unwrap();
    let e = helictl_sim::run::build(&s, &s.controllers[0])
        .err()
        .unwrap();
    assert!(e.to_string().starts_with("quantizer.epsilon:"), "{e}");
    let s = Scenario::load("paper-sim", &["controller.pd.kp=[nan, 1]".into()]).unwrap();
    let pd = s.controllers.iter().find(|c| c.name == "pd").unwrap();
    let e = helictl_sim::run::build(&s, pd).err().unwrap();
    assert!(e.to_string().starts_with("controller.pd.kp:"), "{e}");
}
