//! The quantizer's level set as integers: the actuator encoding of the networked level
//! channel (the paper's motivation for quantizing the input is the bandwidth of a networked
//! rig). The controller runs the quantizer of Eq. 8 and sends only the index of its output
//! level; the rig maps the index back with the same parameters and clamps it to its limit.
//!
//! | quantizer | index n | level |
//! |---|---|---|
//! | `hysteresis`, `hysteresis-literal` | loop index: 0, 2i−1, 2i | 0, u_i, u_i(1+ε), with u_i = u_min ζ^(1−i) |
//! | `logarithmic` | i | u_i (0 for n = 0) |
//! | `uniform` | k | k·Δ |
//!
//! A negative index is the negative level. [`LevelCodec::value`] computes a level with the
//! quantizer's own arithmetic, so the rig's voltage equals the controller's bit for bit
//! (level 0 is +0 V; the controller may hold −0 V there, an equal voltage).

use crate::Real;
use crate::quantizer::{Levels, QuantizerKind, QuantizerParams, UNIFORM_MAX_INDEX};

/// Integer indices of a quantizer's output levels (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelCodec(Codec);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Codec {
    /// The hysteresis loop's levels `0, u_1, u_1(1+ε), u_2, …` (Eq. 8).
    Loop(Levels),
    /// The logarithmic levels `0, u_1, u_2, …`.
    Logarithmic(Levels),
    /// Multiples of the uniform quantizer's step Δ.
    Uniform(Real),
    /// No level set (quantizer `none`): the level channel cannot carry it.
    None,
}

impl LevelCodec {
    /// The codec of quantizer `params` (which should be valid: see
    /// [`QuantizerParams::validate`]).
    pub fn new(params: &QuantizerParams) -> Self {
        LevelCodec(match params.kind {
            QuantizerKind::Hysteresis | QuantizerKind::HysteresisLiteral => {
                Codec::Loop(Levels::new(params.u_min, params.epsilon))
            }
            QuantizerKind::Logarithmic => {
                Codec::Logarithmic(Levels::new(params.u_min, params.epsilon))
            }
            QuantizerKind::Uniform => Codec::Uniform(params.step),
            QuantizerKind::None => Codec::None,
        })
    }

    /// Whether the quantizer has a level set the level channel can carry.
    pub fn has_levels(&self) -> bool {
        !matches!(self.0, Codec::None)
    }

    /// The level of signed index `n` (V), computed as the quantizer computes its output;
    /// `None` without a level set.
    pub fn value(&self, n: i64) -> Option<Real> {
        let m = n.unsigned_abs();
        let mag = match &self.0 {
            Codec::Loop(lv) => lv.value(m),
            Codec::Logarithmic(lv) => {
                if m == 0 {
                    0.0
                } else {
                    lv.u(m)
                }
            }
            Codec::Uniform(step) => return Some(step * n as Real),
            Codec::None => return None,
        };
        Some(if n < 0 { -mag } else { mag })
    }

    /// The signed index whose [`value`](Self::value) is `v`, exactly (bitwise up to the sign
    /// of zero); `None` when `v` is not a level.
    pub fn index_of(&self, v: Real) -> Option<i64> {
        if !v.is_finite() {
            return None;
        }
        if v == 0.0 {
            return self.has_levels().then_some(0);
        }
        let sign = if v < 0.0 { -1 } else { 1 };
        let a = v.abs();
        let candidates = |lv: &Levels, per_level: i64| -> Option<i64> {
            // a ≈ u_{i}, i − 1 = log_{1/ζ}(a / u_min); look around the estimate.
            // ln a − ln u_min: the quotient a/u_min overflows for a tiny u_min
            let x = (libm::log(a) - libm::log(lv.u_min)) / lv.ln_inv_zeta + 1.0;
            if !(x.is_finite() && x > -2.0 && x < 1e15) {
                return None;
            }
            let i0 = libm::floor(x) as i64;
            let lo = (per_level * (i0 - 2)).max(1);
            let hi = per_level * (i0 + 2);
            (lo..=hi).find(|&n| self.value(n) == Some(a))
        };
        let n = match &self.0 {
            Codec::Loop(lv) => candidates(lv, 2)?,
            Codec::Logarithmic(lv) => candidates(lv, 1)?,
            Codec::Uniform(step) => {
                let k = libm::round(a / step);
                if k.is_nan() || k.abs() > UNIFORM_MAX_INDEX as Real {
                    return None;
                }
                let k = k as i64;
                if step * k as Real == a {
                    k
                } else {
                    return None;
                }
            }
            Codec::None => return None,
        };
        Some(sign * n)
    }

    /// The largest |index| the quantizer can output for inputs with |u| ≤ `v_max` (the
    /// actuator chain saturates before quantizing): a level channel must be able to carry
    /// it. `None` without a level set.
    pub fn max_index(&self, v_max: Real) -> Option<u64> {
        // a NaN limit is no voltage at all, an infinite one the largest finite
        let v_max = if v_max.is_nan() {
            0.0
        } else {
            v_max.min(Real::MAX)
        };
        match &self.0 {
            // A walk down to v_max ends on level_down(v_max), at or above level_up(v_max),
            // where a rise ends; no input of magnitude ≤ v_max reaches a higher level.
            Codec::Loop(lv) => Some(lv.level_down(v_max)),
            Codec::Logarithmic(lv) => {
                // The smallest i ≥ 1 with u_i/(1+ε) ≥ v_max: (i−1) ln(1/ζ) ≥ ln(v_max(1+ε)/u_min),
                // estimated from logarithms and corrected level by level (a walk from i = 1
                // takes ~10¹² steps for ε near its lower end).
                let ok = |i: u64| lv.u(i) / (1.0 + lv.eps) >= v_max;
                let i = if v_max <= 0.0 {
                    1
                } else {
                    let x = (libm::log(v_max) + libm::log(1.0 + lv.eps) - libm::log(lv.u_min))
                        / lv.ln_inv_zeta
                        + 1.0;
                    let mut i = (libm::floor(x.clamp(1.0, (1u64 << 50) as Real)) as u64).max(1);
                    while i > 1 && ok(i - 1) {
                        i -= 1;
                    }
                    while !ok(i) {
                        i += 1;
                    }
                    i
                };
                Some(i)
            }
            Codec::Uniform(step) => {
                Some(libm::round(v_max / step).min(UNIFORM_MAX_INDEX as Real) as u64)
            }
            Codec::None => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quantizer::{ActuatorChain, AnyQuantizer, Quantizer};
    use proptest::prelude::*;

    proptest! {
        /// What the rig applies from the index equals what the controller's chain applied.
        #[test]
        fn index_round_trips_every_chain_output(
            us in proptest::collection::vec(-40.0f64..40.0, 1..200),
            kind in prop_oneof![
                Just(QuantizerKind::Hysteresis),
                Just(QuantizerKind::HysteresisLiteral),
                Just(QuantizerKind::Logarithmic),
                Just(QuantizerKind::Uniform),
            ],
            eps in 0.01f64..0.9,
            u_min in 0.001f64..1.0,
        ) {
            let p = QuantizerParams { kind, u_min, epsilon: eps, step: u_min };
            let v_max = 24.0;
            let codec = LevelCodec::new(&p);
            let mut chain = ActuatorChain::new([v_max, v_max], &p).unwrap();
            let max = codec.max_index(v_max).unwrap();
            for &u in &us {
                let v = chain.apply([u, -u]);
                let q = chain.quantizer_outputs();
                for i in 0..2 {
                    let n = codec.index_of(q[i]).expect("every output is a level");
                    prop_assert!(n.unsigned_abs() <= max, "index {} above max {}", n, max);
                    let back = codec.value(n).unwrap().clamp(-v_max, v_max);
                    prop_assert!(back == v[i], "u={} n={} {} vs {}", u, n, back, v[i]);
                    if v[i] != 0.0 {
                        prop_assert_eq!(back.to_bits(), v[i].to_bits());
                    }
                }
            }
        }
    }

    /// Regression: the logarithmic codec's largest index was found by a walk from level 1,
    /// about 7·10⁹ steps at ε = 1e-9 (`helictl fly --channel levels` and the rig server hung
    /// on a valid quantizer); it is now estimated from logarithms and corrected locally.
    #[test]
    fn logarithmic_max_index_at_the_smallest_epsilon_is_the_first_level_above_the_limit() {
        for (u_min, eps, v_max) in [
            (0.02, crate::quantizer::EPSILON_MIN, 24.0),
            (Real::MIN_POSITIVE, crate::quantizer::EPSILON_MIN, Real::MAX),
            (Real::MIN_POSITIVE, 0.5, 1e300),
            (0.02, 0.1, 24.0),
            (1e300, 0.3, 24.0),
        ] {
            let p = QuantizerParams {
                kind: QuantizerKind::Logarithmic,
                u_min,
                epsilon: eps,
                step: 1.0,
            };
            let codec = LevelCodec::new(&p);
            let i = codec.max_index(v_max).unwrap();
            let top = |i: u64| codec.value(i as i64).unwrap() / (1.0 + eps);
            assert!(top(i) >= v_max, "{u_min} {eps} {v_max}: {i}");
            assert!(i == 1 || top(i - 1) < v_max, "{u_min} {eps} {v_max}: {i}");
        }
        let codec = LevelCodec::new(&QuantizerParams::of_kind(QuantizerKind::Hysteresis));
        assert_eq!(codec.max_index(Real::NAN), Some(0));
        assert!(codec.max_index(Real::INFINITY).is_some());
    }

    #[test]
    fn non_levels_have_no_index() {
        let codec = LevelCodec::new(&QuantizerParams::of_kind(QuantizerKind::Hysteresis));
        assert_eq!(codec.index_of(0.021), None);
        assert_eq!(codec.index_of(f64::NAN), None);
        assert_eq!(codec.index_of(0.02), Some(1));
        assert_eq!(codec.index_of(codec.value(-2).unwrap()), Some(-2));
        assert_eq!(codec.value(-2), Some(-0.02 * 1.1));
        let none = LevelCodec::new(&QuantizerParams::of_kind(QuantizerKind::None));
        assert_eq!(none.index_of(1.0), None);
        assert_eq!(none.value(1), None);
        assert!(!none.has_levels());
    }

    #[test]
    fn loop_indices_follow_the_quantizer() {
        let p = QuantizerParams::of_kind(QuantizerKind::Hysteresis);
        let codec = LevelCodec::new(&p);
        let mut q = AnyQuantizer::new(&p, 0.0).unwrap();
        let mut last = 0;
        for k in 0..2000 {
            let u = 20.0 * k as Real / 2000.0;
            let v = q.quantize(u);
            let n = codec.index_of(v).unwrap();
            assert!(n >= last, "a monotone rise never lowers the index");
            last = n;
        }
        assert!(last > 10);
    }
}
