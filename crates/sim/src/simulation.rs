//! The sampled-data loop (SPEC §6).
//!
//! For k = 0, 1, …, N−1 with `t_k = k·Ts` computed from the integer k:
//!
//! 1. measure `y_k` from the true state `x_k` (ideal, or encoder angles and rates);
//! 2. sample the reference at `t_k`; the controller computes `u_cmd` from `(t_k, y_k, r_k)`
//!    and advances its adaptive states by Ts;
//! 3. the actuator chain gives `v_app = clamp(Q(clamp(u_cmd)))`, held over `[t_k, t_{k+1})`;
//! 4. the true plant is integrated over the period (RK4 with substeps, or Dormand–Prince
//!    restarted at `t_k` and landing exactly on `t_{k+1}`);
//! 5. sample k is recorded: `t_k`, `x_k`, the reference at `t_k`, `z1`, `c(t_k)`, `u_cmd` and
//!    `v_app`; observers see it. A non-finite controller output or state ends the run with
//!    [`Termination::NonFinite`], naming the time and the variable; what was recorded is kept.
//!
//! The loop owns no recording: [`Observer`]s do (a [`Recorder`], a progress bar, live
//! metrics), so one loop serves single runs, comparisons and sweeps.

use std::time::Instant;

use helictl_core::Real;
use helictl_core::Vec2;

use helictl_control::integrate::{IntegrateError, Integrator};
use helictl_control::path::ControlPath;
use helictl_control::trace::{Sample, Trace};
use helictl_control::uncertainty::TruePlant;

/// Names of the state components, for error messages.
pub const STATE_NAMES: [&str; 4] = ["theta", "psi", "theta_dot", "psi_dot"];

/// Why a run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum Termination {
    /// All samples were computed.
    Completed,
    /// A non-finite number appeared in `variable` at time `t`.
    NonFinite {
        /// Sample time at which it appeared (s).
        t: Real,
        /// The variable (`theta`, `psi_dot`, `u_cmd[0]`, …).
        variable: String,
    },
    /// A real-time run was stopped before its end (a signal, the safety supervisor, the
    /// rig); `cause` as in `summary.json` (`interrupted`, `safety:pitch`, …).
    Stopped {
        /// Sample time at which the stop began (s).
        t: Real,
        /// Why.
        cause: String,
    },
    /// The integrator failed (step size underflow, too many steps).
    Integrator {
        /// Sample time at which it failed (s).
        t: Real,
        /// The integrator's message.
        message: String,
    },
}

impl Termination {
    /// Whether the run computed every sample.
    pub fn is_complete(&self) -> bool {
        matches!(self, Termination::Completed)
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Completed => write!(f, "completed"),
            Termination::NonFinite { t, variable } => {
                write!(f, "non-finite value of {variable} at t = {t} s")
            }
            Termination::Stopped { t, cause } => write!(f, "stopped at t = {t} s: {cause}"),
            Termination::Integrator { t, message } => {
                write!(f, "integrator failed at t = {t} s: {message}")
            }
        }
    }
}

/// Receives every recorded sample (SPEC §6 step 5).
pub trait Observer {
    /// Called once per sample, in order.
    fn on_sample(&mut self, k: usize, sample: &Sample);
    /// Called once when the run ends.
    fn on_finish(&mut self, _termination: &Termination) {}
}

/// Keeps every sample in memory.
#[derive(Debug, Default)]
pub struct Recorder {
    /// The recorded trace.
    pub trace: Trace,
}

impl Recorder {
    /// A recorder with room for `capacity` samples.
    pub fn with_capacity(sample_period: Real, capacity: usize) -> Self {
        Recorder {
            trace: Trace {
                sample_period,
                samples: Vec::with_capacity(capacity),
            },
        }
    }
}

impl Observer for Recorder {
    fn on_sample(&mut self, _k: usize, s: &Sample) {
        self.trace.samples.push(*s);
    }
}

/// Live constraint bookkeeping: violations, first violation time and worst margin.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveMetrics {
    /// Samples with ‖z1‖ ≥ c.
    pub violations: u64,
    /// Time of the first violation.
    pub first_violation: Option<Real>,
    /// min over samples of c − ‖z1‖.
    pub min_margin: Real,
}

impl Default for LiveMetrics {
    fn default() -> Self {
        LiveMetrics {
            violations: 0,
            first_violation: None,
            min_margin: Real::INFINITY,
        }
    }
}

impl Observer for LiveMetrics {
    fn on_sample(&mut self, _k: usize, s: &Sample) {
        let margin = s.c - (s.z1[0] * s.z1[0] + s.z1[1] * s.z1[1]).sqrt();
        self.min_margin = self.min_margin.min(margin);
        if margin <= 0.0 {
            self.violations += 1;
            self.first_violation.get_or_insert(s.t);
        }
    }
}

/// Any number of observers as one.
pub struct Observers<'a>(pub Vec<&'a mut dyn Observer>);

impl Observer for Observers<'_> {
    fn on_sample(&mut self, k: usize, s: &Sample) {
        for o in self.0.iter_mut() {
            o.on_sample(k, s);
        }
    }
    fn on_finish(&mut self, t: &Termination) {
        for o in self.0.iter_mut() {
            o.on_finish(t);
        }
    }
}

/// What a finished run reports besides its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// Why it ended.
    pub termination: Termination,
    /// Samples computed.
    pub samples: usize,
    /// Wall-clock time of the loop (s).
    pub wall_time: Real,
    /// Right-hand-side evaluations of the integrator.
    pub rhs_evals: u64,
    /// Quantizer output switches per channel between consecutive recorded samples, `#{k ≥ 1 :
    /// q_k ≠ q_{k−1}}` (the step from the quantizer's initial 0 V to the first sample's
    /// level is not one): the definition of the trace's `switches` metric (SPEC §8).
    pub switches: [u64; 2],
    /// Violations counted by the controller itself (barrier clamp events).
    pub controller_violations: u64,
}

/// One closed-loop simulation, ready to run.
pub struct Simulation {
    /// The plant being integrated.
    pub plant: TruePlant,
    /// Sensor, reference, controller and actuator chain: the control path every driver
    /// shares.
    pub control: ControlPath,
    /// The integrator.
    pub integrator: Integrator,
    /// Sample period Ts (s).
    pub sample_period: Real,
    /// Number of samples N.
    pub samples: usize,
    /// Initial true state x_0.
    pub x0: [Real; 4],
    /// Most right-hand-side evaluations the run may take (the work budget,
    /// [`MAX_RHS_EVALS`](helictl_scenario::MAX_RHS_EVALS) from a scenario): once the
    /// integrator has used more, the run ends with [`Termination::Integrator`] at the sample
    /// reached. It bounds an adaptive integrator whose tolerances make every sample costly.
    pub rhs_budget: u64,
}

impl Simulation {
    /// Runs the loop of the module docs, feeding `observer`.
    pub fn run(&mut self, observer: &mut dyn Observer) -> RunReport {
        let start = Instant::now();
        let ts = self.sample_period;
        let mut x = self.x0;
        let mut rhs_evals = 0;
        let mut termination = Termination::Completed;
        let mut done = 0;
        // the quantizers' counts at the first sample: switches are counted from there on
        let mut first_switches = None;
        for k in 0..self.samples {
            let t = k as Real * ts;
            let (cmd, v) = match self.control.step_true(t, &x) {
                Ok(step) => step,
                Err(e) => {
                    termination = Termination::NonFinite {
                        t,
                        variable: e.variable(),
                    };
                    break;
                }
            };
            let (r, u) = (cmd.r, cmd.u_cmd);
            let diag = self.control.diagnostics();
            let sample = Sample {
                t,
                x,
                qd: [r.qd[0], r.qd[1]],
                z1: [x[0] - r.qd[0], x[1] - r.qd[1]],
                c: cmd.c,
                u_cmd: [u[0], u[1]],
                v_app: v,
                theta_hat_norm: diag.theta_hat_norm,
                delta_hat: diag.delta_hat,
            };
            observer.on_sample(k, &sample);
            if k == 0 {
                first_switches = Some(self.control.actuator.switches());
            }
            done = k + 1;
            let mut rhs = self.plant.with_input(&Vec2::new(v[0], v[1]));
            let t1 = (k + 1) as Real * ts;
            match self.integrator.advance(&mut rhs, t, t1, &mut x) {
                Ok(stats) => {
                    rhs_evals += stats.rhs_evals;
                    if rhs_evals > self.rhs_budget {
                        termination = Termination::Integrator {
                            t: t1,
                            message: format!(
                                "the run used {rhs_evals} right-hand-side evaluations by \
                                 t = {t1} s, more than its work budget of {} \
                                 (MAX_RHS_EVALS); loosen sim.rtol/sim.atol or shorten \
                                 sim.duration",
                                self.rhs_budget
                            ),
                        };
                        break;
                    }
                }
                Err(IntegrateError::NonFinite { t, index }) => {
                    termination = Termination::NonFinite {
                        t,
                        variable: STATE_NAMES[index.min(3)].to_string(),
                    };
                    break;
                }
                Err(e) => {
                    termination = Termination::Integrator {
                        t,
                        message: e.to_string(),
                    };
                    break;
                }
            }
        }
        observer.on_finish(&termination);
        let now = self.control.actuator.switches();
        let first = first_switches.unwrap_or(now);
        RunReport {
            termination,
            samples: done,
            wall_time: start.elapsed().as_secs_f64(),
            rhs_evals,
            switches: [now[0] - first[0], now[1] - first[1]],
            controller_violations: self.control.diagnostics().violations,
        }
    }
}

#[cfg(test)]
mod tests {
    use helictl_core::controller::{ControllerParams, OpenLoopParams, PdParams, ProposedParams};

    use super::*;
    use helictl_scenario::{ControllerEntry, Scenario};

    #[test]
    fn the_recorded_funnel_is_the_constraint_at_each_sample_for_every_controller_kind() {
        // A decaying funnel (c = 0.5 e^(−t) + 0.02), so c(t) takes an exponential per sample:
        // the trace records the controller's own value where it has one, and that must be
        // the constraint's c(t_k) to the bit, for every kind (open loop has none).
        let mut s = Scenario::load(
            "paper-sim",
            &[
                "sim.duration=0.5".into(),
                "constraint.k=0.5".into(),
                "constraint.rho=1.0".into(),
                "initial.q1=[0.1, -0.1]".into(),
            ],
        )
        .unwrap();
        let hover = s.controller_context().plant.hover_voltages();
        let extra = [
            ControllerParams::ProposedUnconstrained(ProposedParams::default()),
            ControllerParams::PdGravity(PdParams::default()),
            ControllerParams::OpenLoop(OpenLoopParams {
                voltage: [hover[0], hover[1]],
                ..Default::default()
            }),
        ];
        for params in extra {
            s.controllers.push(ControllerEntry {
                name: params.kind_name().to_string(),
                params,
            });
        }
        let kinds: Vec<&str> = s.controllers.iter().map(|e| e.params.kind_name()).collect();
        for kind in ControllerParams::KINDS {
            assert!(kinds.contains(&kind), "{kind} is not tested");
        }
        s.validate().unwrap();
        for entry in &s.controllers {
            let mut sim = crate::run::build(&s, entry).unwrap();
            let mut rec = Recorder::with_capacity(s.sim.sample_period, sim.samples);
            let report = sim.run(&mut rec);
            assert!(report.termination.is_complete(), "{}", entry.name);
            assert_eq!(rec.trace.samples.len(), 500);
            for (k, sample) in rec.trace.samples.iter().enumerate() {
                let want = s.constraint.c(k as Real * s.sim.sample_period);
                assert_eq!(
                    sample.c.to_bits(),
                    want.to_bits(),
                    "{} at k = {k}",
                    entry.name
                );
            }
            // the funnel narrows (0.52 → 0.5·e^(−0.499) + 0.02 ≈ 0.324)
            assert!(rec.trace.samples[499].c < 0.33 && rec.trace.samples[0].c == 0.52);
        }
    }
}
