//! Forward-mode dual numbers `a + b·ε` (ε² = 0) for exact time derivatives.
//!
//! The virtual control α of Eq. 30 is a function of z1, c(t) and q̇_d(t). Seeding each input
//! with its time derivative (ż1 = q2 − q̇_d, ċ, q̈_d) and evaluating α once in dual arithmetic
//! gives α and the exact total derivative α̇ used in Eq. 37, with no finite difference.

use crate::Real;
use core::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

/// A dual number: value `re` and derivative `du`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dual {
    /// Value.
    pub re: Real,
    /// Derivative with respect to the seeded variable (here: time).
    pub du: Real,
}

impl Dual {
    /// A dual with value `re` and derivative `du`.
    pub const fn new(re: Real, du: Real) -> Self {
        Dual { re, du }
    }
    /// A constant (zero derivative).
    pub const fn constant(re: Real) -> Self {
        Dual { re, du: 0.0 }
    }
    /// Square root. At `re = 0` the derivative is taken as 0: every use in this crate
    /// multiplies the root by a factor that vanishes there (z1 or z2), so the product's
    /// derivative is 0 at that point.
    pub fn sqrt(self) -> Self {
        let s = libm::sqrt(self.re);
        let du = if s > 0.0 { self.du / (2.0 * s) } else { 0.0 };
        Dual { re: s, du }
    }
    /// Natural logarithm.
    pub fn ln(self) -> Self {
        Dual {
            re: libm::log(self.re),
            du: self.du / self.re,
        }
    }
    /// `ln(1 + x)`, accurate for small x.
    pub fn ln_1p(self) -> Self {
        Dual {
            re: libm::log1p(self.re),
            du: self.du / (1.0 + self.re),
        }
    }
    /// Integer power.
    pub fn powi(self, n: i32) -> Self {
        let p = libm::pow(self.re, (n - 1) as Real);
        Dual {
            re: p * self.re,
            du: n as Real * p * self.du,
        }
    }
    /// Real power `|x|^a` of a positive value (caller guarantees `re > 0`).
    pub fn powf(self, a: Real) -> Self {
        let p = libm::pow(self.re, a);
        Dual {
            re: p,
            du: a * p / self.re * self.du,
        }
    }
    /// Multiply by a real scalar.
    pub fn scale(self, k: Real) -> Self {
        Dual {
            re: self.re * k,
            du: self.du * k,
        }
    }
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual::new(self.re + o.re, self.du + o.du)
    }
}
impl AddAssign for Dual {
    fn add_assign(&mut self, o: Dual) {
        self.re += o.re;
        self.du += o.du;
    }
}
impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual::new(self.re - o.re, self.du - o.du)
    }
}
impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual::new(self.re * o.re, self.re * o.du + self.du * o.re)
    }
}
impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        Dual::new(
            self.re / o.re,
            (self.du * o.re - self.re * o.du) / (o.re * o.re),
        )
    }
}
impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        Dual::new(-self.re, -self.du)
    }
}

/// A 2-vector of duals.
pub type DualVec2 = [Dual; 2];

/// `aᵀa` for a dual 2-vector.
pub fn dot_self(a: &DualVec2) -> Dual {
    a[0] * a[0] + a[1] * a[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_rule_matches_analytic() {
        // f(t) = ln(1 + t²)·sqrt(t) at t = 0.7
        let t = Dual::new(0.7, 1.0);
        let f = (t * t).ln_1p() * t.sqrt();
        let tr: Real = 0.7;
        let df = 2.0 * tr / (1.0 + tr * tr) * tr.sqrt() + (1.0 + tr * tr).ln() / (2.0 * tr.sqrt());
        assert!((f.du - df).abs() < 1e-14);
        let g = t.powi(3) / (t + Dual::constant(1.0));
        let dg = (3.0 * tr * tr * (tr + 1.0) - tr.powi(3)) / ((tr + 1.0) * (tr + 1.0));
        assert!((g.du - dg).abs() < 1e-13);
        let h = t.powf(0.5);
        assert!((h.du - 0.5 / tr.sqrt()).abs() < 1e-14);
    }
}
