//! paper-sim's results held to bounds that a broken law or integrator cannot meet: the
//! steady tracking error of both NN controllers (the measured values with a factor of about
//! three of headroom), and RK4 against Dormand–Prince to the accuracy that a fourth-order
//! method has at these step sizes.

mod common;

use common::load;
use helictl_control::integrate::{Dopri5, Rk4};
use helictl_control::uncertainty::{Disturbance, TruePlant};
use helictl_core::Real;
use helictl_core::plant::{PlantParams, PlantScale};
use helictl_scenario::Scenario;
use helictl_sim::run::RunResult;

/// The run of `s`'s controller `name`, which must complete.
fn run_named(s: &Scenario, name: &str) -> RunResult {
    let r = common::run_named(s, name);
    assert!(r.summary.complete, "{name}: {}", r.summary.termination);
    r
}

/// Over the last 10 s of paper-sim the finite-time baseline tracks to about 1e-5 rad RMS
/// (9.6e-6 pitch, 1.2e-5 yaw) and the proposed controller to about 2.5e-6 rad (README,
/// claim 3): a sign error in G, a lost term of either law or a wrong adaptive law leaves
/// errors orders of magnitude larger.
#[test]
fn both_nn_controllers_track_paper_sim_to_their_measured_steady_error() {
    let s = load(&[]);
    for (name, bound) in [("finite-time", 3e-5), ("proposed", 1e-5)] {
        let m = run_named(&s, name).summary.metrics;
        for (axis, a) in [("pitch", &m.theta), ("yaw", &m.psi)] {
            assert!(
                a.rms_last_half < bound,
                "{name} {axis}: RMS over the last half {:e} rad ≥ {bound:e}",
                a.rms_last_half
            );
        }
    }
}

/// Without the quantizer (whose switching would amplify any difference into a different
/// trajectory) the sampled loop is smooth between samples, and RK4 with 4 substeps of
/// 0.25 ms agrees with Dormand–Prince at rtol 1e-12 to ~1e-14 over 5 s. A method of order
/// two (a wrong RK4 weight) errs by about h²·|x⃛| per unit time, orders above the bound.
#[test]
fn rk4_and_dormand_prince_agree_to_fourth_order_accuracy() {
    let sets = ["sim.duration=5", "quantizer.kind=none"];
    let a = load(&sets);
    let b = load(&[
        sets[0],
        sets[1],
        "sim.integrator=dopri5",
        "sim.rtol=1e-12",
        "sim.atol=1e-14",
    ]);
    for name in ["proposed", "finite-time", "pd"] {
        let (ra, rb) = (run_named(&a, name), run_named(&b, name));
        assert_eq!(ra.trace.samples.len(), rb.trace.samples.len());
        let mut worst: Real = 0.0;
        for (x, y) in ra.trace.samples.iter().zip(&rb.trace.samples) {
            assert_eq!(x.t, y.t);
            for i in 0..4 {
                worst = worst.max((x.x[i] - y.x[i]).abs());
            }
        }
        assert!(worst < 1e-11, "{name}: largest state difference {worst:e}");
    }
}

/// The simulator's RK4 on the helicopter itself (Quanser parameters, whose friction makes
/// the dynamics fast enough for the error to show above rounding, with a disturbance so
/// that the stage times matter): halving the step divides the error by 2⁴.
#[test]
fn rk4_is_fourth_order_on_the_helicopter() {
    let plant = TruePlant::new(
        &PlantParams::quanser(),
        &PlantScale::default(),
        &Disturbance::Sine {
            amplitude: [3.0, -2.0],
            omega: 9.0,
            phase: [0.3, 0.0],
        },
    );
    let v = helictl_core::Vec2::new(14.0, -9.0);
    let x0 = [0.4, -0.3, 2.0, -1.5];
    let (t0, t1) = (0.0, 0.4);
    let mut exact = x0;
    let mut dp = Dopri5::new(1e-13, 1e-15);
    dp.advance(
        &mut |t, x: &[Real; 4]| plant.derivative(t, x, &v),
        t0,
        t1,
        &mut exact,
    )
    .unwrap();
    let error = |n: u32| {
        let mut x = x0;
        Rk4 { substeps: n }
            .advance(
                &mut |t, x: &[Real; 4]| plant.derivative(t, x, &v),
                t0,
                t1,
                &mut x,
            )
            .unwrap();
        (0..4).map(|i| (x[i] - exact[i]).abs()).fold(0.0, Real::max)
    };
    for n in [8, 16, 32] {
        let (e1, e2) = (error(n), error(2 * n));
        assert!(e2 > 1e-12, "n = {}: error {e2:e} is at rounding", 2 * n);
        let ratio = e1 / e2;
        assert!(
            (12.0..=20.0).contains(&ratio),
            "{n} → {} substeps: error {e1:e} → {e2:e}, ratio {ratio} not ≈ 16",
            2 * n
        );
    }
}
