//! Closed-loop checks of the controllers on the nominal plant, integrated by RK4 at 1 kHz
//! inside the test (no simulator crate), with the paper-sim set-up of Sec. IV-A.

use helictl_core::Real;
use helictl_core::constraint::Constraint;
use helictl_core::controller::{
    AnyController, Controller, ControllerContext, ControllerParams, FiniteTimeParams,
    ProposedParams,
};
use helictl_core::plant::{PlantParams, State};
use helictl_core::quantizer::{ActuatorChain, QuantizerParams};
use helictl_core::reference::Reference;

struct Outcome {
    max_ratio: Real,
    rms_last_half: [Real; 2],
    max_abs_state: Real,
    violations: u64,
}

fn rk4(p: &PlantParams, x: [Real; 4], u: &helictl_core::Vec2, h: Real) -> [Real; 4] {
    let f = |x: [Real; 4]| p.derivative(&State::from_array(x), u);
    let add = |a: [Real; 4], b: [Real; 4], k: Real| [0, 1, 2, 3].map(|i| a[i] + k * b[i]);
    let k1 = f(x);
    let k2 = f(add(x, k1, h / 2.0));
    let k3 = f(add(x, k2, h / 2.0));
    let k4 = f(add(x, k3, h));
    [0, 1, 2, 3].map(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

fn run(params: ControllerParams, duration: Real) -> Outcome {
    let plant = PlantParams::paper();
    let constraint = Constraint::default();
    let ts = 1e-3;
    let ctx = ControllerContext {
        plant,
        constraint,
        sample_period: ts,
    };
    let mut ctrl = AnyController::new(&params, &ctx).unwrap();
    let mut act = ActuatorChain::new([24.0, 24.0], &QuantizerParams::default()).unwrap();
    let reference = Reference::default();
    let mut x = [0.01; 4];
    let n = (duration / ts).round() as usize;
    let (mut max_ratio, mut sq, mut cnt, mut max_abs) =
        (0.0 as Real, [0.0; 2], 0usize, 0.0 as Real);
    for k in 0..n {
        let t = k as Real * ts;
        let r = reference.sample(t);
        let y = State::from_array(x);
        let z1 = y.q1 - r.qd;
        max_ratio = max_ratio.max(z1.norm() / constraint.c(t));
        if t >= duration / 2.0 {
            sq[0] += z1[0] * z1[0];
            sq[1] += z1[1] * z1[1];
            cnt += 1;
        }
        let u = ctrl.step(t, &y, &r);
        let v = act.apply([u[0], u[1]]);
        let v = helictl_core::Vec2::new(v[0], v[1]);
        for _ in 0..4 {
            x = rk4(&plant, x, &v, ts / 4.0);
        }
        max_abs = x.iter().fold(max_abs, |m, v| m.max(v.abs()));
        assert!(
            x.iter().all(|v| v.is_finite()),
            "non-finite state at t = {t}"
        );
    }
    Outcome {
        max_ratio,
        rms_last_half: sq.map(|s| (s / cnt as Real).sqrt()),
        max_abs_state: max_abs,
        violations: ctrl.diagnostics().violations,
    }
}

#[test]
fn proposed_keeps_the_error_inside_c_and_converges() {
    let o = run(ControllerParams::Proposed(ProposedParams::default()), 20.0);
    eprintln!(
        "proposed: max ratio {} rms {:?} max state {}",
        o.max_ratio, o.rms_last_half, o.max_abs_state
    );
    assert!(o.max_ratio < 1.0, "‖z1‖/c reached {}", o.max_ratio);
    assert_eq!(o.violations, 0);
    for (axis, rms) in o.rms_last_half.iter().enumerate() {
        assert!(*rms < 1e-4, "axis {axis}: RMS over the last 10 s = {rms}");
    }
}

#[test]
fn finite_time_with_default_leakage_stays_bounded() {
    let o = run(
        ControllerParams::FiniteTime(FiniteTimeParams::default()),
        20.0,
    );
    eprintln!(
        "finite-time: max ratio {} rms {:?} max state {}",
        o.max_ratio, o.rms_last_half, o.max_abs_state
    );
    // measured: RMS 9.6e-6 / 1.2e-5 rad, largest state 0.34; the bounds are those of the
    // proposed law above (an order of magnitude over the result), so that a wrong term
    // which still keeps the loop bounded is caught
    assert!(o.max_abs_state < 0.5, "state grew to {}", o.max_abs_state);
    for (axis, rms) in o.rms_last_half.iter().enumerate() {
        assert!(*rms < 1e-4, "axis {axis}: RMS over the last 10 s = {rms}");
    }
}
