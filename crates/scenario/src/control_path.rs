//! Building the shared control path and the simulated true plant from a scenario: the one
//! place where scenario sections become a [`ControlPath`] and a [`TruePlant`].

use helictl_control::excitation::Excitation;
use helictl_control::integrate::{Dopri5, Integrator, Rk4};
use helictl_control::path::{ControlPath, LoopController};
use helictl_control::sensor::{EncoderModel, Sensor};
use helictl_control::uncertainty::TruePlant;
use helictl_core::controller::AnyController;
use helictl_core::quantizer::{ActuatorChain, LevelCodec};

use crate::{ControllerEntry, ControllerSpec, Scenario, ScenarioError};

impl Scenario {
    /// The control path (SPEC §6 steps 1–3) of controller `entry` of this validated
    /// single-case scenario: its sensor model, reference, controller, actuator chain, c(t)
    /// of Eq. 28 and dither.
    pub fn control_path(&self, entry: &ControllerEntry) -> Result<ControlPath, ScenarioError> {
        let scenario = self;
        let ctx = scenario.controller_context();
        let controller = match &entry.spec {
            ControllerSpec::BuiltIn(params) => {
                LoopController::BuiltIn(Box::new(AnyController::new(params, &ctx).map_err(
                    |e| ScenarioError::from_param(&format!("controller.{}", entry.name), e),
                )?))
            }
            ControllerSpec::Plugin(spec) => {
                let (c, label) = scenario.plugin_controller(&entry.name, spec)?;
                LoopController::custom(label, Box::new(c))
            }
            ControllerSpec::Custom(factory) => {
                let (controller, label) = scenario.custom_controller(&entry.name, factory)?;
                LoopController::Custom { label, controller }
            }
        };
        let actuator = ActuatorChain::new(scenario.v_max(), &scenario.quantizer).map_err(|e| {
            let section = if e.field() == "v_max" {
                "actuator"
            } else {
                "quantizer"
            };
            ScenarioError::from_param(section, e)
        })?;
        let ts = scenario.sim.sample_period;
        Ok(ControlPath {
            sensor: Sensor::new(&scenario.sensor, ts),
            encoder_model: EncoderModel::new(&scenario.sensor, ts),
            reference: scenario.reference.clone(),
            controller,
            actuator,
            constraint: scenario.constraint,
            codec: LevelCodec::new(&scenario.quantizer),
            sample_period: ts,
            excitation: Excitation::new(&scenario.excitation),
        })
    }

    /// The integrator of `[sim]`: RK4 with `sim.substeps` steps per sample period, or
    /// Dormand–Prince with `sim.rtol`/`sim.atol` (SPEC §6).
    pub fn integrator(&self) -> Integrator {
        match self.sim.integrator {
            crate::IntegratorKind::Rk4 => Integrator::Rk4(Rk4 {
                substeps: self.sim.substeps,
            }),
            crate::IntegratorKind::Dopri5 => {
                Integrator::Dopri5(Dopri5::new(self.sim.rtol, self.sim.atol))
            }
        }
    }

    /// The simulated true plant: the nominal model with `[true_plant]`'s scale factors and
    /// disturbance (SPEC §7).
    pub fn true_plant(&self) -> TruePlant {
        TruePlant::new(
            &self.plant.params(),
            &self.true_plant.scale,
            &self.true_plant.disturbance,
        )
    }
}

#[cfg(test)]
mod tests {
    use helictl_control::path::Unchanged;
    use helictl_core::Real;
    use helictl_core::plant::State;

    use crate::Scenario;

    #[test]
    fn the_dither_is_added_to_u_cmd_and_absent_means_the_same_bits() {
        let plain = Scenario::load("paper-sim", &[]).unwrap();
        let dithered = Scenario::load(
            "paper-sim",
            &["excitation={ kind = \"prbs\", amplitude = [1.5, 0.5], hold = 0.01 }".into()],
        )
        .unwrap();
        dithered.validate().unwrap();
        let mut a = plain.control_path(&plain.controllers[0]).unwrap();
        let mut b = dithered.control_path(&dithered.controllers[0]).unwrap();
        let x = [0.01, 0.01, 0.01, 0.01];
        let y = State::from_array(x);
        let signal = helictl_control::excitation::Excitation::new(&dithered.excitation);
        for k in 0..50 {
            let t = k as Real * 0.001;
            let sa = a.step(t, &y, None, &mut Unchanged).unwrap();
            let sb = b.step(t, &y, None, &mut Unchanged).unwrap();
            // the same controller output, plus the dither
            let d = signal.at(t);
            assert_eq!(sb.u_cmd()[0], sa.u_cmd()[0] + d[0]);
            assert_eq!(sb.u_cmd()[1], sa.u_cmd()[1] + d[1]);
            assert!(d[0].abs() == 1.5 && d[1].abs() == 0.5);
        }
    }

    #[test]
    fn a_non_finite_measurement_is_named_and_never_reaches_the_controller() {
        let s = Scenario::load("paper-sim", &[]).unwrap();
        for entry in &s.controllers {
            let mut p = s.control_path(entry).unwrap();
            for i in 0..4 {
                let mut m = [0.01, 0.01, 0.0, 0.0];
                m[i] = if i % 2 == 0 {
                    Real::NAN
                } else {
                    Real::INFINITY
                };
                let helictl_control::ending::StepError::NonFinite(e) = p
                    .step(0.25, &State::from_array(m), None, &mut Unchanged)
                    .unwrap_err()
                else {
                    panic!("a measurement is non-finite")
                };
                assert_eq!(e.variable, format!("measurement[{i}]"), "{}", entry.name);
                assert_eq!(e.t, 0.25);
                assert_eq!(
                    e.to_string(),
                    format!("non-finite value of measurement[{i}] at t = 0.25 s")
                );
            }
            // The controller was not stepped: its first real step is the one of a fresh path.
            let y = State::from_array([0.01, 0.01, 0.0, 0.0]);
            let mut fresh = s.control_path(entry).unwrap();
            assert_eq!(
                p.step(0.0, &y, None, &mut Unchanged).unwrap(),
                fresh.step(0.0, &y, None, &mut Unchanged).unwrap()
            );
        }
    }
}
