//! The true plant: the nominal model with scaled parameters plus an additive disturbance
//! acceleration `d(t)` on q̇2 (SPEC §1, the ΔG/ΔH of Eq. 4). The controller never sees it.

use helictl_core::plant::{HeldAccel, PlantParams, PlantScale, State};
use helictl_core::{ParamError, Real, Vec2};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::integrate::Rhs;

/// Number of sinusoids that make up band-limited noise.
pub const NOISE_COMPONENTS: usize = 32;

/// Additive disturbance acceleration on `[θ̈, ψ̈]` (rad/s²), scenario key
/// `true_plant.disturbance`, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Disturbance {
    /// No disturbance.
    #[default]
    None,
    /// `d = value`.
    Constant {
        /// rad/s² per axis.
        value: [Real; 2],
    },
    /// `d_i = amplitude_i sin(omega t + phase_i)`; `phase = [0, π/2]` puts a cosine on yaw.
    Sine {
        /// rad/s² per axis.
        amplitude: [Real; 2],
        /// rad/s.
        omega: Real,
        /// rad per axis.
        #[serde(default)]
        phase: [Real; 2],
    },
    /// `d = value` for `t ≥ time`, 0 before.
    Step {
        /// Start time (s).
        time: Real,
        /// rad/s² per axis.
        value: [Real; 2],
    },
    /// Band-limited noise: a sum of [`NOISE_COMPONENTS`] sinusoids with frequencies drawn
    /// uniformly in (0, bandwidth_hz] and random phases (ChaCha8 seeded by `seed`), scaled
    /// so each axis has standard deviation `std`. Deterministic in t, so every integrator
    /// sees the same function.
    Noise {
        /// Standard deviation per axis (rad/s²).
        std: [Real; 2],
        /// Highest frequency (Hz).
        bandwidth_hz: Real,
        /// RNG seed.
        #[serde(default = "default_seed")]
        seed: u64,
    },
}

fn default_seed() -> u64 {
    1
}

impl Disturbance {
    /// Checks the numbers (finite; bandwidth > 0; std ≥ 0). Field names are relative to
    /// `true_plant.disturbance`.
    pub fn validate(&self) -> Result<(), ParamError> {
        let fin = |field: &'static str, v: Real| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ParamError::NonFinite { field, value: v })
            }
        };
        match self {
            Disturbance::None => {}
            Disturbance::Constant { value } => value.iter().try_for_each(|&v| fin("value", v))?,
            Disturbance::Sine {
                amplitude,
                omega,
                phase,
            } => {
                amplitude.iter().try_for_each(|&v| fin("amplitude", v))?;
                fin("omega", *omega)?;
                phase.iter().try_for_each(|&v| fin("phase", v))?;
            }
            Disturbance::Step { time, value } => {
                fin("time", *time)?;
                value.iter().try_for_each(|&v| fin("value", v))?;
            }
            Disturbance::Noise {
                std, bandwidth_hz, ..
            } => {
                for &s in std {
                    fin("std", s)?;
                    if s < 0.0 {
                        return Err(ParamError::OutOfRange {
                            field: "std",
                            value: s,
                            valid: ">= 0",
                        });
                    }
                }
                fin("bandwidth_hz", *bandwidth_hz)?;
                if *bandwidth_hz <= 0.0 {
                    return Err(ParamError::OutOfRange {
                        field: "bandwidth_hz",
                        value: *bandwidth_hz,
                        valid: "> 0",
                    });
                }
            }
        }
        Ok(())
    }
}

/// A disturbance ready to evaluate (noise components drawn once).
#[derive(Debug, Clone)]
pub struct DisturbanceSignal {
    spec: Disturbance,
    /// (angular frequency, phase θ, phase ψ) of each noise component.
    comps: Vec<(Real, Real, Real)>,
    gain: [Real; 2],
}

impl DisturbanceSignal {
    /// Prepares `spec` for evaluation.
    pub fn new(spec: &Disturbance) -> Self {
        let mut comps = Vec::new();
        let mut gain = [0.0; 2];
        if let Disturbance::Noise {
            std,
            bandwidth_hz,
            seed,
        } = spec
        {
            let mut rng = ChaCha8Rng::seed_from_u64(*seed);
            let two_pi = std::f64::consts::TAU;
            let unit = |rng: &mut ChaCha8Rng| (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
            for _ in 0..NOISE_COMPONENTS {
                let f = bandwidth_hz * (1.0 - unit(&mut rng)); // (0, bw]
                comps.push((two_pi * f, two_pi * unit(&mut rng), two_pi * unit(&mut rng)));
            }
            // each sinusoid has variance ½, so N of them scaled by std·sqrt(2/N) give std²
            let k = (2.0 / NOISE_COMPONENTS as Real).sqrt();
            gain = [std[0] * k, std[1] * k];
        }
        DisturbanceSignal {
            spec: spec.clone(),
            comps,
            gain,
        }
    }

    /// `d(t)` (rad/s²).
    #[inline]
    pub fn at(&self, t: Real) -> Vec2 {
        match &self.spec {
            Disturbance::None => Vec2::zeros(),
            Disturbance::Constant { value } => Vec2::new(value[0], value[1]),
            Disturbance::Sine {
                amplitude,
                omega,
                phase,
            } => Vec2::new(
                amplitude[0] * (omega * t + phase[0]).sin(),
                amplitude[1] * (omega * t + phase[1]).sin(),
            ),
            Disturbance::Step { time, value } => {
                if t >= *time {
                    Vec2::new(value[0], value[1])
                } else {
                    Vec2::zeros()
                }
            }
            Disturbance::Noise { .. } => {
                let mut d = Vec2::zeros();
                for &(w, p0, p1) in &self.comps {
                    d[0] += (w * t + p0).sin();
                    d[1] += (w * t + p1).sin();
                }
                Vec2::new(d[0] * self.gain[0], d[1] * self.gain[1])
            }
        }
    }
}

/// The plant the simulator integrates: scaled parameters and a disturbance.
#[derive(Debug, Clone)]
pub struct TruePlant {
    /// The true parameters (nominal × scale).
    pub params: PlantParams,
    /// The disturbance acceleration.
    pub disturbance: DisturbanceSignal,
}

impl TruePlant {
    /// The nominal parameters scaled by `scale`, with disturbance `d`.
    pub fn new(nominal: &PlantParams, scale: &PlantScale, d: &Disturbance) -> Self {
        TruePlant {
            params: nominal.scaled(scale),
            disturbance: DisturbanceSignal::new(d),
        }
    }

    /// `ẋ = [q2, G + H v + d(t)]` of the true plant (Eq. 4 with the uncertainty made
    /// explicit). Always inlined: the integrators evaluate it in a chain (see the
    /// [`Rhs`] impl of [`HeldPlant`], what an integrator over a held input should be given).
    #[inline(always)]
    pub fn derivative(&self, t: Real, x: &[Real; 4], v: &Vec2) -> [Real; 4] {
        self.with_input(v).derivative(t, x)
    }

    /// The right-hand side with the input `v` held (over a sample period): the
    /// state-independent terms formed once ([`PlantParams::with_input`]), then
    /// [`HeldPlant::derivative`] per evaluation, bitwise [`derivative`](Self::derivative).
    #[inline(always)]
    pub fn with_input(&self, v: &Vec2) -> HeldPlant<'_> {
        HeldPlant {
            accel: self.params.with_input(v),
            disturbance: &self.disturbance,
        }
    }
}

/// The true plant with its input held: [`TruePlant::with_input`].
#[derive(Debug, Clone, Copy)]
pub struct HeldPlant<'a> {
    accel: HeldAccel,
    disturbance: &'a DisturbanceSignal,
}

impl HeldPlant<'_> {
    /// `ẋ = [q2, G + H v + d(t)]` at `(t, x)` for the held `v`.
    #[inline(always)]
    pub fn derivative(&self, t: Real, x: &[Real; 4]) -> [Real; 4] {
        let a = self.accel.accel(&State::from_array(*x));
        let a = match self.disturbance.spec {
            Disturbance::None => a,
            _ => a + self.disturbance.at(t),
        };
        [x[2], x[3], a[0], a[1]]
    }
}

impl Rhs<4> for HeldPlant<'_> {
    // Inlined into the integrators' stages (a closure would not be): a call would pass the
    // state and its derivative through memory, on the chain of dependent evaluations that
    // bounds the integrator's speed.
    #[inline(always)]
    fn eval(&mut self, t: Real, x: &[Real; 4]) -> [Real; 4] {
        self.derivative(t, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_requested_spread_and_is_reproducible() {
        let spec = Disturbance::Noise {
            std: [0.2, 0.05],
            bandwidth_hz: 5.0,
            seed: 3,
        };
        let a = DisturbanceSignal::new(&spec);
        let b = DisturbanceSignal::new(&spec);
        let n = 200_000;
        let mut sq = [0.0; 2];
        for k in 0..n {
            let t = k as Real * 1e-2;
            let d = a.at(t);
            assert_eq!(d, b.at(t));
            sq[0] += d[0] * d[0];
            sq[1] += d[1] * d[1];
        }
        let std = sq.map(|s| (s / n as Real).sqrt());
        assert!((std[0] - 0.2).abs() < 0.03, "{std:?}");
        assert!((std[1] - 0.05).abs() < 0.008, "{std:?}");
    }

    #[test]
    fn scaled_plant_and_disturbance_enter_the_derivative() {
        let nominal = PlantParams::paper();
        let scale = PlantScale {
            m: 1.1,
            ..Default::default()
        };
        let p = TruePlant::new(
            &nominal,
            &scale,
            &Disturbance::Constant { value: [0.5, -0.5] },
        );
        let x = [0.0; 4];
        let v = Vec2::zeros();
        let d = p.derivative(0.0, &x, &v);
        let g = nominal.scaled(&scale).g_vec(&State::default());
        assert!((d[2] - (g[0] + 0.5)).abs() < 1e-15);
        assert!((d[3] - (g[1] - 0.5)).abs() < 1e-15);
    }
}
