//! Seeded, reproducible network faults for the virtual rig: loss (independent, or in
//! bursts by a Gilbert–Elliott chain), delay and jitter, each direction on its own random
//! stream.
//!
//! Gilbert–Elliott: a two-state chain, good (nothing lost) and bad (everything lost). With a
//! mean loss rate P and a mean burst length L (datagrams), the chain leaves the bad state
//! with probability `p_bg = 1/L` and enters it with `p_gb = P·p_bg / (1 − P)`, so that its
//! stationary bad fraction is P.

use helictl_core::Real;
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// The faults of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultConfig {
    /// Mean loss rate in [0, 1).
    pub loss: Real,
    /// Mean burst length (datagrams, ≥ 1) for Gilbert–Elliott loss; `None`: independent.
    pub burst: Option<Real>,
    /// Fixed delay (ns).
    pub delay_ns: u64,
    /// Jitter (ns): the delay is uniform in `[delay − jitter, delay + jitter]`, at least 0.
    pub jitter_ns: u64,
}

impl FaultConfig {
    /// Checks the ranges; the message names the flag.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.loss.is_finite() && (0.0..1.0).contains(&self.loss)) {
            return Err(format!(
                "--loss {} is out of range: must be in [0, 1)",
                self.loss
            ));
        }
        if let Some(b) = self.burst
            && !(b.is_finite() && b >= 1.0)
        {
            return Err(format!(
                "--burst {b} is out of range: must be a mean burst length >= 1"
            ));
        }
        Ok(())
    }
}

/// One direction's fault injector.
#[derive(Debug, Clone)]
pub struct Faults {
    cfg: FaultConfig,
    rng: ChaCha8Rng,
    bad: bool,
}

impl Faults {
    /// The injector of `cfg` on random stream `stream` of `seed`.
    pub fn new(cfg: FaultConfig, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Faults {
            cfg,
            rng,
            bad: false,
        }
    }

    fn uniform(&mut self) -> Real {
        (self.rng.next_u64() >> 11) as Real / (1u64 << 53) as Real
    }

    /// The fate of the next datagram: `None` lost, `Some(d)` delivered after `d` ns.
    pub fn admit(&mut self) -> Option<u64> {
        let lost = match self.cfg.burst {
            None => self.cfg.loss > 0.0 && self.uniform() < self.cfg.loss,
            Some(len) => {
                let p_bg = 1.0 / len;
                let p_gb = self.cfg.loss * p_bg / (1.0 - self.cfg.loss);
                let u = self.uniform();
                self.bad = if self.bad { u >= p_bg } else { u < p_gb };
                self.bad
            }
        };
        if lost {
            return None;
        }
        let j = self.cfg.jitter_ns;
        if j == 0 {
            return Some(self.cfg.delay_ns);
        }
        let offset = (self.uniform() * (2 * j) as Real) as i128 - j as i128;
        Some((self.cfg.delay_ns as i128 + offset).max(0) as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_rates_match_the_settings_and_are_reproducible() {
        for burst in [None, Some(5.0)] {
            let cfg = FaultConfig {
                loss: 0.15,
                burst,
                ..Default::default()
            };
            let mut f = Faults::new(cfg, 7, 1);
            let n = 200_000;
            let lost = (0..n).filter(|_| f.admit().is_none()).count();
            let rate = lost as Real / n as Real;
            assert!((rate - 0.15).abs() < 0.01, "{burst:?}: {rate}");
            let mut a = Faults::new(cfg, 7, 1);
            let mut b = Faults::new(cfg, 7, 1);
            assert!((0..1000).all(|_| a.admit() == b.admit()));
        }
    }

    #[test]
    fn bursts_are_longer_than_independent_losses() {
        let mean_run = |burst| {
            let mut f = Faults::new(
                FaultConfig {
                    loss: 0.1,
                    burst,
                    ..Default::default()
                },
                3,
                0,
            );
            let (mut runs, mut lost, mut prev) = (0, 0, false);
            for _ in 0..100_000 {
                let l = f.admit().is_none();
                if l {
                    lost += 1;
                    if !prev {
                        runs += 1;
                    }
                }
                prev = l;
            }
            lost as Real / runs as Real
        };
        assert!(mean_run(None) < 1.3);
        let b = mean_run(Some(8.0));
        assert!((b - 8.0).abs() < 1.0, "{b}");
    }

    #[test]
    fn jitter_stays_in_its_band() {
        let mut f = Faults::new(
            FaultConfig {
                delay_ns: 2_000_000,
                jitter_ns: 500_000,
                ..Default::default()
            },
            1,
            2,
        );
        for _ in 0..10_000 {
            let d = f.admit().unwrap();
            assert!((1_500_000..=2_500_000).contains(&d), "{d}");
        }
    }
}
