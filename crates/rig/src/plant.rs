//! The simulated helicopter behind the virtual rigs: the scenario's true plant (Eq. 1–7
//! with `[true_plant]`'s scale factors and disturbance) integrated in wall-clock time over
//! whatever interval passed, with the voltages held in between (zero-order hold), inelastic
//! pitch end stops, and the scenario's encoder.
//!
//! The Quanser rig rests nose-down on its lower stop at −40.5°; the upper stop is taken at
//! +40.5°. An end stop is inelastic: the pitch angle is held at the stop and a rate into it
//! is zeroed, after every integration substep.

use helictl_control::integrate::{IntegrateError, Rk4};
use helictl_control::sensor::Encoder;
use helictl_control::uncertainty::TruePlant;
use helictl_core::{Real, Vec2};
use helictl_scenario::Scenario;

/// The Quanser rig's pitch end stops (rad): ±40.5°.
pub const PITCH_STOPS: [Real; 2] = [
    -40.5 * std::f64::consts::PI / 180.0,
    40.5 * std::f64::consts::PI / 180.0,
];

/// The plant of a virtual rig (see the module docs).
#[derive(Debug, Clone)]
pub struct VirtualPlant {
    plant: TruePlant,
    encoder: Encoder,
    /// `[θ, ψ, θ̇, ψ̇]` (rad, rad/s).
    pub x: [Real; 4],
    x0: [Real; 4],
    /// Simulated time (s) since the start.
    pub t: Real,
    /// The voltages held now (V).
    pub v: [Real; 2],
    /// Pitch end stops (rad).
    pub stops: [Real; 2],
    max_step: Real,
}

impl VirtualPlant {
    /// The true plant, initial state and encoder of a validated `scenario`, with substeps no
    /// longer than a quarter of its sample period (its RK4 step).
    pub fn new(scenario: &Scenario) -> Self {
        let x0 = scenario.initial.to_array();
        VirtualPlant {
            plant: scenario.true_plant(),
            encoder: Encoder::new(&scenario.sensor),
            x: x0,
            x0,
            t: 0.0,
            v: [0.0; 2],
            stops: PITCH_STOPS,
            max_step: scenario.sim.sample_period / Real::from(scenario.sim.substeps.max(1)),
        }
    }

    /// Back to the initial state at t = 0 with 0 V.
    pub fn reset(&mut self) {
        self.x = self.x0;
        self.t = 0.0;
        self.v = [0.0; 2];
        self.encoder.reset();
    }

    /// Whether pitch rests on a stop.
    pub fn at_stop(&self) -> bool {
        self.x[0] <= self.stops[0] || self.x[0] >= self.stops[1]
    }

    /// Integrates to time `t1` (s) with the held voltages; a `t1` in the past does nothing.
    pub fn advance_to(&mut self, t1: Real) -> Result<(), IntegrateError> {
        let span = t1 - self.t;
        if span.is_nan() || span <= 0.0 {
            return Ok(());
        }
        let n = (span / self.max_step).ceil().clamp(1.0, 1e6) as u32;
        let h = span / Real::from(n);
        let mut f = self.plant.with_input(&Vec2::new(self.v[0], self.v[1]));
        let rk4 = Rk4 { substeps: 1 };
        for i in 0..n {
            let ta = self.t + Real::from(i) * h;
            let tb = if i + 1 == n { t1 } else { ta + h };
            rk4.advance(&mut f, ta, tb, &mut self.x)?;
            if self.x[0] < self.stops[0] {
                self.x[0] = self.stops[0];
                self.x[2] = self.x[2].max(0.0);
            } else if self.x[0] > self.stops[1] {
                self.x[0] = self.stops[1];
                self.x[2] = self.x[2].min(0.0);
            }
        }
        self.t = t1;
        Ok(())
    }

    /// The encoder's counts of the present angles, saturated to `i32` as the wire carries
    /// them.
    pub fn counts(&mut self) -> [i32; 2] {
        let c = self.encoder.counts([self.x[0], self.x[1]]);
        c.map(|c| c.clamp(i32::MIN as i64, i32::MAX as i64) as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_voltage_the_helicopter_falls_onto_the_lower_stop_and_stays() {
        let s = Scenario::load("paper-exp", &[]).unwrap();
        let mut p = VirtualPlant::new(&s);
        p.advance_to(10.0).unwrap();
        assert_eq!(p.x[0], PITCH_STOPS[0]);
        assert_eq!(p.x[2], 0.0);
        assert!(p.at_stop());
    }

    #[test]
    fn one_long_interval_equals_many_short_ones() {
        let s = Scenario::load("paper-sim", &[]).unwrap();
        let (mut a, mut b) = (VirtualPlant::new(&s), VirtualPlant::new(&s));
        a.v = [1.0, -0.5];
        b.v = a.v;
        a.advance_to(0.01).unwrap();
        for k in 1..=10 {
            b.advance_to(k as Real * 0.001).unwrap();
        }
        for i in 0..4 {
            assert!((a.x[i] - b.x[i]).abs() < 1e-12, "{:?} {:?}", a.x, b.x);
        }
    }
}
