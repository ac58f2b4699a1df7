//! Building the shared control path and the simulated true plant from a scenario: the one
//! place where scenario sections become a [`ControlPath`] and a [`TruePlant`].

use helictl_control::excitation::Excitation;
use helictl_control::path::ControlPath;
use helictl_control::sensor::{EncoderModel, Sensor};
use helictl_control::uncertainty::TruePlant;
use helictl_core::controller::AnyController;
use helictl_core::quantizer::{ActuatorChain, LevelCodec};

use crate::{ControllerEntry, Scenario, ScenarioError};

impl Scenario {
    /// The control path (SPEC §6 steps 1–3) of controller `entry` of this validated
    /// single-case scenario: its sensor model, reference, controller, actuator chain, c(t)
    /// of Eq. 28 and dither.
    pub fn control_path(&self, entry: &ControllerEntry) -> Result<ControlPath, ScenarioError> {
        let scenario = self;
        let ctx = scenario.controller_context();
        let controller =
            Box::new(AnyController::new(&entry.params, &ctx).map_err(|e| {
                ScenarioError::from_param(&format!("controller.{}", entry.name), e)
            })?);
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
        let mut c = plain.control_path(&plain.controllers[0]).unwrap();
        let x = [0.01, 0.01, 0.01, 0.01];
        for k in 0..50 {
            let t = k as Real * 0.001;
            let (ca, _) = a.step_true(t, &x).unwrap();
            let (cb, _) = b.step_true(t, &x).unwrap();
            // the same controller output, plus the dither
            let d = b.excitation.at(t);
            assert_eq!(cb.u_cmd[0], ca.u_cmd[0] + d[0]);
            assert_eq!(cb.u_cmd[1], ca.u_cmd[1] + d[1]);
            assert!(d[0].abs() == 1.5 && d[1].abs() == 0.5);
            // without an excitation the three-call path and step_true agree bit for bit
            let y = c.measure_true(&x);
            let cc = c.command(t, &y).unwrap();
            let u = c.excite(t, [cc.u_cmd[0], cc.u_cmd[1]]);
            assert_eq!(u[0].to_bits(), ca.u_cmd[0].to_bits());
            assert_eq!(u[1].to_bits(), ca.u_cmd[1].to_bits());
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
                let e = p.command(0.0, &State::from_array(m)).unwrap_err();
                assert_eq!(e.variable(), format!("measurement[{i}]"), "{}", entry.name);
            }
            // The controller was not stepped: its first real step is the one of a fresh path.
            let y = State::from_array([0.01, 0.01, 0.0, 0.0]);
            let mut fresh = s.control_path(entry).unwrap();
            assert_eq!(p.command(0.0, &y).unwrap(), fresh.command(0.0, &y).unwrap());
        }
    }
}
