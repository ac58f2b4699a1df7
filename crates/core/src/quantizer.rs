//! Input quantizers and the actuator chain (Eq. 8–12, SPEC §2).
//!
//! Every quantizer keeps its memory explicitly: it is built from an initial input, `reset()`
//! returns it there, it exposes its current output level and counts output switches (the
//! chattering measure of the paper's comparison).
//!
//! The hysteresis quantizer of Eq. 8 is implemented as a hysteresis loop on |u| (SPEC §2):
//! with `ζ = (1−ε)/(1+ε)` and `u_i = u_min ζ^(1−i)`, the magnitude levels are ordered
//! `L_0 = 0, L_1 = u_1, L_2 = u_1(1+ε), L_3 = u_2, …` (index n = 2i−1 for `u_i`, n = 2i for
//! `u_i(1+ε)`), and level n holds while |u| lies in its band
//!
//! | level | band of |u| |
//! |---|---|
//! | 0 | [0, u_min] |
//! | u_i | (u_i/(1+ε), u_i/(1−ε)] |
//! | u_i(1+ε) | (u_i, u_{i+1}] |
//!
//! Bands of neighbours overlap, which gives the dwell (hysteresis) that removes chattering.

use crate::Real;
pub use crate::codec::LevelCodec;
use crate::error::{ParamError, finite, positive};

/// Which quantizer (scenario key `quantizer.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum QuantizerKind {
    /// Eq. 8 as a hysteresis loop with memory (default).
    #[default]
    Hysteresis,
    /// Eq. 8 read literally: the branch is chosen by the sign of the change of |u| since the
    /// previous sample, and the output is held when |u| did not change.
    HysteresisLiteral,
    /// Static logarithmic quantizer, Ω = {0, ±u_i}.
    Logarithmic,
    /// Uniform quantizer with step Δ, rounding to the nearest multiple.
    Uniform,
    /// No quantization.
    None,
}

impl QuantizerKind {
    /// Every kind, in the order of the enum.
    pub const ALL: [QuantizerKind; 5] = [
        QuantizerKind::Hysteresis,
        QuantizerKind::HysteresisLiteral,
        QuantizerKind::Logarithmic,
        QuantizerKind::Uniform,
        QuantizerKind::None,
    ];

    /// Every kind that quantizes: [`ALL`](Self::ALL) without [`None`](QuantizerKind::None).
    pub const QUANTIZING: [QuantizerKind; 4] = match Self::ALL {
        [h, l, g, u, QuantizerKind::None] => [h, l, g, u],
        _ => panic!("QuantizerKind::ALL ends with None"),
    };

    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            QuantizerKind::Hysteresis => "hysteresis",
            QuantizerKind::HysteresisLiteral => "hysteresis-literal",
            QuantizerKind::Logarithmic => "logarithmic",
            QuantizerKind::Uniform => "uniform",
            QuantizerKind::None => "none",
        }
    }
}

/// Quantizer parameters (scenario section `[quantizer]`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct QuantizerParams {
    /// Which quantizer.
    pub kind: QuantizerKind,
    /// Dead-zone size `u_min > 0` of Eq. 8 (V); the smallest non-zero level.
    pub u_min: Real,
    /// Relative level spacing `ε ∈ (0, 1)` of Eq. 8; Lemma 1 bounds the error by ε|u|.
    pub epsilon: Real,
    /// Step Δ of the uniform quantizer (V).
    pub step: Real,
}

impl QuantizerParams {
    /// The default parameters with quantizer `kind`.
    pub fn of_kind(kind: QuantizerKind) -> Self {
        QuantizerParams {
            kind,
            ..Default::default()
        }
    }
}

impl Default for QuantizerParams {
    fn default() -> Self {
        QuantizerParams {
            kind: QuantizerKind::Hysteresis,
            u_min: 0.02,
            epsilon: 0.1,
            step: 0.05,
        }
    }
}

/// Smallest valid `ε` (documented range `ε ∈ [1e-9, 1)`). Below it the level ratio
/// `ζ = (1−ε)/(1+ε)` is too close to 1 for `f64`: at ε ≈ 1.1e-16 it rounds to 1 (every level
/// equals u_min and a level walk never ends), and well before that the loop indices spanning
/// the `f64` range exceed 2^53 (where consecutive indices round to the same level) and the
/// rounding of a level's exponent becomes a visible part of the level spacing. From 1e-9 on
/// the spacing ln(1/ζ) ≥ 2e-9 is more than 10⁴ times that rounding (≤ 1.2e-13).
pub const EPSILON_MIN: Real = 1e-9;

/// Smallest valid `u_min` (`f64::MIN_POSITIVE`, the smallest normal number): a subnormal
/// dead zone has fewer significant bits than the level ratio needs.
pub const U_MIN_MIN: Real = Real::MIN_POSITIVE;

/// Largest valid uniform step Δ: with it every multiple kΔ, |k| ≤ [`UNIFORM_MAX_INDEX`], is
/// finite.
pub const STEP_MAX: Real = 1e290;

/// Largest |k| of a uniform level kΔ: 2^53, the last integer that `f64` holds exactly. A
/// uniform quantizer's output saturates at ±2^53 Δ (reached only by |u| ≥ 2^53 Δ).
pub const UNIFORM_MAX_INDEX: u64 = 1 << 53;

impl QuantizerParams {
    /// `u_min ∈ [U_MIN_MIN, ∞)`, `ε ∈ [EPSILON_MIN, 1)`, `step ∈ (0, STEP_MAX]` (checked for
    /// the kinds that use them); the error says why a narrowed end is there.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self.kind {
            QuantizerKind::Hysteresis
            | QuantizerKind::HysteresisLiteral
            | QuantizerKind::Logarithmic => {
                positive("u_min", self.u_min)?;
                if self.u_min < U_MIN_MIN {
                    return Err(ParamError::OutOfRange {
                        field: "u_min",
                        value: self.u_min,
                        valid: ">= 2.2250738585072014e-308 (a normal f64: a subnormal dead zone has too few significant bits for the level ratio)",
                    });
                }
                finite("epsilon", self.epsilon)?;
                if !(self.epsilon > 0.0 && self.epsilon < 1.0) {
                    return Err(ParamError::OutOfRange {
                        field: "epsilon",
                        value: self.epsilon,
                        valid: "in [1e-9, 1)",
                    });
                }
                if self.epsilon < EPSILON_MIN {
                    return Err(ParamError::OutOfRange {
                        field: "epsilon",
                        value: self.epsilon,
                        valid: "in [1e-9, 1): below 1e-9 the level ratio (1-epsilon)/(1+epsilon) is too close to 1 for f64 (it rounds to 1 near 1e-16, and the level indices leave the exact integers of f64 long before)",
                    });
                }
            }
            QuantizerKind::Uniform => {
                positive("step", self.step)?;
                if self.step > STEP_MAX {
                    return Err(ParamError::OutOfRange {
                        field: "step",
                        value: self.step,
                        valid: "in (0, 1e290]: above 1e290 the levels k*step with |k| <= 2^53 overflow f64",
                    });
                }
            }
            QuantizerKind::None => {}
        }
        Ok(())
    }
}

/// The common interface of all quantizers (one channel).
pub trait Quantizer {
    /// Quantizes one sample `u` and updates the memory. A non-finite input holds the output.
    fn quantize(&mut self, u: Real) -> Real;
    /// Returns to the initial state given at construction (and clears the switch counter).
    fn reset(&mut self);
    /// The current output level (the last value returned, or the initial one).
    fn level(&self) -> Real;
    /// Number of times the output changed value since construction or `reset()`.
    fn switches(&self) -> u64;
}

/// Levels `u_1 … u_LEVEL_TABLE` kept in a table: every quantizer step looks up a few band
/// ends, and an `exp` per lookup was most of the quantizer's cost. With the default
/// u_min = 0.02, ε = 0.1 the table reaches u_64 ≈ 6·10³ V, far beyond any voltage limit;
/// higher levels are computed.
const LEVEL_TABLE: usize = 64;

/// The largest level number i of u_i an index estimate may give: with ε ≥ [`EPSILON_MIN`]
/// every finite |u| lies below u_i with i < 10¹³, far inside the exact integers of `f64`.
const MAX_LEVEL: u64 = 1 << 50;

/// e^700, a factor of the levels far above u_min (see [`Levels::u_exact`]).
const E_700: Real = 1.0142320547350045e304;

/// Geometry of the logarithmic level set: `u_i = u_min ζ^(1−i)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Levels {
    pub(crate) u_min: Real,
    pub(crate) eps: Real,
    /// ln(1/ζ) > 0.
    pub(crate) ln_inv_zeta: Real,
    /// `table[i − 1] = u_i`, exactly as [`Levels::u_exact`] computes it.
    table: [Real; LEVEL_TABLE],
}

impl Levels {
    /// The levels of a quantizer `kind` (logarithmic or hysteresis) of `u_min` and
    /// `epsilon`, after those and its `initial_input` are checked.
    fn checked(
        kind: QuantizerKind,
        u_min: Real,
        epsilon: Real,
        initial_input: Real,
    ) -> Result<Levels, ParamError> {
        QuantizerParams {
            kind,
            u_min,
            epsilon,
            step: 1.0,
        }
        .validate()?;
        finite("initial_input", initial_input)?;
        Ok(Levels::new(u_min, epsilon))
    }

    pub(crate) fn new(u_min: Real, eps: Real) -> Self {
        let zeta = (1.0 - eps) / (1.0 + eps);
        let mut lv = Levels {
            u_min,
            eps,
            ln_inv_zeta: -libm::log(zeta),
            table: [0.0; LEVEL_TABLE],
        };
        lv.table = core::array::from_fn(|i| lv.u_exact(i as u64 + 1));
        lv
    }
    /// `u_i`, i ≥ 1, from its formula.
    #[inline]
    pub(crate) fn u_exact(&self, i: u64) -> Real {
        let mut x = (i - 1) as Real * self.ln_inv_zeta;
        let mut u = self.u_min;
        // exp(x) alone overflows at x ≈ 709.8 while u_min·exp(x) is finite up to x ≈ 1418 for
        // the smallest u_min: take e^700 out as factors first (never below x = 700, so the
        // levels of every ordinary u_min are u_min·exp(x) as before).
        while x > 700.0 && u.is_finite() {
            u *= E_700;
            x -= 700.0;
        }
        u * libm::exp(x)
    }
    /// `u_i`, i ≥ 1 (bitwise the value of [`Levels::u_exact`]).
    #[inline]
    pub(crate) fn u(&self, i: u64) -> Real {
        match self.table.get((i - 1) as usize) {
            Some(&v) => v,
            None => self.u_exact(i),
        }
    }
    /// Magnitude of loop level n (n = 0: 0; n = 2i−1: u_i; n = 2i: u_i(1+ε)).
    #[inline]
    pub(crate) fn value(&self, n: u64) -> Real {
        if n == 0 {
            0.0
        } else if n % 2 == 1 {
            self.u(n.div_ceil(2))
        } else {
            self.u(n / 2) * (1.0 + self.eps)
        }
    }
    /// Lower (open) end of the band of level n; −∞ for n = 0.
    #[inline]
    pub(crate) fn lower(&self, n: u64) -> Real {
        if n == 0 {
            Real::NEG_INFINITY
        } else if n % 2 == 1 {
            self.u(n.div_ceil(2)) / (1.0 + self.eps)
        } else {
            self.u(n / 2)
        }
    }
    /// Upper (closed) end of the band of level n.
    #[inline]
    pub(crate) fn upper(&self, n: u64) -> Real {
        if n == 0 {
            self.u_min
        } else if n % 2 == 1 {
            self.u(n.div_ceil(2)) / (1.0 - self.eps)
        } else {
            self.u(n / 2 + 1)
        }
    }
    /// A loop index at or below the level a monotone increase up to `a` ends on, found from
    /// logarithms so that large jumps do not walk level by level.
    #[inline]
    pub(crate) fn index_below(&self, a: Real) -> u64 {
        if a.is_nan() || a <= self.u_min {
            return 0;
        }
        // a = u_{k+1}; ln a − ln u_min, not ln(a/u_min), whose quotient overflows for a tiny
        // u_min. The estimate is capped so that a non-finite a cannot produce a wrapped index.
        let k = (libm::log(a) - libm::log(self.u_min)) / self.ln_inv_zeta;
        let i = libm::floor(k) - 1.0;
        if i >= 1.0 {
            (2.0 * i.min(MAX_LEVEL as Real)) as u64
        } else {
            0
        }
    }
    /// The level a monotone increase of |u| up to `a` ends on: smallest n with upper(n) >= a.
    pub(crate) fn level_up(&self, a: Real) -> u64 {
        let mut n = self.index_below(a);
        while a > self.upper(n) {
            n += 1;
        }
        n
    }
    /// The level a monotone decrease of |u| down to `a` ends on: largest n with lower(n) < a.
    pub(crate) fn level_down(&self, a: Real) -> u64 {
        let mut n = self.level_up(a);
        while self.lower(n + 1) < a {
            n += 1;
        }
        n
    }
}

/// The hysteresis quantizer of Eq. 8 as a loop with memory (SPEC §2). Default quantizer.
#[derive(Debug, Clone, PartialEq)]
pub struct Hysteresis {
    levels: Levels,
    n: u64,
    sign: Real,
    init: (u64, Real),
    output: Output,
}

/// The output memory every quantizer shares: the current level, the number of times it
/// changed, and the level `reset()` returns to.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Output {
    level: Real,
    switches: u64,
    initial: Real,
}

impl Output {
    fn new(initial: Real) -> Self {
        Output {
            level: initial,
            switches: 0,
            initial,
        }
    }
    /// Makes `v` the output, counting a switch if it differs from the last one.
    #[inline]
    fn emit(&mut self, v: Real) -> Real {
        if v != self.level {
            self.switches += 1;
            self.level = v;
        }
        v
    }
    fn reset(&mut self) {
        self.level = self.initial;
        self.switches = 0;
    }
}

/// `level()`, `switches()` and `reset()` of the [`Quantizer`] trait from an [`Output`]
/// field, plus whatever extra state `reset` must restore.
macro_rules! output_accessors {
    ($self:ident => $($restore:expr),*) => {
        fn reset(&mut $self) {
            $($restore;)*
            $self.output.reset();
        }
        fn level(&$self) -> Real {
            $self.output.level
        }
        fn switches(&$self) -> u64 {
            $self.output.switches
        }
    };
}

impl Hysteresis {
    /// A quantizer whose memory is that of a monotone ramp from 0 to `initial_input`
    /// (0 = start in the dead zone).
    pub fn new(u_min: Real, epsilon: Real, initial_input: Real) -> Result<Self, ParamError> {
        let levels = Levels::checked(QuantizerKind::Hysteresis, u_min, epsilon, initial_input)?;
        let n = levels.level_up(initial_input.abs());
        let sign = if initial_input < 0.0 { -1.0 } else { 1.0 };
        let output = Output::new(sign * levels.value(n));
        Ok(Hysteresis {
            levels,
            n,
            sign,
            init: (n, sign),
            output,
        })
    }

    /// The loop index of the current level (0 = dead zone, 2i−1 = u_i, 2i = u_i(1+ε)).
    pub fn level_index(&self) -> u64 {
        self.n
    }
}

impl Quantizer for Hysteresis {
    fn quantize(&mut self, u: Real) -> Real {
        if !u.is_finite() {
            return self.output.level;
        }
        let lv = &self.levels;
        // Magnitude along the current sign: an input of the other sign is below every band
        // but level 0's, so a sign change walks down through 0.
        let a = if self.n == 0 { u.abs() } else { self.sign * u };
        if self.n > 0 && a <= lv.lower(self.n) {
            // Walking down ends on the highest level whose band still reaches a.
            self.n = if a > 0.0 { lv.level_down(a) } else { 0 };
        }
        if self.n == 0 {
            if u != 0.0 {
                self.sign = if u < 0.0 { -1.0 } else { 1.0 };
            }
            let a = u.abs();
            if a > lv.upper(0) {
                self.n = lv.level_up(a);
            }
        } else if a > lv.upper(self.n) {
            self.n = self.n.max(lv.index_below(a));
            while a > lv.upper(self.n) {
                self.n += 1;
            }
        }
        let out = self.sign * lv.value(self.n);
        self.output.emit(out)
    }
    output_accessors!(self => (self.n, self.sign) = self.init);
}

/// Eq. 8 read literally (SPEC §2 variant `hysteresis-literal`): on an increase of |u| the
/// output is the level a monotone increase ends on, on a decrease the level a monotone
/// decrease ends on, and it is held when |u| is unchanged or lies on a boundary Eq. 8 leaves
/// uncovered. `u̇` is read as the change of |u|, which makes Q odd (Q(−u) = −Q(u)) as in the
/// quantizer's source. Differs from the loop after direction reversals inside a band.
#[derive(Debug, Clone, PartialEq)]
pub struct HysteresisLiteral {
    levels: Levels,
    prev_abs: Real,
    init_abs: Real,
    output: Output,
}

impl HysteresisLiteral {
    /// Starts as if |u| had risen monotonically from 0 to |initial_input|.
    pub fn new(u_min: Real, epsilon: Real, initial_input: Real) -> Result<Self, ParamError> {
        let h = Hysteresis::new(u_min, epsilon, initial_input)?;
        Ok(HysteresisLiteral {
            levels: h.levels,
            prev_abs: initial_input.abs(),
            init_abs: initial_input.abs(),
            output: h.output,
        })
    }
}

impl Quantizer for HysteresisLiteral {
    fn quantize(&mut self, u: Real) -> Real {
        if !u.is_finite() {
            return self.output.level;
        }
        let a = u.abs();
        let s = if u < 0.0 { -1.0 } else { 1.0 };
        let lv = &self.levels;
        let mag = if a > self.prev_abs {
            // Eq. 8, u̇ > 0 rows: 0 on [u_min/(1+ε), u_min] (and below), u_k on (u_k, u_k/(1−ε)],
            // u_k(1+ε) on (u_k/(1−ε), u_k(1+ε)/(1−ε)]: the closed upper ends make this level_up.
            Some(lv.value(lv.level_up(a)))
        } else if a < self.prev_abs {
            // u̇ < 0 rows: open intervals; exactly on a lower band edge Eq. 8 gives no value.
            let n = lv.level_down(a);
            if a == lv.lower(n + 1) {
                None
            } else {
                Some(lv.value(n))
            }
        } else {
            None
        };
        self.prev_abs = a;
        match mag {
            Some(m) => self.output.emit(s * m),
            None => self.output.level,
        }
    }
    output_accessors!(self => self.prev_abs = self.init_abs);
}

/// Static logarithmic quantizer: `u_i sgn(u)` for `u_i/(1+ε) < |u| ≤ u_i/(1−ε)`, 0 for
/// `|u| ≤ u_min/(1+ε)` (SPEC §2). No memory beyond the switch counter.
#[derive(Debug, Clone, PartialEq)]
pub struct Logarithmic {
    levels: Levels,
    output: Output,
}

impl Logarithmic {
    /// A logarithmic quantizer; `initial_input` sets the initial output level.
    pub fn new(u_min: Real, epsilon: Real, initial_input: Real) -> Result<Self, ParamError> {
        let levels = Levels::checked(QuantizerKind::Logarithmic, u_min, epsilon, initial_input)?;
        let initial = Self::map(&levels, initial_input);
        Ok(Logarithmic {
            levels,
            output: Output::new(initial),
        })
    }

    fn map(lv: &Levels, u: Real) -> Real {
        let a = u.abs();
        if a <= lv.u_min / (1.0 + lv.eps) {
            return 0.0;
        }
        // u_i/(1+ε) < a ≤ u_i/(1−ε)  ⇔  i − 1 < log_{1/ζ}(a(1+ε)/u_min) ≤ i
        // ln(a(1+ε)/u_min) as a sum of logarithms: the quotient overflows for a tiny u_min
        let x = (libm::log(a) + libm::log(1.0 + lv.eps) - libm::log(lv.u_min)) / lv.ln_inv_zeta;
        let mut i = (libm::ceil(x.min(MAX_LEVEL as Real)) as u64).max(1);
        while i > 1 && a <= lv.u(i) / (1.0 + lv.eps) {
            i -= 1;
        }
        while a > lv.u(i) / (1.0 - lv.eps) {
            i += 1;
        }
        // Within a factor 1 + ε of f64::MAX the nearest level can overflow: the largest
        // finite level is the output there.
        let mut m = lv.u(i);
        while !m.is_finite() && i > 1 {
            i -= 1;
            m = lv.u(i);
        }
        if u < 0.0 { -m } else { m }
    }
}

impl Quantizer for Logarithmic {
    fn quantize(&mut self, u: Real) -> Real {
        if !u.is_finite() {
            return self.output.level;
        }
        let out = Self::map(&self.levels, u);
        self.output.emit(out)
    }
    output_accessors!(self =>);
}

/// Uniform quantizer: `Δ·round(u/Δ)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Uniform {
    step: Real,
    output: Output,
}

impl Uniform {
    /// A uniform quantizer with step `step ∈ (0, STEP_MAX]`.
    pub fn new(step: Real, initial_input: Real) -> Result<Self, ParamError> {
        QuantizerParams {
            kind: QuantizerKind::Uniform,
            step,
            ..QuantizerParams::default()
        }
        .validate()?;
        finite("initial_input", initial_input)?;
        Ok(Uniform {
            step,
            output: Output::new(Self::map(step, initial_input)),
        })
    }

    /// `Δ·round(u/Δ)`, the multiple index saturated at ±[`UNIFORM_MAX_INDEX`] so that the
    /// output stays finite where `u/Δ` overflows.
    #[inline]
    pub(crate) fn map(step: Real, u: Real) -> Real {
        let m = UNIFORM_MAX_INDEX as Real;
        step * libm::round(u / step).clamp(-m, m)
    }
}

impl Quantizer for Uniform {
    fn quantize(&mut self, u: Real) -> Real {
        if !u.is_finite() {
            return self.output.level;
        }
        let out = Self::map(self.step, u);
        self.output.emit(out)
    }
    output_accessors!(self =>);
}

/// No quantization: the output is the input (switches count every change of value).
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    output: Output,
}

impl Identity {
    /// Pass-through starting at `initial_input`.
    pub fn new(initial_input: Real) -> Self {
        Identity {
            output: Output::new(initial_input),
        }
    }
}

impl Quantizer for Identity {
    fn quantize(&mut self, u: Real) -> Real {
        if !u.is_finite() {
            return self.output.level;
        }
        self.output.emit(u)
    }
    output_accessors!(self =>);
}

/// Any quantizer, chosen at run time from [`QuantizerParams`] (static dispatch, no heap).
#[derive(Debug, Clone, PartialEq)]
pub enum AnyQuantizer {
    /// See [`Hysteresis`].
    Hysteresis(Hysteresis),
    /// See [`HysteresisLiteral`].
    HysteresisLiteral(HysteresisLiteral),
    /// See [`Logarithmic`].
    Logarithmic(Logarithmic),
    /// See [`Uniform`].
    Uniform(Uniform),
    /// See [`Identity`].
    None(Identity),
}

/// `$body` with `$q` bound to the quantizer inside each variant of an [`AnyQuantizer`]
/// (the one place that lists the variants for dispatch).
macro_rules! each_kind {
    ($any:expr, $q:ident => $body:expr) => {
        match $any {
            AnyQuantizer::Hysteresis($q) => $body,
            AnyQuantizer::HysteresisLiteral($q) => $body,
            AnyQuantizer::Logarithmic($q) => $body,
            AnyQuantizer::Uniform($q) => $body,
            AnyQuantizer::None($q) => $body,
        }
    };
}

impl AnyQuantizer {
    /// Builds the quantizer `params.kind` with initial input `initial_input`.
    pub fn new(params: &QuantizerParams, initial_input: Real) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(match params.kind {
            QuantizerKind::Hysteresis => AnyQuantizer::Hysteresis(Hysteresis::new(
                params.u_min,
                params.epsilon,
                initial_input,
            )?),
            QuantizerKind::HysteresisLiteral => AnyQuantizer::HysteresisLiteral(
                HysteresisLiteral::new(params.u_min, params.epsilon, initial_input)?,
            ),
            QuantizerKind::Logarithmic => AnyQuantizer::Logarithmic(Logarithmic::new(
                params.u_min,
                params.epsilon,
                initial_input,
            )?),
            QuantizerKind::Uniform => {
                AnyQuantizer::Uniform(Uniform::new(params.step, initial_input)?)
            }
            QuantizerKind::None => AnyQuantizer::None(Identity::new(initial_input)),
        })
    }
}

impl Quantizer for AnyQuantizer {
    fn quantize(&mut self, u: Real) -> Real {
        each_kind!(self, q => q.quantize(u))
    }
    fn reset(&mut self) {
        each_kind!(self, q => q.reset())
    }
    fn level(&self) -> Real {
        each_kind!(self, q => q.level())
    }
    fn switches(&self) -> u64 {
        each_kind!(self, q => q.switches())
    }
}

/// `clamp(u, ±v_max)`.
#[inline]
pub fn saturate(u: Real, v_max: Real) -> Real {
    u.clamp(-v_max, v_max)
}

/// The actuator chain of SPEC §2 for both channels:
/// `u_sat = clamp(u_cmd, ±V_max)`, `v = Q(u_sat)`, `v_app = clamp(v, ±V_max)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorChain {
    v_max: [Real; 2],
    quantizers: [AnyQuantizer; 2],
}

impl ActuatorChain {
    /// A chain with limits `v_max` (V, each > 0) and one quantizer per channel, starting from
    /// zero input.
    pub fn new(v_max: [Real; 2], params: &QuantizerParams) -> Result<Self, ParamError> {
        positive("v_max", v_max[0])?;
        positive("v_max", v_max[1])?;
        Ok(ActuatorChain {
            v_max,
            quantizers: [
                AnyQuantizer::new(params, 0.0)?,
                AnyQuantizer::new(params, 0.0)?,
            ],
        })
    }
    /// Applies the chain to one sample of `u_cmd`; returns `v_app`.
    #[inline]
    pub fn apply(&mut self, u_cmd: [Real; 2]) -> [Real; 2] {
        let mut v = [0.0; 2];
        for i in 0..2 {
            let u_sat = saturate(u_cmd[i], self.v_max[i]);
            v[i] = saturate(self.quantizers[i].quantize(u_sat), self.v_max[i]);
        }
        v
    }
    /// The voltage limits.
    pub fn v_max(&self) -> [Real; 2] {
        self.v_max
    }
    /// The quantizers' outputs of the last [`apply`](Self::apply), before the final clamp
    /// to `±v_max`: the levels the level channel of the wire protocol sends.
    pub fn quantizer_outputs(&self) -> [Real; 2] {
        [self.quantizers[0].level(), self.quantizers[1].level()]
    }
    /// Output switches per channel so far.
    pub fn switches(&self) -> [u64; 2] {
        [self.quantizers[0].switches(), self.quantizers[1].switches()]
    }
    /// Resets both quantizers.
    pub fn reset(&mut self) {
        for q in &mut self.quantizers {
            q.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Is `v` in Ω = {0, ±u_i, ±u_i(1+ε)} (up to rounding)?
    fn in_omega(v: Real, u_min: Real, eps: Real, with_mid: bool) -> bool {
        if v == 0.0 {
            return true;
        }
        let lv = Levels::new(u_min, eps);
        let a = v.abs();
        (1..4000u64).any(|i| {
            let ui = lv.u(i);
            (a - ui).abs() <= 1e-12 * ui || (with_mid && (a - ui * (1.0 + eps)).abs() <= 1e-12 * ui)
        })
    }

    /// The loop walked one level at a time, the textbook way, to check the jumps.
    fn naive_loop(lv: &Levels, n: &mut u64, sign: &mut Real, u: Real) -> Real {
        let a = if *n == 0 { u.abs() } else { *sign * u };
        while *n > 0 && a <= lv.lower(*n) {
            *n -= 1;
        }
        if *n == 0 {
            if u != 0.0 {
                *sign = u.signum();
            }
            while u.abs() > lv.upper(*n) {
                *n += 1;
            }
        } else {
            while a > lv.upper(*n) {
                *n += 1;
            }
        }
        *sign * lv.value(*n)
    }

    fn hyst(u_min: Real, eps: Real) -> Hysteresis {
        Hysteresis::new(u_min, eps, 0.0).unwrap()
    }

    /// Eq. 8 read literally, started at 0.
    fn literal(u_min: Real, eps: Real) -> HysteresisLiteral {
        HysteresisLiteral::new(u_min, eps, 0.0).unwrap()
    }

    /// `u_min` = 0.02 V and ε = 0.1 of the band-edge tests, and their levels.
    fn paper_bands() -> (Real, Real, Levels) {
        let (u_min, eps) = (0.02, 0.1);
        (u_min, eps, Levels::new(u_min, eps))
    }

    /// Eq. 8 on a monotone increase of |u|: 0 up to u_min, u_k on (u_k, u_k/(1−ε)],
    /// u_k(1+ε) on (u_k/(1−ε), u_k(1+ε)/(1−ε)].
    fn eq8_up(a: Real, u_min: Real, eps: Real) -> Real {
        if a <= u_min {
            return 0.0;
        }
        let zeta = (1.0 - eps) / (1.0 + eps);
        let mut uk = u_min;
        loop {
            if a <= uk / (1.0 - eps) {
                return uk;
            }
            if a <= uk * (1.0 + eps) / (1.0 - eps) {
                return uk * (1.0 + eps);
            }
            uk /= zeta;
        }
    }

    /// Eq. 8 on a monotone decrease: u_k on (u_k/(1+ε), u_k), u_k(1+ε) on (u_k, u_k/(1−ε)),
    /// 0 below u_min/(1+ε).
    fn eq8_down(a: Real, u_min: Real, eps: Real) -> Real {
        if a < u_min / (1.0 + eps) {
            return 0.0;
        }
        let zeta = (1.0 - eps) / (1.0 + eps);
        let mut uk = u_min;
        loop {
            if a < uk {
                return uk;
            }
            if a < uk / (1.0 - eps) {
                return uk * (1.0 + eps);
            }
            uk /= zeta;
        }
    }

    /// Feeds `u` in order to `q`, and to `lit` (which must give the same, bit for bit) when
    /// there is one; every output is `want(u)` to 1e-12 relative.
    fn assert_ramp(
        what: &str,
        q: &mut Hysteresis,
        mut lit: Option<&mut HysteresisLiteral>,
        u: impl Iterator<Item = Real>,
        want: impl Fn(Real) -> Real,
    ) {
        for u in u {
            let want = want(u);
            let got = q.quantize(u);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{what} u={u}: {got} vs {want}"
            );
            if let Some(lit) = lit.as_deref_mut() {
                assert_eq!(lit.quantize(u), got, "literal {what} u={u}");
            }
        }
    }

    #[test]
    fn loop_equals_eq8_on_monotone_ramps_up_and_down() {
        let (u_min, eps) = (0.02, 0.1);
        let n = 20_000;
        let ramp = |k: usize| 20.0 * (k as Real + 0.123) / n as Real;
        // up from 0 to 20 V, avoiding the exact band edges where Eq. 8 is ambiguous
        let mut lit = literal(u_min, eps);
        assert_ramp(
            "up",
            &mut hyst(u_min, eps),
            Some(&mut lit),
            (1..=n).map(ramp),
            |u| eq8_up(u, u_min, eps),
        );
        // A monotone decrease starts from above the ramp: reversing inside a band is where
        // the literal Eq. 8 and the loop part ways (see `HysteresisLiteral`).
        let mut lit = HysteresisLiteral::new(u_min, eps, 21.0).unwrap();
        assert_ramp(
            "down",
            &mut Hysteresis::new(u_min, eps, 21.0).unwrap(),
            Some(&mut lit),
            (0..n).rev().map(ramp),
            |u| eq8_down(u, u_min, eps),
        );
        // and the mirror image on the negative side
        assert_ramp(
            "negative",
            &mut hyst(u_min, eps),
            None,
            (1..=n).map(|k| -ramp(k)),
            |u| -eq8_up(-u, u_min, eps),
        );
    }

    #[test]
    fn level_table_is_the_formula_and_continues_past_its_end() {
        for (u_min, eps) in [(0.02, 0.1), (1e-3, 0.5), (0.3, 0.01)] {
            let lv = Levels::new(u_min, eps);
            for i in 1..=(LEVEL_TABLE as u64 + 8) {
                assert_eq!(lv.u(i).to_bits(), lv.u_exact(i).to_bits(), "i = {i}");
            }
        }
    }

    #[test]
    fn constant_input_causes_no_switch() {
        for kind in QuantizerKind::QUANTIZING {
            let mut q = AnyQuantizer::new(&QuantizerParams::of_kind(kind), 0.0).unwrap();
            let first = q.quantize(3.3);
            let s = q.switches();
            for _ in 0..1000 {
                assert_eq!(q.quantize(3.3), first);
            }
            assert_eq!(q.switches(), s, "{kind:?}");
        }
    }

    #[test]
    fn sign_change_passes_through_zero() {
        let mut q = hyst(0.02, 0.1);
        q.quantize(1.0);
        assert!(q.level() > 0.0);
        // a jump straight to −1 must leave from level 0 on the negative side
        let v = q.quantize(-1.0);
        assert!((v + eq8_up(1.0, 0.02, 0.1)).abs() < 1e-12);
        assert_eq!(q.level_index(), Levels::new(0.02, 0.1).level_up(1.0));
        // a slow crossing visits 0
        let mut q = hyst(0.02, 0.1);
        let mut saw_zero = false;
        let mut u: Real = 0.5;
        while u > -0.5 {
            let v = q.quantize(u);
            if v == 0.0 {
                saw_zero = true;
            }
            assert!(v == 0.0 || v.signum() == u.signum(), "u={u} v={v}");
            u -= 0.001;
        }
        assert!(saw_zero);
    }

    #[test]
    fn loop_switches_less_than_literal_and_logarithmic_on_noise() {
        use crate::testing::Lcg;
        let (u_min, eps) = (0.02, 0.1);
        let mut h = hyst(u_min, eps);
        let mut lit = literal(u_min, eps);
        let mut log = Logarithmic::new(u_min, eps, 0.0).unwrap();
        let mut rng = Lcg(7);
        for k in 0..50_000 {
            let t = k as Real * 1e-3;
            let u = 5.0 * libm::sin(t) + 0.05 * (rng.unit() * 2.0 - 1.0);
            h.quantize(u);
            lit.quantize(u);
            log.quantize(u);
        }
        assert!(
            h.switches() <= lit.switches(),
            "{} vs {}",
            h.switches(),
            lit.switches()
        );
        assert!(
            h.switches() < log.switches(),
            "{} vs {}",
            h.switches(),
            log.switches()
        );
    }

    #[test]
    fn reset_reproduces_outputs() {
        let p = QuantizerParams::default();
        let mut q = AnyQuantizer::new(&p, 0.7).unwrap();
        let inputs: [Real; 8] = [0.0, 0.5, 0.52, 0.49, -0.3, 2.0, 1.9, 1.95];
        let a: [Real; 8] = inputs.map(|u| q.quantize(u));
        let sa = q.switches();
        q.reset();
        let b: [Real; 8] = inputs.map(|u| q.quantize(u));
        assert_eq!(a, b);
        assert_eq!(q.switches(), sa);
    }

    #[test]
    fn bad_parameters_are_rejected_with_the_field() {
        let bad = [
            (0.02, 0.0, "epsilon"),
            (0.02, 1.0, "epsilon"),
            (0.02, -0.5, "epsilon"),
            (0.02, Real::NAN, "epsilon"),
            (0.0, 0.1, "u_min"),
            (-1.0, 0.1, "u_min"),
            (Real::INFINITY, 0.1, "u_min"),
        ];
        for (u_min, eps, field) in bad {
            let e = Hysteresis::new(u_min, eps, 0.0).unwrap_err();
            assert_eq!(e.field(), field, "{u_min} {eps}: {e}");
        }
        assert_eq!(Uniform::new(0.0, 0.0).unwrap_err().field(), "step");
        assert_eq!(
            ActuatorChain::new([24.0, -1.0], &QuantizerParams::default())
                .unwrap_err()
                .field(),
            "v_max"
        );
    }

    #[test]
    fn actuator_chain_saturates_then_quantizes_within_limits() {
        let mut a = ActuatorChain::new([24.0, 15.0], &QuantizerParams::default()).unwrap();
        let v = a.apply([100.0, -100.0]);
        assert!(v[0] <= 24.0 && v[0] > 20.0);
        assert!(v[1] >= -15.0 && v[1] < -12.0);
        let v = a.apply([Real::NAN, 0.0]);
        assert!(v[0].is_finite());
    }

    /// Regression: ε below its narrowed range. At ε = 1e-17 the ratio ζ rounded to 1, every
    /// level was u_min and the first quantize above u_min walked the level index forever.
    #[test]
    fn epsilon_too_close_to_zero_is_rejected_with_the_reason() {
        for eps in [1e-17, 1.1e-16, 1e-12, 9.99e-10] {
            let p = QuantizerParams {
                epsilon: eps,
                ..Default::default()
            };
            let e = p.validate().unwrap_err();
            assert_eq!(e.field(), "epsilon");
            assert!(e.to_string().contains("rounds to 1"), "{e}");
            assert!(Hysteresis::new(0.02, eps, 0.0).is_err());
        }
        assert!(Hysteresis::new(0.02, EPSILON_MIN, 0.0).is_ok());
        // outside (0, 1) altogether the range is all the message needs
        for eps in [0.0, -0.5, 1.0, 2.0] {
            let p = QuantizerParams {
                epsilon: eps,
                ..Default::default()
            };
            let e = p.validate().unwrap_err();
            assert_eq!(e.field(), "epsilon");
            assert!(!e.to_string().contains("rounds to 1"), "{eps}: {e}");
        }
        let e = Hysteresis::new(5e-324, 0.1, 0.0).unwrap_err();
        assert_eq!(e.field(), "u_min");
        assert!(e.to_string().contains("subnormal"), "{e}");
        let e = Uniform::new(1e300, 0.0).unwrap_err();
        assert_eq!(e.field(), "step");
        assert!(e.to_string().contains("overflow"), "{e}");
    }

    /// A jump from 0 that lands exactly on a band's upper end stays in that band: Eq. 8's
    /// bands are closed above (u_i < |u| ≤ u_i/(1−ε) gives u_i, u_i/(1−ε) < |u| ≤ u_(i+1)
    /// gives u_i(1+ε) while |u| rises); one ulp more is the next band. Both readings, both
    /// signs, the band ends exactly as the quantizer computes them.
    #[test]
    fn a_jump_onto_an_upper_band_end_stays_in_that_band() {
        let (u_min, eps, lv) = paper_bands();
        for n in 1..40u64 {
            let a = lv.upper(n);
            let up = Real::from_bits(a.to_bits() + 1);
            for sign in [1.0, -1.0] {
                let mut q = hyst(u_min, eps);
                assert_eq!(q.quantize(sign * a), sign * lv.value(n), "loop, level {n}");
                let mut q = hyst(u_min, eps);
                assert_eq!(
                    q.quantize(sign * up),
                    sign * lv.value(n + 1),
                    "loop, {n} + ulp"
                );
                let mut l = literal(u_min, eps);
                assert_eq!(
                    l.quantize(sign * a),
                    sign * lv.value(n),
                    "literal, level {n}"
                );
                let mut l = literal(u_min, eps);
                assert_eq!(
                    l.quantize(sign * up),
                    sign * lv.value(n + 1),
                    "literal, {n} + ulp"
                );
            }
        }
    }

    /// The loop climbing band by band: an input exactly on the current band's upper end
    /// stays in that band, one ulp more moves up one band (the step path, not the jump
    /// from 0).
    #[test]
    fn a_rise_onto_the_current_bands_upper_end_stays_in_that_band() {
        let (u_min, eps, lv) = paper_bands();
        let mut q = hyst(u_min, eps);
        for n in 1..40u64 {
            // inside band n first (between its lower and upper ends), then onto its end
            let inside = 0.5 * (lv.upper(n - 1) + lv.upper(n));
            assert_eq!(q.quantize(inside), lv.value(n), "inside band {n}");
            assert_eq!(
                q.quantize(lv.upper(n)),
                lv.value(n),
                "on the end of band {n}"
            );
        }
        let top = lv.upper(39);
        assert_eq!(q.quantize(Real::from_bits(top.to_bits() + 1)), lv.value(40));
        // and a jump from a band onto the upper end of a band far above it: the same
        for m in 3..40u64 {
            let mut q = hyst(u_min, eps);
            assert_eq!(q.quantize(0.5 * (lv.upper(0) + lv.upper(1))), lv.value(1));
            assert_eq!(
                q.quantize(lv.upper(m)),
                lv.value(m),
                "jump onto the end of {m}"
            );
            let up = Real::from_bits(lv.upper(m).to_bits() + 1);
            let mut q = hyst(u_min, eps);
            q.quantize(0.5 * (lv.upper(0) + lv.upper(1)));
            assert_eq!(
                q.quantize(up),
                lv.value(m + 1),
                "one ulp above the end of {m}"
            );
        }
    }

    /// Eq. 8 read literally holds its output when |u| does not change, also inside an
    /// overlap of two bands, where a rise and a fall to the same |u| end on different levels.
    #[test]
    fn the_literal_reading_holds_on_an_unchanged_input_in_an_overlap() {
        let (u_min, eps, lv) = paper_bands();
        for n in 2..30u64 {
            // just above the lower end of band n + 1: also inside band n (the overlap)
            let a = lv.lower(n + 1) * (1.0 + 1e-6);
            assert!(a <= lv.upper(n), "the test point is in the overlap");
            let mut q = literal(u_min, eps);
            let rise = q.quantize(a);
            assert_eq!(rise, lv.value(n), "a rise ends on band {n}");
            assert_eq!(q.quantize(a), rise, "held after the rise");
            assert_eq!(q.switches(), 1);
            let mut q = literal(u_min, eps);
            q.quantize(2.0 * lv.upper(n + 1));
            let fall = q.quantize(a);
            assert_eq!(fall, lv.value(n + 1), "a fall ends on band {}", n + 1);
            assert_eq!(q.quantize(a), fall, "held after the fall");
            assert_eq!(q.switches(), 2);
        }
        // a zero input is a positive zero (a trace would print −0.0 as -0.0)
        let mut q = HysteresisLiteral::new(u_min, eps, 1.0).unwrap();
        assert_eq!(q.quantize(0.0).to_bits(), 0.0f64.to_bits());
    }

    /// Falling exactly onto a band's lower (open) end, Eq. 8 gives no value: the literal
    /// reading holds its output there; one ulp above, the band's own value.
    #[test]
    fn the_literal_reading_holds_on_a_falling_band_edge() {
        let (u_min, eps, lv) = paper_bands();
        for n in 2..30u64 {
            let edge = lv.lower(n);
            let mut q = literal(u_min, eps);
            let high = q.quantize(2.0 * lv.upper(n + 2));
            assert_eq!(q.quantize(edge), high, "held on the lower end of band {n}");
            let mut q = literal(u_min, eps);
            q.quantize(2.0 * lv.upper(n + 2));
            assert_eq!(
                q.quantize(Real::from_bits(edge.to_bits() + 1)),
                lv.value(n),
                "one ulp above the lower end of band {n}"
            );
        }
    }

    /// The static quantizer against its definition with an independent oracle: 0 for
    /// |u| ≤ u_min/(1+ε), u_i for u_i/(1+ε) < |u| ≤ u_i/(1−ε) with u_i = u_min ζ^(1−i)
    /// by `powi`; and exactly on the ends as the quantizer computes them (closed above,
    /// open below).
    #[test]
    fn the_logarithmic_quantizer_is_its_definition() {
        let (u_min, eps): (Real, Real) = (0.02, 0.1);
        let zeta = (1.0 - eps) / (1.0 + eps);
        let oracle = |a: Real| -> Option<Real> {
            if a <= u_min / (1.0 + eps) * (1.0 - 1e-9) {
                return Some(0.0);
            }
            for i in 1..200i32 {
                let ui = u_min * zeta.powi(1 - i);
                let (lo, hi) = (ui / (1.0 + eps), ui / (1.0 - eps));
                if a > lo * (1.0 + 1e-9) && a <= hi * (1.0 - 1e-9) {
                    return Some(ui);
                }
            }
            None // within 1e-9 of an end: judged below with the quantizer's own ends
        };
        let mut checked = 0;
        for k in 0..20_000 {
            let a = u_min * 0.5 * libm::exp(k as Real * 3e-4); // 0.01 … 4 V
            if let Some(want) = oracle(a) {
                for sign in [1.0, -1.0] {
                    let got = Logarithmic::map(&Levels::new(u_min, eps), sign * a);
                    assert!(
                        (got - sign * want).abs() <= 1e-12 * want,
                        "Q({}) = {got}, want {}",
                        sign * a,
                        sign * want
                    );
                }
                checked += 1;
            }
        }
        assert!(checked > 19_000, "{checked}");
        // On and next to the band ends as the quantizer computes them, u_i/(1+ε) and
        // u_i/(1−ε) from its levels u_i: the two ends at one point of the real line,
        // u_(i+1)/(1+ε) = u_i/(1−ε), are computed two ways and may overlap by an ulp or
        // leave an ulp between them. Wherever a lies in exactly one band (lo, hi], the
        // output is that band's level.
        let lv = Levels::new(u_min, eps);
        let ulp = |x: Real, d: i64| Real::from_bits((x.to_bits() as i64 + d) as u64);
        let band = |j: u64| (lv.u(j) / (1.0 + lv.eps), lv.u(j) / (1.0 - lv.eps));
        let dead = lv.u_min / (1.0 + lv.eps);
        assert_eq!(Logarithmic::map(&lv, dead), 0.0);
        assert_eq!(Logarithmic::map(&lv, ulp(dead, 1)), lv.u(1));
        let mut unique = 0;
        for i in 2..300u64 {
            let (lo, hi) = band(i);
            for a in [lo, hi]
                .into_iter()
                .flat_map(|e| (-2..=2).map(move |d| ulp(e, d)))
            {
                let holders: Vec<u64> = (i - 1..=i + 1)
                    .filter(|&j| {
                        let (l, h) = band(j);
                        l < a && a <= h
                    })
                    .collect();
                if let [j] = holders[..] {
                    assert_eq!(Logarithmic::map(&lv, a), lv.u(j), "{a:e} in band {j} only");
                    assert_eq!(Logarithmic::map(&lv, -a), -lv.u(j));
                    unique += 1;
                }
            }
        }
        assert!(unique > 1000, "{unique}");
    }

    /// `reset` returns the whole actuator chain, both channels' quantizers with their
    /// memory and switch counts, to the state it was built in.
    #[test]
    fn the_actuator_chain_resets_to_its_initial_state() {
        for kind in QuantizerKind::ALL {
            let params = QuantizerParams::of_kind(kind);
            let fresh = ActuatorChain::new([24.0, 15.0], &params).unwrap();
            let mut a = fresh.clone();
            for u in [3.0, -7.5, 30.0, 0.4] {
                a.apply([u, -u]);
            }
            assert_ne!(a, fresh, "{kind:?}: the steps changed the chain");
            a.reset();
            assert_eq!(a, fresh, "{kind:?}");
            assert_eq!(a.switches(), [0, 0]);
        }
    }

    /// `E_700` is e^700 to the bit, so the levels computed with it factored out (x > 700)
    /// join the direct ones: at x = 700 exactly both ways give the same number.
    #[test]
    fn e700_is_exp_700_so_the_factored_levels_join_the_direct_ones() {
        assert_eq!(E_700.to_bits(), libm::exp(700.0).to_bits());
        let mut lv = Levels::new(1e-300, 0.1);
        lv.ln_inv_zeta = 0.5; // x = (i − 1)·0.5 is 700 at i = 1401 and 700.5 at 1402
        assert_eq!(lv.u_exact(1401), 1e-300 * E_700);
        assert_eq!(lv.u_exact(1401), 1e-300 * libm::exp(700.0));
        assert_eq!(lv.u_exact(1402), 1e-300 * E_700 * libm::exp(0.5));
    }

    /// Regression: a tiny u_min made `a/u_min` overflow to ∞ in the level estimates: the
    /// logarithmic quantizer then walked down from index 2^64 one level at a time (a hang),
    /// and the loop jumped to a level of infinite voltage.
    #[test]
    fn smallest_u_min_with_large_inputs_stays_finite_and_in_omega() {
        for eps in [EPSILON_MIN, 1e-3, 0.1, 0.5, 1.0 - 1e-9] {
            for kind in [
                QuantizerKind::Hysteresis,
                QuantizerKind::HysteresisLiteral,
                QuantizerKind::Logarithmic,
            ] {
                let p = QuantizerParams {
                    kind,
                    u_min: U_MIN_MIN,
                    epsilon: eps,
                    step: 1.0,
                };
                let codec = LevelCodec::new(&p);
                let mut q = AnyQuantizer::new(&p, 24.0).unwrap();
                for u in [
                    24.0,
                    -1e300,
                    Real::MAX,
                    3e-308,
                    1.0,
                    -Real::MAX,
                    0.0,
                    1e-200,
                ] {
                    let v = q.quantize(u);
                    assert!(v.is_finite(), "{kind:?} ε={eps} u={u}: {v}");
                    let n = codec.index_of(v).expect("a level");
                    assert_eq!(codec.value(n), Some(v + 0.0), "{kind:?} ε={eps} u={u}");
                }
                assert!(codec.max_index(24.0).is_some());
            }
        }
    }

    /// Regression: the uniform quantizer's u/Δ overflowed to ∞ for a tiny step and returned
    /// ±∞; its index now saturates at 2^53.
    #[test]
    fn uniform_with_tiny_step_saturates_its_index_finitely() {
        let mut q = Uniform::new(5e-324, 0.0).unwrap();
        let v = q.quantize(1.0);
        assert!(v.is_finite() && v > 0.0, "{v}");
        assert_eq!(v, 5e-324 * UNIFORM_MAX_INDEX as Real);
        let mut q = Uniform::new(STEP_MAX, 0.0).unwrap();
        assert!(q.quantize(Real::MAX).is_finite());
        assert!(q.quantize(-Real::MAX).is_finite());
        let codec = LevelCodec::new(&QuantizerParams {
            kind: QuantizerKind::Uniform,
            step: 5e-324,
            ..Default::default()
        });
        assert_eq!(codec.index_of(v), Some(UNIFORM_MAX_INDEX as i64));
        assert_eq!(codec.max_index(24.0), Some(UNIFORM_MAX_INDEX));
    }

    /// ε, u_min and a sequence of inputs of the properties every quantizer of Eq. 8 has.
    fn bands_and_inputs() -> impl Strategy<Value = (Real, Real, Vec<Real>)> {
        (
            0.01f64..0.9,
            0.001f64..1.0,
            proptest::collection::vec(-30.0f64..30.0, 1..200),
        )
    }

    proptest! {
        #[test]
        fn hysteresis_obeys_lemma1_and_stays_in_omega(
            (eps, u_min, seq) in bands_and_inputs(),
        ) {
            let mut q = hyst(u_min, eps);
            let lv = Levels::new(u_min, eps);
            let (mut n, mut sign) = (0u64, 1.0);
            for &u in &seq {
                let v = q.quantize(u);
                prop_assert!(in_omega(v, u_min, eps, true), "v={} not in Ω", v);
                let err = (v - u).abs();
                if u.abs() > u_min {
                    prop_assert!(err <= eps * u.abs() * (1.0 + 1e-12), "Lemma 1 (11): u={} v={}", u, v);
                } else {
                    prop_assert!(err <= u_min * (1.0 + 1e-12), "Lemma 1 (12): u={} v={}", u, v);
                }
                // jumps agree with walking level by level
                prop_assert_eq!(v, naive_loop(&lv, &mut n, &mut sign, u));
            }
        }

        #[test]
        fn literal_and_logarithmic_stay_in_omega_and_sector(
            (eps, u_min, seq) in bands_and_inputs(),
        ) {
            let mut lit = literal(u_min, eps);
            let mut log = Logarithmic::new(u_min, eps, 0.0).unwrap();
            for &u in &seq {
                let v = lit.quantize(u);
                prop_assert!(in_omega(v, u_min, eps, true));
                let w = log.quantize(u);
                prop_assert!(in_omega(w, u_min, eps, false));
                if u.abs() > u_min {
                    prop_assert!((w - u).abs() <= eps * u.abs() * (1.0 + 1e-12));
                } else {
                    prop_assert!((w - u).abs() <= u_min * (1.0 + 1e-12));
                }
            }
        }

        /// Every quantizer at the edges of its documented ranges (ε from 1e-9 to 1 − 1e-9,
        /// u_min over the whole normal f64 range, any finite input): the output is finite, a
        /// level of Ω (the codec finds its index and maps it back bitwise), and within
        /// Lemma 1's bound up to the rounding of the level exponent (i − 1)·ln(1/ζ), at most
        /// half an ulp of 1490, 1.2e-13 relative, plus one ulp of |u|.
        #[test]
        fn every_quantizer_at_its_range_edges_stays_finite_in_omega_and_in_sector(
            log_eps in -9.0f64..-1e-9,
            near_one in any::<bool>(),
            log_u_min in -307.0f64..307.0,
            kind in prop_oneof![
                Just(QuantizerKind::Hysteresis),
                Just(QuantizerKind::HysteresisLiteral),
                Just(QuantizerKind::Logarithmic),
            ],
            seq in proptest::collection::vec((any::<bool>(), -320.0f64..308.2), 1..100),
        ) {
            let e = libm::pow(10.0, log_eps);
            let eps = if near_one { (1.0 - e).max(0.5) } else { e.max(EPSILON_MIN) };
            let u_min = libm::pow(10.0, log_u_min);
            let p = QuantizerParams { kind, u_min, epsilon: eps, step: 1.0 };
            let codec = LevelCodec::new(&p);
            let mut q = AnyQuantizer::new(&p, 0.0).unwrap();
            for &(neg, lu) in &seq {
                let a = libm::pow(10.0, lu).min(Real::MAX);
                let u = if neg { -a } else { a };
                let v = q.quantize(u);
                prop_assert!(v.is_finite(), "u={} v={}", u, v);
                let n = codec.index_of(v);
                prop_assert!(n.is_some(), "v={} not a level", v);
                prop_assert_eq!(codec.value(n.unwrap()).map(Real::abs), Some(v.abs()));
                let err = (v - u).abs();
                let slack = 1.2e-13 * a + 2.0 * Real::EPSILON * a;
                // (the sector holds where the nearest level is finite: not within 1 + ε of MAX)
                let sector = kind == QuantizerKind::Hysteresis || kind == QuantizerKind::Logarithmic;
                if sector && a <= Real::MAX / 2.0 {
                    if a > u_min {
                        prop_assert!(err <= eps * a + slack, "u={} v={} err/εu={}", u, v, err / (eps * a));
                    } else {
                        prop_assert!(err <= u_min, "u={} v={}", u, v);
                    }
                }
            }
        }

        #[test]
        fn uniform_error_is_at_most_half_a_step(step in 0.001f64..1.0, u in -30.0f64..30.0) {
            let mut q = Uniform::new(step, 0.0).unwrap();
            prop_assert!((q.quantize(u) - u).abs() <= step / 2.0 * (1.0 + 1e-9));
        }
    }
}
