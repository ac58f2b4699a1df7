//! Sensors: the measurement `y_k` the controller sees at each sample (SPEC §6 step 1).
//!
//! `ideal` returns the true state. `encoder` models the Quanser rig: angles quantized to
//! `2π/counts_per_rev`, optional Gaussian angle noise (seeded ChaCha8), and rates from the
//! first-order filtered difference
//! `ω_k = a ω_{k−1} + (1 − a)(y_k − y_{k−1})/Ts`, `a = exp(−2π f_c Ts)`, started at
//! `y_{−1} = y_0`, `ω_{−1} = 0` (the rig starts at rest and has no earlier sample).

use helictl_core::plant::State;
use helictl_core::{ParamError, Real, Vec2};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Which sensor (scenario key `sensor.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SensorKind {
    /// The true state.
    #[default]
    Ideal,
    /// Quantized encoder angles with filtered-difference rates.
    Encoder,
}

/// Sensor settings (scenario section `[sensor]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Which sensor.
    pub kind: SensorKind,
    /// Encoder resolution per axis (counts per revolution), Quanser: [4096, 8192].
    pub counts_per_rev: [u32; 2],
    /// Cut-off of the rate filter (Hz).
    pub rate_cutoff_hz: Real,
    /// Standard deviation of additive angle noise before quantization (rad).
    pub noise_std: [Real; 2],
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            kind: SensorKind::Ideal,
            counts_per_rev: [4096, 8192],
            rate_cutoff_hz: 50.0,
            noise_std: [0.0, 0.0],
            seed: 1,
        }
    }
}

impl SensorConfig {
    /// counts ≥ 1, cut-off > 0 and finite, noise ≥ 0 (names relative to `[sensor]`).
    pub fn validate(&self) -> Result<(), ParamError> {
        for &c in &self.counts_per_rev {
            if c == 0 {
                return Err(ParamError::BadCount {
                    field: "counts_per_rev",
                    value: 0,
                    valid: ">= 1",
                });
            }
        }
        if !(self.rate_cutoff_hz.is_finite() && self.rate_cutoff_hz > 0.0) {
            return Err(ParamError::OutOfRange {
                field: "rate_cutoff_hz",
                value: self.rate_cutoff_hz,
                valid: "finite and > 0",
            });
        }
        for &s in &self.noise_std {
            if !(s.is_finite() && s >= 0.0) {
                return Err(ParamError::OutOfRange {
                    field: "noise_std",
                    value: s,
                    valid: "finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

/// The rig side of an encoder: the true angle (plus optional Gaussian noise, seeded
/// ChaCha8) rounded to whole counts, as the hardware reports it.
#[derive(Debug, Clone)]
pub struct Encoder {
    resolution: [Real; 2],
    noise_std: [Real; 2],
    seed: u64,
    rng: ChaCha8Rng,
}

impl Encoder {
    /// The encoder of `cfg` (`counts_per_rev`, `noise_std`, `seed`; the kind is ignored).
    pub fn new(cfg: &SensorConfig) -> Self {
        Encoder {
            resolution: resolution(cfg.counts_per_rev),
            noise_std: cfg.noise_std,
            seed: cfg.seed,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
        }
    }

    fn gaussian(&mut self) -> Real {
        // Box–Muller on two uniforms in (0, 1]
        let u1 = ((self.rng.next_u64() >> 11) + 1) as Real / (1u64 << 53) as Real;
        let u2 = (self.rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// The counts of true angles `q1 = [θ, ψ]`: `round((angle + noise) / resolution)`,
    /// saturated at the range of `i64` (a diverged state cannot overflow).
    pub fn counts(&mut self, q1: [Real; 2]) -> [i64; 2] {
        let mut c = [0; 2];
        for i in 0..2 {
            let mut angle = q1[i];
            if self.noise_std[i] > 0.0 {
                angle += self.noise_std[i] * self.gaussian();
            }
            c[i] = (angle / self.resolution[i]).round() as i64;
        }
        c
    }

    /// Restarts the noise sequence.
    pub fn reset(&mut self) {
        self.rng = ChaCha8Rng::seed_from_u64(self.seed);
    }
}

/// Angle resolution per axis (rad per count) of `counts_per_rev`.
pub fn resolution(counts_per_rev: [u32; 2]) -> [Real; 2] {
    counts_per_rev.map(|c| std::f64::consts::TAU / c as Real)
}

/// How a rig's encoders are mounted (a card whose counters are zeroed where the helicopter
/// rests, see [`EncoderModel::mount`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderMount {
    /// Counts per revolution of `[θ, ψ]`.
    pub counts_per_rev: [u32; 2],
    /// +1 where the counts grow with the angle, −1 where they fall.
    pub sign: [i8; 2],
    /// The angles at zero counts (rad).
    pub angle_at_zero: [Real; 2],
}

/// The controller side of an encoder: counts to angles, and rates by the filtered
/// difference of the module docs. The same code turns the simulated encoder's counts into
/// the measurement offline and a rig's counts into the measurement in real time.
#[derive(Debug, Clone)]
pub struct EncoderModel {
    resolution: [Real; 2],
    /// The angle at zero counts, once a rig has said how its encoders are mounted.
    angle_at_zero: Option<Vec2>,
    ts: Real,
    a: Real,
    prev: Option<Vec2>,
    rate: Vec2,
}

impl EncoderModel {
    /// The model of `cfg`'s encoder (`counts_per_rev`, `rate_cutoff_hz`) sampled every
    /// `sample_period` seconds.
    pub fn new(cfg: &SensorConfig, sample_period: Real) -> Self {
        EncoderModel {
            resolution: resolution(cfg.counts_per_rev),
            angle_at_zero: None,
            ts: sample_period,
            a: (-std::f64::consts::TAU * cfg.rate_cutoff_hz * sample_period).exp(),
            prev: None,
            rate: Vec2::zeros(),
        }
    }

    /// Angle resolution per axis (rad per count; negative on an axis whose encoder
    /// counts against the angle, see [`mount`](Self::mount)).
    pub fn resolution(&self) -> [Real; 2] {
        self.resolution
    }

    /// Takes a rig's encoders as they are mounted: from now on
    /// `angle = sign · 2π · counts / counts_per_rev + angle_at_zero` per axis. Without a
    /// mount the angle is `2π · counts / counts_per_rev` of the model's own
    /// `counts_per_rev`, as offline (the simulated encoders count from angle 0).
    pub fn mount(&mut self, m: &EncoderMount) {
        self.resolution =
            std::array::from_fn(|i| Real::from(m.sign[i]) * resolution(m.counts_per_rev)[i]);
        self.angle_at_zero = Some(Vec2::new(m.angle_at_zero[0], m.angle_at_zero[1]));
    }

    /// The measurement of `counts`, taken `periods ≥ 1` sample periods after the previous
    /// one (more than 1 when a rig's samples were lost): the difference is divided by the
    /// elapsed time and the filter advanced by `a^periods`, the exact discretization of
    /// the first-order filter over that time. `periods = 1` is the offline sensor.
    pub fn measure(&mut self, counts: [i64; 2], periods: u32) -> State {
        let mut q = Vec2::new(
            counts[0] as Real * self.resolution[0],
            counts[1] as Real * self.resolution[1],
        );
        if let Some(q0) = self.angle_at_zero {
            q += q0;
        }
        let prev = self.prev.unwrap_or(q);
        let (dt, a) = if periods <= 1 {
            (self.ts, self.a)
        } else {
            (
                self.ts * periods as Real,
                self.a.powi(periods.min(i32::MAX as u32) as i32),
            )
        };
        let raw = (q - prev) / dt;
        self.rate = self.rate * a + raw * (1.0 - a);
        self.prev = Some(q);
        State {
            q1: q,
            q2: self.rate,
        }
    }

    /// Forgets the history (as at construction).
    pub fn reset(&mut self) {
        self.prev = None;
        self.rate = Vec2::zeros();
    }
}

/// The offline sensor: the true state, or the simulated encoder read through the
/// [`EncoderModel`].
#[derive(Debug, Clone)]
// One sensor per run, built once and never moved in the loop: boxing the encoder would add
// an indirection to every measurement for nothing.
#[allow(clippy::large_enum_variant)]
pub enum Sensor {
    /// The true state.
    Ideal,
    /// Encoder counts of the true angles, measured by the encoder model.
    Encoder {
        /// The simulated hardware.
        encoder: Encoder,
        /// The controller's model of it.
        model: EncoderModel,
    },
}

impl Sensor {
    /// A sensor sampled every `sample_period` seconds.
    pub fn new(cfg: &SensorConfig, sample_period: Real) -> Self {
        match cfg.kind {
            SensorKind::Ideal => Sensor::Ideal,
            SensorKind::Encoder => Sensor::Encoder {
                encoder: Encoder::new(cfg),
                model: EncoderModel::new(cfg, sample_period),
            },
        }
    }

    /// The measurement of true state `x` at this sample.
    pub fn measure(&mut self, x: &[Real; 4]) -> State {
        match self {
            Sensor::Ideal => State::from_array(*x),
            Sensor::Encoder { encoder, model } => model.measure(encoder.counts([x[0], x[1]]), 1),
        }
    }

    /// Forgets the history (as at construction).
    pub fn reset(&mut self) {
        if let Sensor::Encoder { encoder, model } = self {
            encoder.reset();
            model.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_quantizes_angles_to_its_resolution() {
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            ..Default::default()
        };
        let mut s = Sensor::new(&cfg, 1e-3);
        let res = resolution(cfg.counts_per_rev);
        assert!((res[0] - std::f64::consts::TAU / 4096.0).abs() < 1e-18);
        for k in 0..1000 {
            let x = [
                0.3 * (k as Real * 0.01).sin(),
                -0.2 + k as Real * 1e-4,
                0.0,
                0.0,
            ];
            let y = s.measure(&x);
            for i in 0..2 {
                let counts = y.q1[i] / res[i];
                assert!((counts - counts.round()).abs() < 1e-9);
                assert!((y.q1[i] - x[i]).abs() <= res[i] / 2.0 + 1e-15);
            }
        }
    }

    #[test]
    fn encoder_rate_tracks_a_ramp() {
        // 0.5 rad/s is a third of a count per sample: single estimates ripple, their mean
        // over the last second must match the true rate.
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            rate_cutoff_hz: 20.0,
            ..Default::default()
        };
        let mut s = Sensor::new(&cfg, 1e-3);
        let mut mean = [0.0; 2];
        for k in 0..3000 {
            let t = k as Real * 1e-3;
            let y = s.measure(&[0.5 * t, -0.25 * t, 0.5, -0.25]);
            if k >= 2000 {
                mean[0] += y.q2[0] / 1000.0;
                mean[1] += y.q2[1] / 1000.0;
            }
        }
        assert!((mean[0] - 0.5).abs() < 0.01, "{mean:?}");
        assert!((mean[1] + 0.25).abs() < 0.01, "{mean:?}");
    }

    /// Each bound of `[sensor]`: a bad value is refused naming its field, a value on the
    /// valid side of the bound is kept.
    #[test]
    fn sensor_settings_are_checked_field_by_field() {
        let ok = SensorConfig {
            kind: SensorKind::Encoder,
            ..Default::default()
        };
        assert_eq!(ok.validate(), Ok(()));
        type Set = fn(&mut SensorConfig);
        let cases: [(&str, Set, bool); 15] = [
            ("counts_per_rev", |c| c.counts_per_rev = [0, 8192], false),
            ("counts_per_rev", |c| c.counts_per_rev = [4096, 0], false),
            ("counts_per_rev", |c| c.counts_per_rev = [1, 1], true),
            ("rate_cutoff_hz", |c| c.rate_cutoff_hz = 0.0, false),
            ("rate_cutoff_hz", |c| c.rate_cutoff_hz = -1.0, false),
            ("rate_cutoff_hz", |c| c.rate_cutoff_hz = Real::NAN, false),
            (
                "rate_cutoff_hz",
                |c| c.rate_cutoff_hz = Real::INFINITY,
                false,
            ),
            ("rate_cutoff_hz", |c| c.rate_cutoff_hz = 1e-300, true),
            ("rate_cutoff_hz", |c| c.rate_cutoff_hz = 5e3, true),
            ("noise_std", |c| c.noise_std = [-1e-9, 0.0], false),
            ("noise_std", |c| c.noise_std = [0.0, -1.0], false),
            ("noise_std", |c| c.noise_std = [Real::NAN, 0.0], false),
            ("noise_std", |c| c.noise_std = [0.0, Real::INFINITY], false),
            ("noise_std", |c| c.noise_std = [0.0, 0.0], true),
            ("noise_std", |c| c.noise_std = [0.01, 1.0], true),
        ];
        for (i, (field, set, good)) in cases.into_iter().enumerate() {
            let mut c = ok;
            set(&mut c);
            let r = c.validate();
            assert_eq!(r.is_ok(), good, "case {i} ({field}): {c:?}: {r:?}");
            if let Err(e) = r {
                assert_eq!(e.field(), field, "case {i}");
            }
        }
    }

    /// An encoder fine enough that its rounding is negligible, so what it reports minus the
    /// true angle is the noise.
    fn noise_samples(std: [Real; 2], n: usize) -> Vec<[Real; 2]> {
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            counts_per_rev: [u32::MAX; 2],
            noise_std: std,
            seed: 7,
            ..Default::default()
        };
        let mut e = Encoder::new(&cfg);
        let res = resolution(cfg.counts_per_rev);
        let q = [0.3, -1.2];
        (0..n)
            .map(|_| {
                let c = e.counts(q);
                [c[0] as Real * res[0] - q[0], c[1] as Real * res[1] - q[1]]
            })
            .collect()
    }

    /// The angle noise is zero-mean Gaussian with the standard deviation asked for, per
    /// axis, the two axes uncorrelated (n = 40 000: the bounds are about 4 standard errors).
    #[test]
    fn encoder_noise_is_gaussian_with_the_requested_spread() {
        let std = [0.01, 0.002];
        let n = 40_000;
        let s = noise_samples(std, n);
        let nf = n as Real;
        for i in 0..2 {
            let mean = s.iter().map(|v| v[i]).sum::<Real>() / nf;
            let sd = (s.iter().map(|v| (v[i] - mean).powi(2)).sum::<Real>() / nf).sqrt();
            assert!(
                mean.abs() < 4.0 * std[i] / nf.sqrt(),
                "axis {i}: mean {mean}"
            );
            assert!((sd / std[i] - 1.0).abs() < 0.015, "axis {i}: sd {sd}");
            // the shape: P(|n| < σ) = 0.6827, P(|n| < 2σ) = 0.9545, P(|n| < 3σ) = 0.9973
            for (k, p) in [(1.0, 0.6827), (2.0, 0.9545), (3.0, 0.9973)] {
                let f = s.iter().filter(|v| v[i].abs() < k * std[i]).count() as Real / nf;
                let se = (p * (1.0 - p) / nf).sqrt();
                assert!(
                    (f - p).abs() < 4.0 * se,
                    "axis {i}: P(|n| < {k}σ) = {f}, not {p}"
                );
            }
        }
        let corr = s.iter().map(|v| v[0] * v[1]).sum::<Real>() / nf / (std[0] * std[1]);
        assert!(corr.abs() < 4.0 / nf.sqrt(), "correlation {corr}");
    }

    /// The noise is reproducible from the seed: the Box–Muller transform of the seed's
    /// ChaCha8 stream, `n = sqrt(−2 ln u1) cos(2π u2)` with u1 in (0, 1] from the top 53 bits
    /// of one draw plus one, u2 in [0, 1) from the next draw's, to the bit; and `reset`
    /// restarts it.
    #[test]
    fn encoder_noise_is_box_muller_on_the_seeds_stream() {
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            noise_std: [1.0, 1.0],
            seed: 42,
            ..Default::default()
        };
        let mut e = Encoder::new(&cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let ulp = Real::powi(2.0, -53);
        let draws: Vec<Real> = (0..1000).map(|_| e.gaussian()).collect();
        for (k, &got) in draws.iter().enumerate() {
            let u1 = (rng.next_u64() / 2048 + 1) as Real * ulp;
            let u2 = (rng.next_u64() / 2048) as Real * ulp;
            let want = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
            assert_eq!(got.to_bits(), want.to_bits(), "draw {k}: {got} vs {want}");
        }
        e.reset();
        assert_eq!(e.gaussian(), draws[0]);
    }

    /// The counts are `round((angle + σ·n) / resolution)` with n the seed's Box–Muller
    /// stream, to the count; an axis without noise takes no draws from it, so the other
    /// axis's noise is the stream's first values whichever axis carries it.
    #[test]
    fn encoder_counts_add_the_seeds_noise_to_the_noisy_axis_only() {
        let q = [0.3, -1.2];
        for std in [[0.0, 0.05], [0.05, 0.0], [0.02, 0.03]] {
            let cfg = SensorConfig {
                kind: SensorKind::Encoder,
                noise_std: std,
                seed: 9,
                ..Default::default()
            };
            let mut e = Encoder::new(&cfg);
            let mut stream = Encoder::new(&cfg);
            let res = resolution(cfg.counts_per_rev);
            for k in 0..500 {
                let c = e.counts(q);
                for i in 0..2 {
                    let noise = if std[i] > 0.0 {
                        std[i] * stream.gaussian()
                    } else {
                        0.0
                    };
                    let want = ((q[i] + noise) / res[i]).round() as i64;
                    assert_eq!(c[i], want, "σ = {std:?}, sample {k}, axis {i}");
                }
            }
        }
    }
    /// A mounted encoder: `angle = sign · 2π · counts / counts_per_rev + angle_at_zero`,
    /// the rates from the mounted angles; an unmounted model is unchanged.
    #[test]
    fn a_mounted_encoder_maps_counts_with_sign_and_offset() {
        let cfg = SensorConfig::default();
        let mut m = EncoderModel::new(&cfg, 0.001);
        let plain = m.clone().measure([1024, -2048], 1);
        assert_eq!(plain.q1[0], 1024.0 * std::f64::consts::TAU / 4096.0);
        m.mount(&EncoderMount {
            counts_per_rev: [2000, 1000],
            sign: [-1, 1],
            angle_at_zero: [-0.7068, 0.25],
        });
        let y0 = m.measure([0, 0], 1);
        assert_eq!((y0.q1[0], y0.q1[1]), (-0.7068, 0.25));
        let y = m.measure([500, -250], 1);
        let tau = std::f64::consts::TAU;
        assert!((y.q1[0] - (-tau * 500.0 / 2000.0 - 0.7068)).abs() < 1e-12);
        assert!((y.q1[1] - (tau * -250.0 / 1000.0 + 0.25)).abs() < 1e-12);
        // the rate sees the mounted angles: pitch fell by a quarter turn in one period
        assert!(y.q2[0] < 0.0 && y.q2[1] < 0.0);
        assert_eq!(m.resolution()[0], -tau / 2000.0);
    }

    /// After lost samples the rate filter advances over the whole gap: the difference is
    /// divided by `periods · Ts` and the filter's factor is `a^periods`; `reset` forgets the
    /// previous angle and rate, and the model reports its resolution.
    #[test]
    fn encoder_model_measures_across_a_gap_and_resets() {
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            rate_cutoff_hz: 30.0,
            ..Default::default()
        };
        let ts = 1e-3;
        let mut m = EncoderModel::new(&cfg, ts);
        let res = resolution(cfg.counts_per_rev);
        assert_eq!(m.resolution(), res);
        let a = (-std::f64::consts::TAU * 30.0 * ts).exp();
        let first = m.measure([100, -40], 1);
        assert_eq!(first.q2, Vec2::zeros(), "no earlier sample: at rest");
        let one = m.measure([103, -38], 1);
        let r1 = [3.0 * res[0] / ts * (1.0 - a), 2.0 * res[1] / ts * (1.0 - a)];
        for i in 0..2 {
            assert!(
                (one.q2[i] - r1[i]).abs() < 1e-12 * r1[i].abs(),
                "{:?} vs {r1:?}",
                one.q2
            );
        }
        let gap = m.measure([115, -26], 3);
        let a3 = a * a * a;
        for (i, dc) in [12.0, 12.0].into_iter().enumerate() {
            let want = r1[i] * a3 + dc * res[i] / (3.0 * ts) * (1.0 - a3);
            assert!(
                (gap.q2[i] - want).abs() < 1e-12 * want.abs(),
                "{:?}: {want}",
                gap.q2
            );
            assert_eq!(gap.q1[i], [115.0, -26.0][i] * res[i]);
        }
        m.reset();
        let again = m.measure([500, 7], 1);
        assert_eq!(
            again.q2,
            Vec2::zeros(),
            "reset forgets the rate and the angle"
        );
        assert_eq!(again.q1, Vec2::new(500.0 * res[0], 7.0 * res[1]));
    }

    /// `Sensor::reset` restarts both halves of the encoder: the noise sequence and the rate
    /// filter's history, so a second run measures what the first did.
    #[test]
    fn a_reset_sensor_measures_the_same_sequence_again() {
        let cfg = SensorConfig {
            kind: SensorKind::Encoder,
            noise_std: [0.003, 0.001],
            ..Default::default()
        };
        let mut s = Sensor::new(&cfg, 1e-3);
        let path = |k: usize| [0.1 + 1e-3 * k as Real, -0.05 * k as Real * 1e-3, 1.0, -0.05];
        let first: Vec<[Real; 4]> = (0..200).map(|k| s.measure(&path(k)).to_array()).collect();
        s.reset();
        let again: Vec<[Real; 4]> = (0..200).map(|k| s.measure(&path(k)).to_array()).collect();
        assert_eq!(first, again);
        assert!(first.iter().any(|y| y[2] != 0.0), "the rates moved");
    }

    #[test]
    fn ideal_sensor_is_exact() {
        let mut s = Sensor::new(&SensorConfig::default(), 1e-3);
        let x = [0.1, 0.2, 0.3, 0.4];
        assert_eq!(s.measure(&x).to_array(), x);
    }
}
