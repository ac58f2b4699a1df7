//! SPEC §6's default of one RK4 step per sample period, kept justified: every shipped
//! scenario, every case and every controller, run with the default and with 8 substeps.
//! The traces must agree to 1e-9 rad. Where the sensor is the encoder, a difference at
//! round-off can move a quantized angle across a count and so change a quantizer switch;
//! there the run's metrics must agree to 1e-6 relative instead, with the same number of
//! constraint violations.

use helictl_scenario::{PRESETS, Scenario};
use helictl_sim::run::{RunResult, run};
use serde_json::Value;

const ANGLE_TOL: f64 = 1e-9;
const METRIC_TOL: f64 = 1e-6;

fn run_with(scenario: &Scenario, controller: &str, substeps: Option<u32>) -> RunResult {
    let mut s = scenario.clone();
    if let Some(n) = substeps {
        s.sim.substeps = n;
    }
    s.validate().unwrap();
    let entry = s.controllers.iter().find(|c| c.name == controller).unwrap();
    run(&s, entry, None).unwrap()
}

fn max_angle_difference(a: &RunResult, b: &RunResult) -> f64 {
    assert_eq!(a.trace.samples.len(), b.trace.samples.len());
    a.trace
        .samples
        .iter()
        .zip(&b.trace.samples)
        .map(|(p, q)| (p.x[0] - q.x[0]).abs().max((p.x[1] - q.x[1]).abs()))
        .fold(0.0, f64::max)
}

/// Every numeric leaf of two metrics objects, by path, must agree to `tol` relative.
fn assert_metrics_close(a: &Value, b: &Value, path: &str, tol: f64) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                assert_metrics_close(v, &y[k], &format!("{path}.{k}"), tol);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let rel = (x - y).abs() / x.abs().max(y.abs()).max(f64::MIN_POSITIVE);
            assert!(
                x == y || rel <= tol,
                "{path}: {x} vs {y} (relative {rel:e})"
            );
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

#[test]
fn one_substep_agrees_with_eight_on_every_shipped_scenario() {
    let mut compared = 0;
    for (name, _) in PRESETS {
        let base = Scenario::load(name, &[]).unwrap();
        assert_eq!(
            base.sim.substeps, 1,
            "{name}: the default is one step per period"
        );
        for (case, scenario) in base.expand_cases().unwrap() {
            for controller in scenario.controller_names() {
                let label = format!("{name}/{}/{controller}", case.as_deref().unwrap_or("-"));
                let one = run_with(&scenario, &controller, None);
                let eight = run_with(&scenario, &controller, Some(8));
                assert!(one.summary.complete && eight.summary.complete, "{label}");
                let d = max_angle_difference(&one, &eight);
                if d > ANGLE_TOL {
                    // Only a quantized measurement may amplify round-off this way.
                    assert_eq!(
                        scenario.sensor.kind,
                        helictl_control::sensor::SensorKind::Encoder,
                        "{label}: max |Δθ|, |Δψ| = {d:e} rad with an ideal sensor"
                    );
                    let (ma, mb) = (&one.summary.metrics, &eight.summary.metrics);
                    assert_eq!(ma.violations, mb.violations, "{label}: violations");
                    let (ja, jb) = (
                        serde_json::to_value(ma).unwrap(),
                        serde_json::to_value(mb).unwrap(),
                    );
                    assert_metrics_close(&ja, &jb, &label, METRIC_TOL);
                }
                compared += 1;
            }
        }
    }
    assert!(compared >= 15, "only {compared} runs compared");
}
