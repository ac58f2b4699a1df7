//! How accurate a scenario's integration step is (SPEC §6 step 4): a step-doubling estimate
//! of the global error of the plant's integration, for `helictl check`.
//!
//! The closed loop is run over its first second (or its whole duration, if shorter) with
//! the scenario's RK4 step `h = Ts / substeps`. The applied voltages it recorded are then
//! held again over each period while the true plant is integrated open loop from the same
//! start with half the step (`2 · substeps`). The two differ only by the integrator's
//! error, never by a controller's or a quantizer's reaction to it, so a quantizer switch
//! cannot turn a round-off into a false alarm. For a method of order p = 4 the error of
//! the coarse solution is `(x_h − x_{h/2}) · 2^p / (2^p − 1)` to leading order
//! (Richardson); the estimate is its largest angle component over the window.

use helictl_control::integrate::{Integrator, Rk4};
use helictl_core::{Real, Vec2};
use helictl_scenario::{ControllerEntry, IntegratorKind, Scenario, ScenarioError};

use crate::run;
use crate::simulation::Recorder;

/// The window of the estimate (s): the first second, where the transients are.
pub const WINDOW: Real = 1.0;

/// The largest integration error of the angles the default check accepts (rad).
pub const TOLERANCE: Real = 1e-9;

/// The step-doubling estimate of one controller's run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegrationError {
    /// Estimated largest global error of θ or ψ over the window (rad).
    pub angle: Real,
    /// The sample time at which it is largest (s).
    pub t: Real,
    /// The RK4 step the scenario integrates with, `Ts / substeps` (s).
    pub step: Real,
    /// The window the estimate covers (s).
    pub window: Real,
}

/// The step-doubling estimate of the integration error of controller `entry`'s run of a
/// validated single-case `scenario` over its first [`WINDOW`]. `None` for Dormand–Prince,
/// which controls its own error (`sim.rtol`, `sim.atol`), and for a run that ends before
/// its first period.
pub fn integration_error(
    scenario: &Scenario,
    entry: &ControllerEntry,
) -> Result<Option<IntegrationError>, ScenarioError> {
    if scenario.sim.integrator != IntegratorKind::Rk4 {
        return Ok(None);
    }
    let mut sim = run::build(scenario, entry)?;
    let ts = sim.sample_period;
    let window_samples = (WINDOW / ts).ceil() as usize + 1;
    sim.samples = sim.samples.min(window_samples);
    let mut rec = Recorder::with_capacity(ts, sim.samples);
    sim.run(&mut rec);
    let samples = &rec.trace.samples;
    if samples.len() < 2 {
        return Ok(None);
    }
    let substeps = scenario.sim.substeps;
    let mut fine = Integrator::Rk4(Rk4 {
        substeps: 2 * substeps,
    });
    let plant = scenario.true_plant();
    let mut x = sim.x0;
    let (mut worst, mut at) = (0.0, 0.0);
    // Sample k + 1's state came from sample k's voltage held over [t_k, t_{k+1}).
    for (k, pair) in samples.windows(2).enumerate() {
        let v = pair[0].v_app;
        let mut rhs = plant.with_input(&Vec2::new(v[0], v[1]));
        let (t0, t1) = (k as Real * ts, (k + 1) as Real * ts);
        if fine.advance(&mut rhs, t0, t1, &mut x).is_err() {
            break;
        }
        let coarse = pair[1].x;
        for i in 0..2 {
            let d = (coarse[i] - x[i]).abs();
            if d > worst {
                (worst, at) = (d, t1);
            }
        }
    }
    let richardson = 16.0 / 15.0;
    Ok(Some(IntegrationError {
        angle: worst * richardson,
        t: at,
        step: ts / Real::from(substeps),
        window: (samples.len() - 1) as Real * ts,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(sets: &[&str]) -> IntegrationError {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = Scenario::load("paper-sim", &sets).unwrap();
        s.validate().unwrap();
        let entry = s.controllers.iter().find(|c| c.name == "proposed").unwrap();
        integration_error(&s, entry).unwrap().unwrap()
    }

    #[test]
    fn the_default_step_is_far_inside_the_tolerance_and_a_coarse_one_is_not() {
        let default = estimate(&[]);
        assert!(default.angle < TOLERANCE * 1e-3, "{default:?}");
        assert_eq!(default.step, 0.001);
        // a 20 ms sample period with one RK4 step: the check must warn
        let coarse = estimate(&["sim.sample_period=0.02"]);
        assert!(coarse.angle > TOLERANCE, "{coarse:?}");
        assert!((coarse.window - 1.0).abs() < 1e-12, "{coarse:?}");
    }

    #[test]
    fn the_estimate_falls_as_h_to_the_fourth() {
        // The same 10 ms sample period with 1 and 2 substeps: a fourth-order method's
        // global error falls by about 2^4 = 16 when its step is halved.
        let one = estimate(&["sim.sample_period=0.01", "sim.substeps=1"]);
        let two = estimate(&["sim.sample_period=0.01", "sim.substeps=2"]);
        let ratio = one.angle / two.angle;
        assert!(
            (10.0..=24.0).contains(&ratio),
            "ratio {ratio}: {one:?} {two:?}"
        );
    }

    #[test]
    fn dopri5_is_not_estimated() {
        let s = Scenario::load("paper-sim", &["sim.integrator=\"dopri5\"".into()]).unwrap();
        assert_eq!(integration_error(&s, &s.controllers[0]).unwrap(), None);
    }
}
