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

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use helictl_core::Real;
use helictl_core::Vec2;

use helictl_control::integrate::{IntegrateError, Integrator};
use helictl_control::path::{CommandStage, ControlPath, StageChanges, Unchanged};
use helictl_control::trace::{Sample, Trace};
use helictl_control::uncertainty::TruePlant;

/// Names of the state components, for error messages.
pub const STATE_NAMES: [&str; 4] = ["theta", "psi", "theta_dot", "psi_dot"];

/// Why a run ended: the one end-of-run type of every driver (offline, flights, bindings).
pub use helictl_control::ending::Termination;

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
    /// How much the command stage changed the commands, for a stage that does
    /// ([`CommandStage::changes`]).
    pub stage_changes: Option<StageChanges>,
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
    /// Where the run is: the next sample, the state, the work done, how it ended.
    pub(crate) cursor: Cursor,
}

/// The progress of a [`Simulation`] between two [`step`](Simulation::step)s.
#[derive(Debug, Clone, Default)]
pub(crate) struct Cursor {
    /// The next sample index k.
    k: usize,
    /// The true state at `t_k` (`x0` before the first step).
    x: Option<[Real; 4]>,
    /// Right-hand-side evaluations so far.
    rhs_evals: u64,
    /// The quantizers' switch counts at the first sample: switches count from there on.
    first_switches: Option<[u64; 2]>,
    /// Why the run ended, once it has.
    end: Option<Termination>,
}

impl Simulation {
    /// One sample period (SPEC §6 steps 1–5): measures the true state at `t_k`, takes the
    /// control step, records sample k and advances the plant to `t_{k+1}` under the held
    /// voltages. `None` once the run has ended; [`termination`](Self::termination) then says
    /// why. A sample is returned even when the integration after it fails: it was computed.
    #[inline]
    pub fn step(&mut self) -> Option<Sample> {
        self.step_with(&mut Unchanged)
    }

    /// [`step`](Self::step) with `stage` between the controller and the actuator chain
    /// (as a flight's safety supervisor sits there): the command the actuator chain
    /// receives is `stage.apply(t, u)`.
    #[inline]
    pub fn step_with<S: CommandStage + ?Sized>(&mut self, stage: &mut S) -> Option<Sample> {
        if self.cursor.end.is_some() {
            return None;
        }
        let k = self.cursor.k;
        if k >= self.samples {
            self.cursor.end = Some(Termination::Completed);
            return None;
        }
        let ts = self.sample_period;
        let t = k as Real * ts;
        let x = *self.cursor.x.get_or_insert(self.x0);
        let y = self.control.measure_true(&x);
        let step = match self.control.step(t, &y, None, stage) {
            Ok(step) => step,
            Err(e) => {
                self.cursor.end = Some(e.into());
                return None;
            }
        };
        let sample = Sample::new(t, x, &step);
        if k == 0 {
            self.cursor.first_switches = Some(self.control.actuator.switches());
        }
        self.cursor.k = k + 1;
        let v = step.v_app();
        self.advance(t, (k + 1) as Real * ts, Vec2::new(v[0], v[1]));
        Some(sample)
    }

    /// Integrates the plant over `[t, t1]` under the held voltages `v`, within the work
    /// budget; a failure or an exhausted budget ends the run.
    #[inline]
    fn advance(&mut self, t: Real, t1: Real, v: Vec2) {
        let mut x = self.cursor.x.unwrap_or(self.x0);
        let mut rhs = self.plant.with_input(&v);
        let end = match self.integrator.advance(&mut rhs, t, t1, &mut x) {
            Ok(stats) => {
                self.cursor.rhs_evals += stats.rhs_evals;
                let used = self.cursor.rhs_evals;
                (used > self.rhs_budget).then(|| Termination::Integrator {
                    t: t1,
                    message: format!(
                        "the run used {used} right-hand-side evaluations by t = {t1} s, more \
                         than its work budget of {} (MAX_RHS_EVALS, and for dopri5 \
                         MAX_DOPRI5_EVALS_PER_SAMPLE per sample); loosen sim.rtol/sim.atol, \
                         smooth the true_plant.disturbance or use sim.integrator = \"rk4\"",
                        self.rhs_budget
                    ),
                })
            }
            Err(IntegrateError::NonFinite { t, index }) => Some(Termination::NonFinite {
                t,
                variable: STATE_NAMES[index.min(3)].to_string(),
            }),
            Err(e) => Some(Termination::Integrator {
                t,
                message: e.to_string(),
            }),
        };
        self.cursor.x = Some(x);
        self.cursor.end = end;
    }

    /// The true state at the next sample time (`x0` before the first step).
    pub fn state(&self) -> [Real; 4] {
        self.cursor.x.unwrap_or(self.x0)
    }

    /// Why the run ended, once [`step`](Self::step) has returned `None`.
    pub fn termination(&self) -> Option<&Termination> {
        self.cursor.end.as_ref()
    }

    /// Runs the loop of the module docs to its end, [`step`](Self::step) by step, feeding
    /// `observer`.
    pub fn run(&mut self, observer: &mut dyn Observer) -> RunReport {
        let never = AtomicBool::new(false);
        self.run_until(observer, &never)
            .expect("`never` is never set")
    }

    /// [`run`](Self::run), looking at `stop` after every sample (a relaxed load, nothing
    /// next to a sample's work, which with many substeps or a tight `dopri5` can reach
    /// milliseconds): once it is set the run is abandoned and `None` returned, without
    /// `on_finish`, since the run neither ended nor failed.
    pub fn run_until(
        &mut self,
        observer: &mut dyn Observer,
        stop: &AtomicBool,
    ) -> Option<RunReport> {
        self.run_staged(observer, stop, &mut Unchanged)
    }

    /// [`run_until`](Self::run_until), every sample taken with `stage`
    /// ([`step_with`](Self::step_with)).
    pub fn run_staged(
        &mut self,
        observer: &mut dyn Observer,
        stop: &AtomicBool,
        stage: &mut dyn CommandStage,
    ) -> Option<RunReport> {
        let start = Instant::now();
        while let Some(sample) = self.step_with(stage) {
            observer.on_sample(self.cursor.k - 1, &sample);
            if stop.load(Ordering::Relaxed) {
                return None;
            }
        }
        let termination = self.cursor.end.clone().unwrap_or(Termination::Completed);
        observer.on_finish(&termination);
        let now = self.control.actuator.switches();
        let first = self.cursor.first_switches.unwrap_or(now);
        Some(RunReport {
            termination,
            samples: self.cursor.k,
            wall_time: start.elapsed().as_secs_f64(),
            rhs_evals: self.cursor.rhs_evals,
            switches: [now[0] - first[0], now[1] - first[1]],
            controller_violations: self.control.diagnostics().violations,
            stage_changes: stage.changes(),
        })
    }
}

#[cfg(test)]
mod tests {
    use helictl_core::controller::{ControllerParams, OpenLoopParams, PdParams, ProposedParams};

    use super::*;
    use helictl_scenario::{ControllerEntry, Scenario};

    /// Sets `stop` at sample `at`; counts what it is handed.
    struct StopAt<'a> {
        at: usize,
        stop: &'a AtomicBool,
        seen: usize,
        finished: bool,
    }

    impl Observer for StopAt<'_> {
        fn on_sample(&mut self, k: usize, _: &Sample) {
            assert_eq!(k, self.seen);
            self.seen += 1;
            if k == self.at {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
        fn on_finish(&mut self, _: &Termination) {
            self.finished = true;
        }
    }

    #[test]
    fn a_run_told_to_stop_is_abandoned_at_the_next_sample_and_never_reports_an_end() {
        let mut s = Scenario::load("paper-sim", &["sim.duration=0.5".into()]).unwrap();
        s.select_controller("proposed").unwrap();
        s.validate().unwrap();
        let stop = AtomicBool::new(false);
        let mut sim = crate::run::build(&s, &s.controllers[0]).unwrap();
        let mut obs = StopAt {
            at: 7,
            stop: &stop,
            seen: 0,
            finished: false,
        };
        assert!(sim.run_until(&mut obs, &stop).is_none());
        assert_eq!(obs.seen, 8);
        assert!(!obs.finished, "an abandoned run has no end to report");
        // Not stopped, it is `run`: every sample, and the end.
        let never = AtomicBool::new(false);
        let mut sim = crate::run::build(&s, &s.controllers[0]).unwrap();
        let mut obs = StopAt {
            at: usize::MAX,
            stop: &never,
            seen: 0,
            finished: false,
        };
        let report = sim.run_until(&mut obs, &never).unwrap();
        assert_eq!((obs.seen, report.samples), (sim.samples, sim.samples));
        assert!(obs.finished);
        assert_eq!(report.termination, Termination::Completed);
    }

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
            s.controllers
                .push(ControllerEntry::built_in(params.kind_name(), params));
        }
        let kinds: Vec<&str> = s.controllers.iter().map(|e| e.kind_name()).collect();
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
