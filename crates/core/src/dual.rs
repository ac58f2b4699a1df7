//! Forward-mode dual numbers `a + b·ε` (ε² = 0) for exact time derivatives.
//!
//! The virtual control α of Eq. 30 is a function of z1, c(t) and q̇_d(t). Seeding each input
//! with its time derivative (ż1 = q2 − q̇_d, ċ, q̈_d) and evaluating α once in dual arithmetic
//! gives α and the exact total derivative α̇ used in Eq. 37, with no finite difference.

use crate::{Real, Vec2};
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

/// Each axis of `value` seeded with its time derivative, axis by axis `value[i] + rate[i]·ε`.
#[inline]
pub fn seed(value: Vec2, rate: Vec2) -> DualVec2 {
    [Dual::new(value[0], rate[0]), Dual::new(value[1], rate[1])]
}

/// The values and the derivatives of a dual 2-vector, as two vectors (the inverse of
/// [`seed`]).
#[inline]
pub fn split(a: DualVec2) -> (Vec2, Vec2) {
    (Vec2::new(a[0].re, a[1].re), Vec2::new(a[0].du, a[1].du))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each operation's value is the plain `f64` operation and its derivative the rule of
    /// calculus, checked at points of both signs with derivative parts that are not 1, so
    /// that every term (and which operand it takes) shows in the result.
    #[test]
    fn each_operation_is_its_value_and_its_derivative_rule() {
        let (a, da, b, db) = (1.75, -0.625, -2.5, 3.25);
        let (x, y) = (Dual::new(a, da), Dual::new(b, db));
        let same = |d: Dual, re: Real, du: Real, what: &str| {
            assert_eq!(d.re, re, "{what}: value");
            assert!(
                (d.du - du).abs() <= 1e-14 * du.abs().max(1.0),
                "{what}: {} vs {du}",
                d.du
            );
        };
        same(x + y, a + b, da + db, "+");
        let mut z = x;
        z += y;
        same(z, a + b, da + db, "+=");
        same(x - y, a - b, da - db, "−");
        same(y - x, b - a, db - da, "− swapped");
        same(x * y, a * b, a * db + da * b, "·");
        same(x / y, a / b, (da * b - a * db) / (b * b), "/");
        same(y / x, b / a, (db * a - b * da) / (a * a), "/ swapped");
        same(-x, -a, -da, "neg");
        same(x.scale(-3.0), -3.0 * a, -3.0 * da, "scale");
        same(x.sqrt(), a.sqrt(), da / (2.0 * a.sqrt()), "sqrt");
        same(Dual::new(0.0, 2.0).sqrt(), 0.0, 0.0, "sqrt at 0");
        same(x.ln(), a.ln(), da / a, "ln");
        same(x.ln_1p(), a.ln_1p(), da / (1.0 + a), "ln_1p");
        let small = Dual::new(-0.25, 1.5);
        same(
            small.ln_1p(),
            (-0.25 as Real).ln_1p(),
            1.5 / 0.75,
            "ln_1p of a negative",
        );
        same(y.powi(3), b * b * b, 3.0 * b * b * db, "powi 3");
        same(y.powi(2), b * b, 2.0 * b * db, "powi 2");
        same(x.powf(0.7), a.powf(0.7), 0.7 * a.powf(-0.3) * da, "powf");
        same(
            dot_self(&[x, y]),
            a * a + b * b,
            2.0 * (a * da + b * db),
            "dot_self",
        );
        assert_eq!(Dual::constant(a), Dual::new(a, 0.0));
        assert_eq!(Dual::default(), Dual::new(0.0, 0.0));
    }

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
