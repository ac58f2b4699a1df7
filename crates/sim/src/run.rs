//! One run of one controller of a (single-case) scenario: build the simulation, run it,
//! compute the metrics and the `summary.json` record.

use std::sync::atomic::AtomicBool;

use helictl_core::Real;
use helictl_core::controller::ControllerParams;
use serde::Serialize;

use crate::metrics::{self, Metrics, MetricsConfig};
use crate::simulation::{Observer, Observers, Recorder, RunReport, Simulation, Termination};
use helictl_control::path::{CommandStage, StageChanges, Unchanged};
use helictl_control::trace::Trace;
use helictl_scenario::{ControllerEntry, Scenario, ScenarioError};

/// `ε'` of Eq. 57 used when reporting the fixed-time bound.
pub const T_MAX_EPSILON: Real = 0.5;

/// The `summary.json` of one run (SPEC §8).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name (with `/case` for a case).
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Controller kind.
    pub kind: String,
    /// Whether every sample was computed.
    pub complete: bool,
    /// Why the run ended.
    pub termination: Termination,
    /// The metrics of SPEC §8.
    pub metrics: Metrics,
    /// Fixed-time bound T_max of Eq. 57 (proposed controllers; ε' = 0.5).
    pub fixed_time_bound: Option<Real>,
    /// Barrier clamps counted by the controller (‖z1‖ ≥ c at a control step).
    pub controller_violations: u64,
    /// Quantizer output switches per channel, counted by the quantizers between consecutive
    /// samples (`#{k ≥ 1 : q_k ≠ q_{k−1}}`, the definition of `metrics.*.switches`, which
    /// counts the same on the recorded `v_app`; the two differ only where the final ±v_max
    /// clamp hides a change of level).
    pub quantizer_switches: [u64; 2],
    /// Wall-clock time of the loop (s).
    pub wall_time: Real,
    /// Samples per wall-clock second.
    pub steps_per_second: Real,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: Real,
    /// Right-hand-side evaluations of the integrator.
    pub rhs_evals: u64,
    /// How much a safety supervisor between the controller and the actuator chain changed
    /// the commands (`helictl run --supervisor`); absent without one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supervisor: Option<StageChanges>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The recorded trace (empty when not kept).
    pub trace: Trace,
    /// The summary.
    pub summary: Summary,
}

/// Builds the simulation of controller `entry` in `scenario` (which must be validated and
/// have no cases left).
pub fn build(scenario: &Scenario, entry: &ControllerEntry) -> Result<Simulation, ScenarioError> {
    let control = scenario.control_path(entry)?;
    let integrator = scenario.integrator();
    let i = scenario.initial;
    Ok(Simulation {
        plant: scenario.true_plant(),
        control,
        integrator,
        sample_period: scenario.sim.sample_period,
        samples: scenario.sim.samples(),
        x0: [i.q1[0], i.q1[1], i.q2[0], i.q2[1]],
        rhs_budget: helictl_scenario::rhs_budget(&scenario.sim),
        cursor: Default::default(),
    })
}

/// The metrics settings of a scenario.
pub fn metrics_config(scenario: &Scenario) -> MetricsConfig {
    MetricsConfig {
        settle_band: scenario.metrics.settle_band,
        v_max: scenario.v_max(),
    }
}

/// Runs controller `entry` of `scenario`, feeding `extra` (e.g. a progress bar) as well.
/// The trace is always recorded (metrics are computed from it) and returned.
pub fn run(
    scenario: &Scenario,
    entry: &ControllerEntry,
    extra: Option<&mut dyn Observer>,
) -> Result<RunResult, ScenarioError> {
    let never = AtomicBool::new(false);
    let result = run_until(scenario, entry, extra, &never)?;
    Ok(result.expect("`never` is never set"))
}

/// [`run`], abandoned when `stop` is set (it is looked at after every sample, see
/// [`Simulation::run_until`]): `Ok(None)` then.
pub fn run_until(
    scenario: &Scenario,
    entry: &ControllerEntry,
    extra: Option<&mut dyn Observer>,
    stop: &AtomicBool,
) -> Result<Option<RunResult>, ScenarioError> {
    run_staged(scenario, entry, extra, stop, &mut Unchanged)
}

/// [`run_until`] with `stage` between the controller and the actuator chain at every sample
/// ([`Simulation::step_with`]): a flight's safety supervisor offline, for instance.
pub fn run_staged(
    scenario: &Scenario,
    entry: &ControllerEntry,
    extra: Option<&mut dyn Observer>,
    stop: &AtomicBool,
    stage: &mut dyn CommandStage,
) -> Result<Option<RunResult>, ScenarioError> {
    let mut sim = build(scenario, entry)?;
    let mut rec = Recorder::with_capacity(scenario.sim.sample_period, sim.samples);
    let mut obs: Vec<&mut dyn Observer> = vec![&mut rec];
    if let Some(e) = extra {
        obs.push(e);
    }
    let Some(report) = sim.run_staged(&mut Observers(obs), stop, stage) else {
        return Ok(None);
    };
    let summary = summarize(scenario, entry, &rec.trace, &report);
    Ok(Some(RunResult {
        trace: rec.trace,
        summary,
    }))
}

/// The summary of a recorded run.
pub fn summarize(
    scenario: &Scenario,
    entry: &ControllerEntry,
    trace: &Trace,
    report: &RunReport,
) -> Summary {
    let m = metrics::compute(trace, &metrics_config(scenario));
    let fixed_time_bound = match entry.params() {
        Some(ControllerParams::Proposed(p) | ControllerParams::ProposedUnconstrained(p)) => {
            Some(p.fixed_time_bound(T_MAX_EPSILON))
        }
        _ => None,
    };
    let wall = report.wall_time.max(1e-9);
    Summary {
        scenario: scenario.name.clone(),
        controller: entry.name.clone(),
        kind: entry.kind_name().to_string(),
        complete: report.termination.is_complete(),
        termination: report.termination.clone(),
        metrics: m,
        fixed_time_bound,
        controller_violations: report.controller_violations,
        quantizer_switches: report.switches,
        wall_time: report.wall_time,
        steps_per_second: report.samples as Real / wall,
        real_time_factor: report.samples as Real * scenario.sim.sample_period / wall,
        rhs_evals: report.rhs_evals,
        supervisor: report.stage_changes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn applied_energy_is_bounded_when_the_command_saturates() {
        // paper-exp's constrained controller saturates nearly all the time (its constraint is
        // infeasible there, docs/claims.md claim 6a): its command energy is far above what the
        // motor can receive, the applied-voltage energy stays within v_max²·T.
        let s = Scenario::load("paper-exp", &["sim.duration=2".to_string()]).unwrap();
        let entry = s.controllers.iter().find(|c| c.name == "proposed").unwrap();
        let r = run(&s, entry, None).unwrap();
        let m = &r.summary.metrics;
        let t = m.duration;
        for (i, a) in [&m.theta, &m.psi].into_iter().enumerate() {
            let bound = s.v_max()[i].powi(2) * t;
            assert!(
                a.saturated_fraction > 0.5,
                "axis {i}: {}",
                a.saturated_fraction
            );
            assert!(
                a.command_energy > bound,
                "axis {i}: {} vs {bound}",
                a.command_energy
            );
            assert!(
                a.control_energy <= bound,
                "axis {i}: {} > {bound}",
                a.control_energy
            );
            assert!(a.control_energy > 0.0);
            let applied: Real = r.trace.samples.iter().map(|x| x.v_app[i].powi(2)).sum();
            assert_eq!(a.control_energy, applied * s.sim.sample_period);
        }
    }

    #[test]
    fn an_adaptive_run_past_its_work_budget_stops_with_an_integrator_error() {
        let sets = [
            "sim.duration=0.5".to_string(),
            "sim.integrator=\"dopri5\"".into(),
        ];
        let s = Scenario::load("paper-sim", &sets).unwrap();
        let entry = s.controllers.iter().find(|c| c.name == "proposed").unwrap();
        struct Discard;
        impl Observer for Discard {
            fn on_sample(&mut self, _: usize, _: &helictl_control::trace::Sample) {}
            fn on_finish(&mut self, _: &Termination) {}
        }
        let mut sim = build(&s, entry).unwrap();
        let full = sim.run(&mut Discard).rhs_evals;
        assert!(full > 500, "{full}");
        let mut sim = build(&s, entry).unwrap();
        sim.rhs_budget = full / 2;
        let r = sim.run(&mut Discard);
        let Termination::Integrator { t, message } = &r.termination else {
            panic!("{:?}", r.termination)
        };
        assert!(message.contains("work budget"), "{message}");
        assert!(*t > 0.1 && *t < 0.5, "stopped at {t}");
        assert!(
            r.rhs_evals > full / 2 && r.rhs_evals < full,
            "{}",
            r.rhs_evals
        );
        assert_eq!(r.samples, (t / s.sim.sample_period).round() as usize);
    }

    #[test]
    fn switch_counts_have_one_definition() {
        // The quantizers' count and the trace's count of v_app changes agree (SPEC §8).
        for (scenario, controller) in [
            ("paper-sim", "proposed"),
            ("paper-sim", "pd"),
            ("paper-exp", "proposed"),
            ("paper-exp", "finite-time"),
        ] {
            let s = Scenario::load(scenario, &["sim.duration=2".to_string()]).unwrap();
            let entry = s.controllers.iter().find(|c| c.name == controller).unwrap();
            let r = run(&s, entry, None).unwrap();
            let m = &r.summary.metrics;
            assert!(m.theta.switches > 0, "{scenario}");
            assert_eq!(
                r.summary.quantizer_switches,
                [m.theta.switches, m.psi.switches],
                "{scenario}/{controller}"
            );
        }
    }
}
