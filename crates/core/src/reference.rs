//! Reference trajectories `q_d(t)` with analytic derivatives up to the third (SPEC §3).
//!
//! The controllers need `q̇_d` (Eq. 30), `q̈_d` (RBF input, Eq. 32, and α̇) and the third
//! derivative is offered for higher-order designs. Assumption 2 of the paper (q_d, q̇_d, q̈_d
//! bounded) holds for every kind here.

use crate::error::{ParamError, finite, non_negative, positive};
use crate::{Real, Vec2};

/// Most sine terms a `multisine` reference may hold.
pub const MAX_TERMS: usize = 16;

/// One reference sample at time t.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefSample {
    /// `q_d(t)` (rad).
    pub qd: Vec2,
    /// `q̇_d(t)` (rad/s).
    pub qd_dot: Vec2,
    /// `q̈_d(t)` (rad/s²).
    pub qd_ddot: Vec2,
    /// `q⃛_d(t)` (rad/s³).
    pub qd_dddot: Vec2,
}

impl RefSample {
    /// `[q_d(2), q̇_d(2), q̈_d(2)]`: the six numbers a controller's step receives across a
    /// foreign boundary (a C plugin's `step` in `include/helictl_plugin.h`, the C API's
    /// reference output, a Python controller's `ref`).
    pub fn to_array(&self) -> [Real; 6] {
        [
            self.qd[0],
            self.qd[1],
            self.qd_dot[0],
            self.qd_dot[1],
            self.qd_ddot[0],
            self.qd_ddot[1],
        ]
    }
}

/// One term `a sin(ω t + φ)` per axis of a multisine.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SineTerm {
    /// Amplitude per axis (rad).
    pub amplitude: [Real; 2],
    /// Angular frequency (rad/s), shared by both axes.
    pub omega: Real,
    /// Phase per axis (rad).
    #[cfg_attr(feature = "serde", serde(default))]
    pub phase: [Real; 2],
}

/// A reference trajectory (scenario section `[reference]`, tagged by `kind`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)
)]
#[allow(clippy::large_enum_variant)] // fixed capacity by design: no heap in no_std
pub enum Reference {
    /// `q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i)`; the paper's
    /// `[(π/18) sin t, (π/12) sin t]` by default.
    Sine {
        /// Amplitude per axis (rad).
        #[cfg_attr(feature = "serde", serde(default = "default_amplitude"))]
        amplitude: [Real; 2],
        /// Angular frequency per axis (rad/s).
        #[cfg_attr(feature = "serde", serde(default = "default_omega"))]
        omega: [Real; 2],
        /// Phase per axis (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        phase: [Real; 2],
        /// Offset per axis (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        offset: [Real; 2],
    },
    /// A constant set point.
    Constant {
        /// `q_d` (rad).
        value: [Real; 2],
    },
    /// A step from `initial` to `final` starting at `time`, smoothed over `rise` seconds by
    /// the degree-7 smoothstep `35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷`, so q_d has continuous first,
    /// second and third derivatives.
    Step {
        /// Value before the step (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        initial: [Real; 2],
        /// Value after the step (rad).
        #[cfg_attr(feature = "serde", serde(rename = "final"))]
        final_value: [Real; 2],
        /// Start of the step (s).
        #[cfg_attr(feature = "serde", serde(default))]
        time: Real,
        /// Duration of the smoothed transition (s), > 0.
        #[cfg_attr(feature = "serde", serde(default = "default_rise"))]
        rise: Real,
    },
    /// `offset + Σ_terms amplitude sin(ω t + phase)`.
    Multisine {
        /// The sine terms (at most [`MAX_TERMS`]).
        terms: heapless::Vec<SineTerm, MAX_TERMS>,
        /// Offset per axis (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        offset: [Real; 2],
    },
}

#[cfg(feature = "serde")]
fn default_amplitude() -> [Real; 2] {
    [core::f64::consts::PI / 18.0, core::f64::consts::PI / 12.0]
}
#[cfg(feature = "serde")]
fn default_omega() -> [Real; 2] {
    [1.0, 1.0]
}
#[cfg(feature = "serde")]
fn default_rise() -> Real {
    1.0
}

impl Default for Reference {
    /// The paper's reference `[(π/18) sin t, (π/12) sin t]`.
    fn default() -> Self {
        Reference::Sine {
            amplitude: [core::f64::consts::PI / 18.0, core::f64::consts::PI / 12.0],
            omega: [1.0, 1.0],
            phase: [0.0, 0.0],
            offset: [0.0, 0.0],
        }
    }
}

/// `a sin(ω t + φ)` and its first three derivatives.
#[inline]
fn sine(a: Real, w: Real, p: Real, t: Real) -> [Real; 4] {
    sine_from(a, w, crate::math::sincos(w * t + p))
}

/// [`sine`] from `(sin, cos)` of `ω t + φ`.
#[inline]
fn sine_from(a: Real, w: Real, (s, c): (Real, Real)) -> [Real; 4] {
    [a * s, a * w * c, -a * w * w * s, -a * w * w * w * c]
}

impl Reference {
    /// Checks that every number is finite, `rise > 0`, `time ≥ 0`, and a multisine has a term.
    pub fn validate(&self) -> Result<(), ParamError> {
        let fin2 = |f: &'static str, v: &[Real; 2]| -> Result<(), ParamError> {
            finite(f, v[0])?;
            finite(f, v[1]).map(|_| ())
        };
        match self {
            Reference::Sine {
                amplitude,
                omega,
                phase,
                offset,
            } => {
                fin2("amplitude", amplitude)?;
                fin2("omega", omega)?;
                fin2("phase", phase)?;
                fin2("offset", offset)?;
            }
            Reference::Constant { value } => fin2("value", value)?,
            Reference::Step {
                initial,
                final_value,
                time,
                rise,
            } => {
                fin2("initial", initial)?;
                fin2("final", final_value)?;
                non_negative("time", *time)?;
                positive("rise", *rise)?;
            }
            Reference::Multisine { terms, offset } => {
                if terms.is_empty() {
                    return Err(ParamError::BadCount {
                        field: "terms",
                        value: 0,
                        valid: "at least one term (at most 16)",
                    });
                }
                for term in terms {
                    fin2("terms.amplitude", &term.amplitude)?;
                    finite("terms.omega", term.omega)?;
                    fin2("terms.phase", &term.phase)?;
                }
                fin2("offset", offset)?;
            }
        }
        Ok(())
    }

    /// `q_d(t)` and its derivatives.
    #[allow(clippy::needless_range_loop)] // axes index several parallel arrays
    pub fn sample(&self, t: Real) -> RefSample {
        let mut d = [[0.0; 4]; 2];
        match self {
            Reference::Sine {
                amplitude,
                omega,
                phase,
                offset,
            } => {
                if omega[0] == omega[1] && phase[0] == phase[1] {
                    // the paper's reference: one sine and cosine serve both axes
                    let sc = crate::math::sincos(omega[0] * t + phase[0]);
                    for i in 0..2 {
                        d[i] = sine_from(amplitude[i], omega[i], sc);
                        d[i][0] += offset[i];
                    }
                } else {
                    for i in 0..2 {
                        d[i] = sine(amplitude[i], omega[i], phase[i], t);
                        d[i][0] += offset[i];
                    }
                }
            }
            Reference::Constant { value } => {
                d[0][0] = value[0];
                d[1][0] = value[1];
            }
            Reference::Step {
                initial,
                final_value,
                time,
                rise,
            } => {
                let tau = ((t - time) / rise).clamp(0.0, 1.0);
                let inside = t > *time && t < time + rise;
                let (t2, t3) = (tau * tau, tau * tau * tau);
                let s = t2 * t2 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3);
                let (s1, s2, s3) = if inside {
                    (
                        t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3) / rise,
                        t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3) / (rise * rise),
                        tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
                            / (rise * rise * rise),
                    )
                } else {
                    (0.0, 0.0, 0.0)
                };
                for i in 0..2 {
                    let dq = final_value[i] - initial[i];
                    d[i] = [initial[i] + dq * s, dq * s1, dq * s2, dq * s3];
                }
            }
            Reference::Multisine { terms, offset } => {
                for term in terms {
                    for i in 0..2 {
                        let s = sine(term.amplitude[i], term.omega, term.phase[i], t);
                        for k in 0..4 {
                            d[i][k] += s[k];
                        }
                    }
                }
                d[0][0] += offset[0];
                d[1][0] += offset[1];
            }
        }
        RefSample {
            qd: Vec2::new(d[0][0], d[1][0]),
            qd_dot: Vec2::new(d[0][1], d[1][1]),
            qd_ddot: Vec2::new(d[0][2], d[1][2]),
            qd_dddot: Vec2::new(d[0][3], d[1][3]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(r: &Reference, ts: &[Real]) {
        let h = 1e-5;
        for &t in ts {
            let (a, b, c) = (r.sample(t - h), r.sample(t), r.sample(t + h));
            let fd1 = (c.qd - a.qd) / (2.0 * h);
            let fd2 = (c.qd_dot - a.qd_dot) / (2.0 * h);
            let fd3 = (c.qd_ddot - a.qd_ddot) / (2.0 * h);
            assert!(
                (fd1 - b.qd_dot).norm() < 1e-6 * (1.0 + b.qd_dot.norm()),
                "t={t}"
            );
            assert!(
                (fd2 - b.qd_ddot).norm() < 1e-5 * (1.0 + b.qd_ddot.norm()),
                "t={t}"
            );
            assert!(
                (fd3 - b.qd_dddot).norm() < 1e-4 * (1.0 + b.qd_dddot.norm()),
                "t={t}"
            );
        }
    }

    #[test]
    fn every_kind_has_consistent_derivatives() {
        let ts = [0.1, 0.7, 1.3, 2.9, 5.0];
        check_derivatives(&Reference::default(), &ts);
        check_derivatives(
            &Reference::Step {
                initial: [0.0, 0.1],
                final_value: [0.2, -0.3],
                time: 0.5,
                rise: 2.0,
            },
            &ts,
        );
        let mut terms = heapless::Vec::new();
        terms
            .push(SineTerm {
                amplitude: [0.1, 0.2],
                omega: 1.5,
                phase: [0.3, 0.0],
            })
            .unwrap();
        terms
            .push(SineTerm {
                amplitude: [0.05, 0.01],
                omega: 4.0,
                phase: [0.0, 1.0],
            })
            .unwrap();
        check_derivatives(
            &Reference::Multisine {
                terms,
                offset: [0.1, 0.0],
            },
            &ts,
        );
        let c = Reference::Constant { value: [0.1, 0.2] }.sample(3.0);
        assert_eq!(c.qd, Vec2::new(0.1, 0.2));
        assert_eq!(c.qd_dot, Vec2::zeros());
    }

    /// `a sin(ω t + φ)` and its first three derivatives from libm's sine and cosine.
    fn sine_by_hand(a: Real, w: Real, p: Real, t: Real) -> [Real; 4] {
        let (s, c) = (libm::sin(w * t + p), libm::cos(w * t + p));
        [a * s, a * w * c, -a * w * w * s, -a * w * w * w * c]
    }

    /// A sine reference is `offset_i + a_i sin(ω_i t + φ_i)` with its analytic derivatives
    /// on each axis, whether the axes share ω and φ (one sine and cosine serve both) or
    /// not, with phases and offsets that are not 0.
    #[test]
    #[allow(clippy::needless_range_loop)] // axes index several parallel arrays
    fn a_sine_reference_is_its_formula_on_each_axis() {
        for (omega, phase) in [
            ([1.3, 1.3], [0.4, 0.4]),  // shared
            ([1.3, 0.7], [0.4, 0.4]),  // ω differs
            ([1.3, 1.3], [0.4, -1.1]), // φ differs
            ([0.5, 2.0], [0.0, 0.9]),  // both
        ] {
            let (amplitude, offset) = ([0.2, -0.35], [0.05, -0.1]);
            let r = Reference::Sine {
                amplitude,
                omega,
                phase,
                offset,
            };
            for t in [0.0, 0.37, 2.5, 11.0] {
                let got = r.sample(t);
                for i in 0..2 {
                    let mut want = sine_by_hand(amplitude[i], omega[i], phase[i], t);
                    want[0] += offset[i];
                    let have = [got.qd[i], got.qd_dot[i], got.qd_ddot[i], got.qd_dddot[i]];
                    for k in 0..4 {
                        assert!(
                            (have[k] - want[k]).abs() < 1e-15,
                            "ω {omega:?}, φ {phase:?}, t {t}, axis {i}, derivative {k}: {} vs {}",
                            have[k],
                            want[k]
                        );
                    }
                }
            }
        }
    }

    /// A multisine is its offset plus the sum of its terms, each with its derivatives.
    #[test]
    #[allow(clippy::needless_range_loop)] // axes index several parallel arrays
    fn a_multisine_is_the_sum_of_its_terms() {
        let terms: heapless::Vec<SineTerm, MAX_TERMS> = [
            SineTerm {
                amplitude: [0.1, 0.2],
                omega: 1.5,
                phase: [0.3, 0.0],
            },
            SineTerm {
                amplitude: [0.05, -0.01],
                omega: 4.0,
                phase: [0.0, 1.0],
            },
            SineTerm {
                amplitude: [0.02, 0.03],
                omega: 0.25,
                phase: [-2.0, 0.5],
            },
        ]
        .into_iter()
        .collect();
        let offset = [0.1, -0.2];
        let r = Reference::Multisine {
            terms: terms.clone(),
            offset,
        };
        for t in [0.0, 0.9, 7.3] {
            let got = r.sample(t);
            for i in 0..2 {
                let mut want = [offset[i], 0.0, 0.0, 0.0];
                for term in &terms {
                    let one = sine_by_hand(term.amplitude[i], term.omega, term.phase[i], t);
                    for k in 0..4 {
                        want[k] += one[k];
                    }
                }
                let have = [got.qd[i], got.qd_dot[i], got.qd_ddot[i], got.qd_dddot[i]];
                for k in 0..4 {
                    assert!(
                        (have[k] - want[k]).abs() < 1e-15,
                        "t {t}, axis {i}, derivative {k}"
                    );
                }
            }
        }
    }

    /// The smoothed step's derivatives scale with 1/rise, 1/rise², 1/rise³ (checked
    /// against finite differences at rises other than 2, where rise² = 2·rise), and are
    /// exactly 0 from `time + rise` on and up to `time`, including at `t = time + rise`
    /// computed in floating point, where `(t − time)/rise` rounds to just below 1.
    #[test]
    fn the_step_is_flat_outside_its_rise() {
        for (time, rise) in [(0.5, 0.8), (0.3, 0.6), (0.7, 0.1), (0.0, 3.0)] {
            let r = Reference::Step {
                initial: [0.1, 0.4],
                final_value: [-0.2, 0.9],
                time,
                rise,
            };
            let inside: [Real; 3] = core::array::from_fn(|k| time + rise * (0.2 + 0.3 * k as Real));
            check_derivatives(&r, &inside);
            for t in [time - 1.0, time, time + rise, time + rise + 1.0] {
                let s = r.sample(t);
                for v in [s.qd_dot, s.qd_ddot, s.qd_dddot] {
                    assert_eq!(v, Vec2::zeros(), "time {time}, rise {rise}, t = {t}");
                }
            }
        }
        // the rounding case above is real
        let (time, rise) = core::hint::black_box((0.3, 0.6));
        assert!((time + rise - time) / rise < 1.0);
    }

    #[test]
    fn paper_reference_values() {
        let s = Reference::default().sample(core::f64::consts::FRAC_PI_2);
        assert!((s.qd[0] - core::f64::consts::PI / 18.0).abs() < 1e-15);
        assert!((s.qd[1] - core::f64::consts::PI / 12.0).abs() < 1e-15);
    }

    #[test]
    fn step_reaches_its_final_value() {
        let r = Reference::Step {
            initial: [0.0, 0.0],
            final_value: [1.0, -1.0],
            time: 1.0,
            rise: 0.5,
        };
        assert_eq!(r.sample(0.5).qd, Vec2::zeros());
        assert_eq!(r.sample(2.0).qd, Vec2::new(1.0, -1.0));
        assert!((r.sample(1.25).qd[0] - 0.5).abs() < 1e-12);
        let bad = Reference::Step {
            initial: [0.0, 0.0],
            final_value: [1.0, -1.0],
            time: 1.0,
            rise: 0.0,
        };
        assert_eq!(bad.validate().unwrap_err().field(), "rise");
    }
}
