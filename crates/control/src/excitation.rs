//! `[excitation]`: a seeded dither added to the controller's command `u_cmd` before the
//! actuator chain (SPEC §2), so that a closed-loop record excites the plant of Eq. 1–7 in
//! every direction an identification needs (`helictl identify`). Without the section (or
//! with `kind = "none"`) the command is passed on unchanged, bit for bit.
//!
//! ```toml
//! [excitation]
//! kind = "prbs"              # "none" | "prbs" | "multisine"
//! amplitude = [2.0, 2.0]     # V per channel [V_f, V_d]
//! hold = 0.02                # prbs: s each level is held (the shortest switching interval)
//! seed = 1
//! start = 0.0                # s: no dither before this time
//! # multisine: f_min = 0.1, f_max = 5.0 (Hz), terms = 12 (per channel)
//! ```
//!
//! `prbs` is a random binary sequence: over `[j·hold, (j+1)·hold)` channel `i` holds
//! `±amplitude_i`, the sign a bit of a SplitMix64 hash of `(seed, i, j)`, so the dither is a
//! pure function of the sample time (no state, nothing to reset, the same in `run` and on a
//! rig). `multisine` is `Σ_j (A_i/√N) sin(2π f_j t + φ_ij)` with `2N` frequencies evenly
//! spaced over `[f_min, f_max]`, channel 0 taking the even-indexed ones and channel 1 the
//! odd-indexed ones (so the two inputs are uncorrelated), phases uniform from the same hash.

use helictl_core::Real;
use serde::{Deserialize, Serialize};

/// Most terms per channel of a `multisine` dither.
pub const MAX_DITHER_TERMS: u32 = 64;

/// `[excitation]` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ExcitationConfig {
    /// No dither.
    #[default]
    None,
    /// Random binary levels `±amplitude` held for `hold` seconds.
    Prbs {
        /// Level per channel `[V_f, V_d]` (V).
        amplitude: [Real; 2],
        /// Time each level is held (s).
        hold: Real,
        /// Seed of the sign sequence.
        #[serde(default = "default_seed")]
        seed: u64,
        /// No dither before this time (s).
        #[serde(default)]
        start: Real,
    },
    /// A sum of `terms` sines per channel over `[f_min, f_max]` Hz.
    Multisine {
        /// Amplitude per channel (V): each of the `terms` sines has `amplitude/√terms`.
        amplitude: [Real; 2],
        /// Lowest frequency (Hz).
        f_min: Real,
        /// Highest frequency (Hz).
        f_max: Real,
        /// Sines per channel.
        terms: u32,
        /// Seed of the phases.
        #[serde(default = "default_seed")]
        seed: u64,
        /// No dither before this time (s).
        #[serde(default)]
        start: Real,
    },
}

fn default_seed() -> u64 {
    1
}

/// SplitMix64 of `x`: a fast, well-mixed 64-bit hash.
fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The hash of `(seed, channel, index)`.
fn hash3(seed: u64, channel: u64, index: u64) -> u64 {
    splitmix64(splitmix64(splitmix64(seed) ^ channel) ^ index)
}

impl ExcitationConfig {
    /// Whether there is a dither at all.
    pub fn is_none(&self) -> bool {
        matches!(self, ExcitationConfig::None)
    }

    /// Amplitudes finite and `≥ 0`, `hold > 0`, `0 < f_min ≤ f_max` finite, `1 ≤ terms ≤ 64`,
    /// `start ≥ 0`; errors name the field as `excitation.FIELD`.
    pub fn validate(&self) -> Result<(), ExcitationError> {
        // `Ok` where `ok`, else the field's error with the message (formatted only then).
        let require = |ok: bool, field: &str, message: &dyn Fn() -> String| {
            if ok {
                Ok(())
            } else {
                Err(ExcitationError {
                    field: format!("excitation.{field}"),
                    message: message(),
                })
            }
        };
        let common = |a: &[Real; 2], s: Real| {
            require(
                a.iter().all(|x| x.is_finite() && *x >= 0.0),
                "amplitude",
                &|| format!("{a:?} is out of range: each must be finite and >= 0 (V)"),
            )?;
            require(s.is_finite() && s >= 0.0, "start", &|| {
                format!("{s} is out of range: must be finite and >= 0 (s)")
            })
        };
        match self {
            ExcitationConfig::None => Ok(()),
            ExcitationConfig::Prbs {
                amplitude,
                hold,
                start,
                ..
            } => {
                common(amplitude, *start)?;
                require(hold.is_finite() && *hold > 0.0, "hold", &|| {
                    format!("{hold} is out of range: must be finite and > 0 (s)")
                })
            }
            ExcitationConfig::Multisine {
                amplitude,
                f_min,
                f_max,
                terms,
                start,
                ..
            } => {
                common(amplitude, *start)?;
                require(f_min.is_finite() && *f_min > 0.0, "f_min", &|| {
                    format!("{f_min} is out of range: must be finite and > 0 (Hz)")
                })?;
                require(f_max.is_finite() && f_max >= f_min, "f_max", &|| {
                    format!("{f_max} is out of range: must be finite and >= f_min = {f_min}")
                })?;
                require((1..=MAX_DITHER_TERMS).contains(terms), "terms", &|| {
                    format!("{terms} is out of range: must be in 1..={MAX_DITHER_TERMS}")
                })
            }
        }
    }
}

/// An out-of-range `[excitation]` value: the field (`excitation.FIELD`) and what is valid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ExcitationError {
    /// The scenario path of the field, `excitation.FIELD`.
    pub field: String,
    /// The value and its valid range.
    pub message: String,
}

/// The dither signal of an [`ExcitationConfig`], ready to evaluate (phases and frequencies
/// computed once).
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    config: ExcitationConfig,
    /// Multisine terms per channel: `(amplitude, 2π f, phase)`.
    sines: [Vec<(Real, Real, Real)>; 2],
}

impl Excitation {
    /// The signal of `config` (which must be valid).
    pub fn new(config: &ExcitationConfig) -> Self {
        let mut sines = [Vec::new(), Vec::new()];
        if let ExcitationConfig::Multisine {
            amplitude,
            f_min,
            f_max,
            terms,
            seed,
            ..
        } = *config
        {
            let total = 2 * terms as usize;
            for (i, list) in sines.iter_mut().enumerate() {
                let a = amplitude[i] / (terms as Real).sqrt();
                for j in (i..total).step_by(2) {
                    let f = if total > 1 {
                        f_min + (f_max - f_min) * j as Real / (total - 1) as Real
                    } else {
                        f_min
                    };
                    let u = (hash3(seed, i as u64, j as u64) >> 11) as Real / (1u64 << 53) as Real;
                    list.push((a, std::f64::consts::TAU * f, std::f64::consts::TAU * u));
                }
            }
        }
        Excitation {
            config: *config,
            sines,
        }
    }

    /// Whether the dither is identically zero.
    #[inline]
    pub fn is_none(&self) -> bool {
        self.config.is_none()
    }

    /// The dither `[d_f, d_d]` (V) at sample time `t`.
    pub fn at(&self, t: Real) -> [Real; 2] {
        match self.config {
            ExcitationConfig::None => [0.0; 2],
            ExcitationConfig::Prbs {
                amplitude,
                hold,
                seed,
                start,
            } => {
                if t < start {
                    return [0.0; 2];
                }
                // a small guard so that t = j·hold computed as k·Ts lands in interval j
                let j = ((t - start) / hold + 1e-9).floor().max(0.0) as u64;
                let level = |i: usize| {
                    if hash3(seed, i as u64, j) & 1 == 1 {
                        amplitude[i]
                    } else {
                        -amplitude[i]
                    }
                };
                [level(0), level(1)]
            }
            ExcitationConfig::Multisine { start, .. } => {
                if t < start {
                    return [0.0; 2];
                }
                let mut d = [0.0; 2];
                for (di, list) in d.iter_mut().zip(&self.sines) {
                    *di = list.iter().map(|&(a, w, p)| a * (w * t + p).sin()).sum();
                }
                d
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prbs_holds_its_levels_and_is_seeded() {
        let c = ExcitationConfig::Prbs {
            amplitude: [2.0, 1.0],
            hold: 0.02,
            seed: 7,
            start: 0.0,
        };
        let e = Excitation::new(&c);
        // every sample is ±amplitude and constant within a hold interval
        for k in 0..2000 {
            let t = k as Real * 0.001;
            let d = e.at(t);
            assert!(d[0].abs() == 2.0 && d[1].abs() == 1.0);
            let j = k / 20;
            assert_eq!(d, e.at(j as Real * 0.02 + 0.0005), "k={k}");
        }
        // both signs appear about equally often, and the channels differ
        let n = 4000;
        let pos: usize = (0..n).filter(|&j| e.at(j as Real * 0.02)[0] > 0.0).count();
        assert!((pos as Real / n as Real - 0.5).abs() < 0.05, "{pos}");
        let same: usize = (0..n)
            .filter(|&j| {
                let d = e.at(j as Real * 0.02);
                (d[0] > 0.0) == (d[1] > 0.0)
            })
            .count();
        assert!((same as Real / n as Real - 0.5).abs() < 0.05, "{same}");
        let other = Excitation::new(&ExcitationConfig::Prbs {
            amplitude: [2.0, 1.0],
            hold: 0.02,
            seed: 8,
            start: 0.0,
        });
        assert!((0..100).any(|j| other.at(j as Real * 0.02) != e.at(j as Real * 0.02)));
    }

    #[test]
    fn multisine_has_the_stated_power_and_none_is_zero() {
        let c = ExcitationConfig::Multisine {
            amplitude: [1.0, 3.0],
            f_min: 0.5,
            f_max: 5.0,
            terms: 8,
            seed: 3,
            start: 0.0,
        };
        c.validate().unwrap();
        let e = Excitation::new(&c);
        // mean square over a long window: A²/2 (each of N terms has (A/√N)²/2)
        let (n, ts) = (200_000, 0.001);
        let mut ms = [0.0; 2];
        for k in 0..n {
            let d = e.at(k as Real * ts);
            ms[0] += d[0] * d[0] / n as Real;
            ms[1] += d[1] * d[1] / n as Real;
        }
        assert!((ms[0] - 0.5).abs() < 0.02, "{ms:?}");
        assert!((ms[1] - 4.5).abs() < 0.2, "{ms:?}");
        assert_eq!(Excitation::new(&ExcitationConfig::None).at(3.0), [0.0; 2]);
    }

    #[test]
    fn bad_values_name_the_field() {
        let prbs = |amplitude, hold| ExcitationConfig::Prbs {
            amplitude,
            hold,
            seed: 1,
            start: 0.0,
        };
        let inverted_band = ExcitationConfig::Multisine {
            amplitude: [1.0, 1.0],
            f_min: 2.0,
            f_max: 1.0,
            terms: 3,
            seed: 1,
            start: 0.0,
        };
        for (config, field) in [
            (prbs([1.0, Real::NAN], 0.02), "excitation.amplitude"),
            (prbs([1.0, 1.0], 0.0), "excitation.hold"),
            (inverted_band, "excitation.f_max"),
        ] {
            let e = config.validate().unwrap_err();
            assert!(e.to_string().contains(field), "{field}: {e}");
        }
    }
}
