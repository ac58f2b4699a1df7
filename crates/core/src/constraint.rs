//! The output constraint `c(t) = k e^(−ρ t) + h` of Eq. 28 and its derivative.

use crate::Real;
use crate::error::{ParamError, non_negative, positive};

/// Time-varying error bound of Eq. 28 (scenario section `[constraint]`): the tracking error
/// must satisfy ‖z1(t)‖ < c(t). Constant (`c = h`) when `k = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct Constraint {
    /// Initial excess `k ≥ 0` of the funnel over its final width (rad).
    pub k: Real,
    /// Decay rate `ρ ≥ 0` of the funnel (1/s).
    pub rho: Real,
    /// Final width `h > 0` (rad).
    pub h: Real,
}

impl Default for Constraint {
    fn default() -> Self {
        Constraint {
            k: 0.0,
            rho: 0.0,
            h: 0.02,
        }
    }
}

impl Constraint {
    /// `k ≥ 0`, `ρ ≥ 0`, `h > 0` so that c(t) > 0 for all t.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("k", self.k)?;
        non_negative("rho", self.rho)?;
        positive("h", self.h)?;
        Ok(())
    }
    /// `c(t)` (Eq. 28).
    #[inline]
    pub fn c(&self, t: Real) -> Real {
        self.k * self.decay(t) + self.h
    }
    /// `ċ(t) = −ρ k e^(−ρ t)`.
    #[inline]
    pub fn c_dot(&self, t: Real) -> Real {
        -self.rho * self.k * self.decay(t)
    }
    /// `(c(t), ċ(t))` from one evaluation of `e^(−ρ t)`: bitwise [`c`](Self::c) and
    /// [`c_dot`](Self::c_dot).
    #[inline]
    pub fn c_and_c_dot(&self, t: Real) -> (Real, Real) {
        let d = self.decay(t);
        (self.k * d + self.h, -self.rho * self.k * d)
    }
    /// `e^(−ρ t)`, or 1 where its value cannot matter: with `k = 0` it is multiplied by 0
    /// and with `ρ = 0` it is exactly 1. The constant bound (`k = 0`, the paper's c = 0.02)
    /// then costs no `exp`, with bitwise the same c and ċ for every finite `e^(−ρ t)`.
    #[inline]
    fn decay(&self, t: Real) -> Real {
        if self.k == 0.0 || self.rho == 0.0 {
            1.0
        } else {
            libm::exp(-self.rho * t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_matches_finite_difference() {
        let c = Constraint {
            k: 0.5,
            rho: 1.3,
            h: 0.02,
        };
        for &t in &[0.0, 0.4, 2.0] {
            let fd = (c.c(t + 1e-6) - c.c(t - 1e-6)) / 2e-6;
            assert!((fd - c.c_dot(t)).abs() < 1e-8);
        }
        assert_eq!(c.c(0.0), 0.52);
    }

    #[test]
    fn c_and_c_dot_are_c_and_c_dot_bitwise() {
        for (k, rho, h) in [
            (0.5, 1.3, 0.02),
            (0.0, 1.0, 0.02),
            (0.5, 0.0, 0.1),
            (2.0, 7.0, 1e-3),
        ] {
            let c = Constraint { k, rho, h };
            for t in [0.0, 1e-3, 0.37, 2.0, 1e3] {
                let (a, b) = c.c_and_c_dot(t);
                assert_eq!(a.to_bits(), c.c(t).to_bits(), "c at {t}");
                assert_eq!(b.to_bits(), c.c_dot(t).to_bits(), "c_dot at {t}");
            }
        }
    }

    #[test]
    fn non_positive_bound_is_rejected() {
        let c = Constraint {
            k: 0.0,
            rho: 0.0,
            h: 0.0,
        };
        assert_eq!(c.validate().unwrap_err().field(), "h");
        let c = Constraint {
            k: -1.0,
            rho: 0.0,
            h: 0.1,
        };
        assert_eq!(c.validate().unwrap_err().field(), "k");
    }
}
