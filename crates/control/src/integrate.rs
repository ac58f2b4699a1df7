//! ODE integrators for the sampled-data loop (SPEC §6 step 4).
//!
//! The loop holds the input constant over each control period `[t_k, t_{k+1}]` and calls an
//! integrator once per period, so every integrator here advances the state over one interval
//! and stops exactly at its end, `t_{k+1}`:
//!
//! - [`Rk4`]: the classic fourth-order Runge–Kutta method with a fixed number of equal
//!   substeps per interval.
//! - [`Dopri5`]: the adaptive Dormand–Prince 5(4) pair (J. R. Dormand, P. J. Prince, "A family
//!   of embedded Runge–Kutta formulae", J. Comput. Appl. Math. 6(1), 1980; step control as in
//!   E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I*, 2nd ed.,
//!   Springer 1993, §II.4 and the DOPRI5 code). It restarts at every interval because the
//!   held input, and with it the right-hand side, jumps at the interval boundaries.
//!
//! [`Integrator`] selects one of them at run time. The state is a fixed-size array
//! `[Real; N]`, so no integrator allocates.
//!
//! A non-finite state is never handed back: on any error, `x` keeps the last accepted state and
//! the error says at which time and in which component the trouble appeared.

use helictl_core::Real;

/// A right-hand side `ẋ = f(t, x)` of an ODE with an `N`-component state.
///
/// Any `FnMut(Real, &[Real; N]) -> [Real; N]` closure is one; the closure typically captures
/// the plant parameters and the input held over the current interval.
pub trait Rhs<const N: usize> {
    /// Returns `f(t, x)`.
    fn eval(&mut self, t: Real, x: &[Real; N]) -> [Real; N];
}

impl<const N: usize, F> Rhs<N> for F
where
    F: FnMut(Real, &[Real; N]) -> [Real; N],
{
    fn eval(&mut self, t: Real, x: &[Real; N]) -> [Real; N] {
        self(t, x)
    }
}

/// Work done by one call to an integrator's `advance`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepStats {
    /// Number of right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Number of accepted steps.
    pub accepted: u64,
    /// Number of rejected trial steps (always 0 for [`Rk4`]).
    pub rejected: u64,
}

impl core::ops::AddAssign for StepStats {
    fn add_assign(&mut self, rhs: Self) {
        self.rhs_evals += rhs.rhs_evals;
        self.accepted += rhs.accepted;
        self.rejected += rhs.rejected;
    }
}

/// Why an integrator could not reach the end of its interval.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    /// State component `index` (0-based), or its derivative, became NaN or infinite at time
    /// `t`.
    #[error(
        "state component x[{index}] became non-finite (NaN or infinite) at t = {t} s; \
         the trajectory diverged or the right-hand side returned a non-finite value"
    )]
    NonFinite {
        /// Time (s) of the state that was non-finite.
        t: Real,
        /// Index of the first non-finite state component, in `0..N`.
        index: usize,
    },
    /// The adaptive step size fell below the resolution of the time axis.
    #[error(
        "step size h = {h:e} s underflowed at t = {t} s (it must stay above ~16 ulp of t); \
         the solution is singular or very stiff there; loosen rtol/atol or check the model"
    )]
    StepSizeUnderflow {
        /// Time (s) reached.
        t: Real,
        /// Step size (s) that was too small.
        h: Real,
    },
    /// The adaptive integrator needed more than `max_steps` trial steps in one interval.
    #[error(
        "more than max_steps = {max_steps} steps in one interval, stopped at t = {t} s; \
         raise max_steps or loosen rtol/atol"
    )]
    TooManySteps {
        /// Time (s) reached.
        t: Real,
        /// The limit that was hit.
        max_steps: u32,
    },
}

/// Index of the first non-finite component of `x`, if any.
fn first_non_finite<const N: usize>(x: &[Real; N]) -> Option<usize> {
    x.iter().position(|v| !v.is_finite())
}

/// `x + h · Σ_j a_j k_j`, the input of a Runge–Kutta stage.
#[inline(always)]
fn stage<const N: usize, const S: usize>(
    x: &[Real; N],
    h: Real,
    a: [Real; S],
    k: [&[Real; N]; S],
) -> [Real; N] {
    let mut y = *x;
    for (i, yi) in y.iter_mut().enumerate() {
        // −0 is the identity of addition (+0 is not, for −0 terms), so the first term is
        // taken as it is instead of added to a zero: one addition fewer on the critical path
        // from one stage to the next; the sum is the same apart from the sign of a zero.
        let mut s = -0.0;
        for j in 0..S {
            s += a[j] * k[j][i];
        }
        *yi += h * s;
    }
    y
}

/// Classic fourth-order Runge–Kutta with `substeps` equal steps per interval.
///
/// One step from `t_a` to `t_b`, `h = t_b − t_a`:
///
/// ```text
/// k1 = f(t_a, x)            k2 = f(t_a + h/2, x + h/2 k1)
/// k3 = f(t_a + h/2, x + h/2 k2)   k4 = f(t_b, x + h k3)
/// x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
/// ```
///
/// The substep boundaries are `t_i = t0 + i·(t1 − t0)/substeps`, with the last one exactly
/// `t1`, so `substeps = m` over `[t0, t1]` gives bitwise the same result as `m` calls with
/// `substeps = 1` over those sub-intervals. The global error is O(h⁴); it costs
/// `4·substeps` evaluations of `f` per interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rk4 {
    /// Number of equal steps per interval; 0 is treated as 1. Default 1 (SPEC §6: one
    /// step per sample period is at round-off with a 1 ms hold).
    pub substeps: u32,
}

impl Default for Rk4 {
    fn default() -> Self {
        Self { substeps: 1 }
    }
}

impl Rk4 {
    /// Advances `x` from `t0` to `t1` (either direction) in `substeps` equal steps.
    ///
    /// Returns [`IntegrateError::NonFinite`] with the time of the first non-finite state (or
    /// `t0` if `x` is non-finite on entry); `x` then holds the last finite state.
    pub fn advance<const N: usize, R: Rhs<N>>(
        &self,
        f: &mut R,
        t0: Real,
        t1: Real,
        x: &mut [Real; N],
    ) -> Result<StepStats, IntegrateError> {
        if let Some(index) = first_non_finite(x) {
            return Err(IntegrateError::NonFinite { t: t0, index });
        }
        let mut stats = StepStats::default();
        if t1 == t0 {
            return Ok(stats);
        }
        let n = self.substeps.max(1);
        let h = (t1 - t0) / Real::from(n);
        let mut ta = t0;
        for i in 1..=n {
            let tb = if i == n { t1 } else { t0 + Real::from(i) * h };
            let x_new = rk4_step(f, ta, tb, x);
            stats.rhs_evals += 4;
            if let Some(index) = first_non_finite(&x_new) {
                return Err(IntegrateError::NonFinite { t: tb, index });
            }
            stats.accepted += 1;
            *x = x_new;
            ta = tb;
        }
        Ok(stats)
    }
}

/// One classic RK4 step from `ta` to `tb`.
#[inline]
fn rk4_step<const N: usize, R: Rhs<N>>(f: &mut R, ta: Real, tb: Real, x: &[Real; N]) -> [Real; N] {
    let h = tb - ta;
    let half = 0.5 * h;
    let tm = ta + half;
    let k1 = f.eval(ta, x);
    // x + (h/2)·k is `stage(x, h, [0.5], [k])` exactly (halving is exact) with one
    // multiplication fewer between two evaluations of f.
    let k2 = f.eval(tm, &stage(x, half, [1.0], [&k1]));
    let k3 = f.eval(tm, &stage(x, half, [1.0], [&k2]));
    let k4 = f.eval(tb, &stage(x, h, [1.0], [&k3]));
    stage(
        x,
        h,
        [1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0],
        [&k1, &k2, &k3, &k4],
    )
}

// Dormand–Prince 5(4) tableau (Hairer–Nørsett–Wanner, Table II.5.2): the nodes c2…c5 (c6 =
// c7 = 1), the rows of A below the diagonal, the fifth-order weights b (also row 7 of A,
// FSAL; b2 = b7 = 0) and the error weights e = b − b̂ (fifth minus embedded fourth order;
// e2 = 0).
#[rustfmt::skip]
mod dopri {
    use super::Real;
    pub const C: [Real; 4] = [1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0];
    pub const A2: [Real; 1] = [1.0 / 5.0];
    pub const A3: [Real; 2] = [3.0 / 40.0, 9.0 / 40.0];
    pub const A4: [Real; 3] = [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0];
    pub const A5: [Real; 4] = [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0];
    pub const A6: [Real; 5] =
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0];
    /// b1, b3, b4, b5, b6.
    pub const B: [Real; 5] = [35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
    /// e1, e3, e4, e5, e6, e7.
    pub const E: [Real; 6] =
        [71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];
}
use dopri::{A2, A3, A4, A5, A6, B, C, E};

/// Step-size controller: safety factor and the limits of the change factor.
const SAFETY: Real = 0.9;
const FAC_MIN: Real = 0.2;
const FAC_MAX: Real = 10.0;
/// The last step may be stretched by up to this factor to land on `t1`, so that rounding in
/// `t1 − t0` never leaves a sliver of a step at the end of an interval.
const LAST_STEP_STRETCH: Real = 1.01;

/// Adaptive Dormand–Prince 5(4) with error-per-step control, restarted at every interval.
///
/// Each trial step of size `h` from `(t, x)` evaluates the seven stages of the standard
/// tableau and advances with the fifth-order solution `x⁺` (local extrapolation). The error
/// estimate is the difference to the embedded fourth-order solution,
/// `e = h Σ_j (b_j − b̂_j) k_j`, measured in the RMS norm
///
/// ```text
/// err = sqrt( (1/N) Σ_i (e_i / sc_i)² ),   sc_i = atol + rtol · max(|x_i|, |x⁺_i|).
/// ```
///
/// The step is accepted if `err ≤ 1`; the next step is `h · clamp(0.9 · err^(−1/5), 0.2, 10)`,
/// not larger than `h` right after a rejection. The seventh stage `f(t + h, x⁺)` is the first
/// stage of the next step (FSAL) inside an interval.
///
/// At every call the first stage is re-evaluated at `t0`, because the input held by the loop
/// changes at the interval boundary; the last step is shortened (or stretched by at most 1%)
/// to land exactly on `t1`, so `f` is never evaluated past `t1` and no interpolation is
/// needed. The step size the controller wanted at the end of an interval is kept as the first
/// guess for the next one; without one (new integrator or after [`Dopri5::reset`]) the
/// initial step comes from Hairer's heuristic (HNW I, §II.4, "Starting step size"), at the
/// cost of one extra evaluation of `f`.
///
/// Requires `rtol ≥ 0`, `atol ≥ 0`, not both 0 (`atol > 0` if the state can pass through 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Dopri5 {
    /// Relative tolerance per step. Default 1e-8 (SPEC §9).
    pub rtol: Real,
    /// Absolute tolerance per step, in state units (rad, rad/s). Default 1e-10 (SPEC §9).
    pub atol: Real,
    /// Maximum number of trial steps (accepted plus rejected) per interval. Default 100 000.
    pub max_steps: u32,
    /// Step size carried from the previous interval as a first guess; 0 = none.
    h_suggest: Real,
}

impl Default for Dopri5 {
    fn default() -> Self {
        Self::new(1e-8, 1e-10)
    }
}

impl Dopri5 {
    /// An integrator with the given tolerances, `max_steps = 100_000` and no step-size guess.
    pub fn new(rtol: Real, atol: Real) -> Self {
        Self {
            rtol,
            atol,
            max_steps: 100_000,
            h_suggest: 0.0,
        }
    }

    /// Forgets the step size carried between intervals (call it when the state jumps, e.g. at
    /// the start of a new run).
    pub fn reset(&mut self) {
        self.h_suggest = 0.0;
    }

    /// The step size (s) that will be tried first in the next interval; 0 if none.
    pub fn step_suggestion(&self) -> Real {
        self.h_suggest
    }

    /// Advances `x` from `t0` to `t1` (either direction), landing exactly on `t1`.
    ///
    /// On error `x` holds the last accepted state. A trial step that produces a non-finite
    /// value is rejected and retried five times shorter, because it may have stepped out of
    /// the region where `f` is defined; [`IntegrateError::NonFinite`] is returned once the
    /// step cannot shrink any further (or at once if `x` or `f(t0, x)` is non-finite).
    pub fn advance<const N: usize, R: Rhs<N>>(
        &mut self,
        f: &mut R,
        t0: Real,
        t1: Real,
        x: &mut [Real; N],
    ) -> Result<StepStats, IntegrateError> {
        if let Some(index) = first_non_finite(x) {
            return Err(IntegrateError::NonFinite { t: t0, index });
        }
        debug_assert!(t0.is_finite() && t1.is_finite(), "interval [{t0}, {t1}]");
        let mut stats = StepStats::default();
        if t1 == t0 || N == 0 {
            return Ok(stats);
        }
        let dir = (t1 - t0).signum();
        let span = (t1 - t0).abs();

        // Restart: the held input changed, so no FSAL from the previous interval.
        let mut k1 = f.eval(t0, x);
        stats.rhs_evals += 1;
        if let Some(index) = first_non_finite(&k1) {
            return Err(IntegrateError::NonFinite { t: t0, index });
        }
        let mut h = if self.h_suggest > 0.0 {
            self.h_suggest
        } else {
            self.initial_step(f, t0, t1, x, &k1, &mut stats)
        }
        .min(span);

        let mut t = t0;
        let mut steps: u32 = 0;
        let mut after_reject = false;
        loop {
            if steps >= self.max_steps {
                return Err(IntegrateError::TooManySteps {
                    t,
                    max_steps: self.max_steps,
                });
            }
            steps += 1;
            let step = StepPlan::new(t, t1, h, dir)?;
            let hs = dir * step.h_try;
            let trial = self.trial(f, t, step.t_new, hs, x, &k1);
            stats.rhs_evals += 6;
            let err = match trial.err {
                Ok(err) => err,
                Err(index) => {
                    stats.rejected += 1;
                    h = FAC_MIN * step.h_try;
                    after_reject = true;
                    if h < step.h_min {
                        return Err(IntegrateError::NonFinite {
                            t: step.t_new,
                            index,
                        });
                    }
                    continue;
                }
            };
            if err <= 1.0 {
                stats.accepted += 1;
                *x = trial.x_new;
                k1 = trial.k7;
                t = step.t_new;
                let h_new = step.h_try * accept_factor(err, after_reject);
                if step.last {
                    // A shortened last step says little about the step the solution allows,
                    // so keep the larger of the two estimates.
                    self.h_suggest = if step.h_try < h { h_new.max(h) } else { h_new };
                    return Ok(stats);
                }
                h = h_new;
                after_reject = false;
            } else {
                stats.rejected += 1;
                // NaN-free here: err is finite and > 1.
                h = step.h_try * (SAFETY * err.powf(-0.2)).max(FAC_MIN);
                after_reject = true;
            }
        }
    }

    /// One trial step of size `hs` (signed) from `(t, x)` with first stage `k1`: the seven
    /// stages of the tableau, the fifth-order solution and the RMS error estimate.
    #[inline(always)]
    fn trial<const N: usize, R: Rhs<N>>(
        &self,
        f: &mut R,
        t: Real,
        t_new: Real,
        hs: Real,
        x: &[Real; N],
        k1: &[Real; N],
    ) -> Trial<N> {
        let k2 = f.eval(t + C[0] * hs, &stage(x, hs, A2, [k1]));
        let k3 = f.eval(t + C[1] * hs, &stage(x, hs, A3, [k1, &k2]));
        let k4 = f.eval(t + C[2] * hs, &stage(x, hs, A4, [k1, &k2, &k3]));
        let k5 = f.eval(t + C[3] * hs, &stage(x, hs, A5, [k1, &k2, &k3, &k4]));
        let k6 = f.eval(t_new, &stage(x, hs, A6, [k1, &k2, &k3, &k4, &k5]));
        let x_new = stage(x, hs, B, [k1, &k3, &k4, &k5, &k6]);
        let k7 = f.eval(t_new, &x_new);

        let mut sum = 0.0;
        let mut bad = None;
        for i in 0..N {
            let [e1, e3, e4, e5, e6, e7] = E;
            let e =
                hs * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
            if bad.is_none() && !(x_new[i].is_finite() && e.is_finite()) {
                bad = Some(i);
            }
            let sc = self.atol + self.rtol * x[i].abs().max(x_new[i].abs());
            sum += (e / sc) * (e / sc);
        }
        let err = match bad {
            Some(index) => Err(index),
            None => Ok((sum / N as Real).sqrt()),
        };
        Trial { x_new, k7, err }
    }

    /// Hairer's starting step size (HNW I, §II.4; DOPRI5's `HINIT`), with `p = 5`:
    /// `h0 = 0.01 ‖x0‖/‖f0‖`, one explicit Euler step to estimate `‖f'‖`, then
    /// `h = min(100 h0, (0.01 / max(‖f0‖, ‖f'‖))^(1/5), span)`, all norms scaled by
    /// `atol + rtol |x0_i|`.
    fn initial_step<const N: usize, R: Rhs<N>>(
        &self,
        f: &mut R,
        t0: Real,
        t1: Real,
        x0: &[Real; N],
        f0: &[Real; N],
        stats: &mut StepStats,
    ) -> Real {
        let dir = (t1 - t0).signum();
        let span = (t1 - t0).abs();
        let sc = |i: usize| self.atol + self.rtol * x0[i].abs();
        let d0 = rms_of::<N>(|i| x0[i] / sc(i));
        let d1 = rms_of::<N>(|i| f0[i] / sc(i));
        let h0 = if d0 < 1e-10 || d1 < 1e-10 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
        .min(span);
        let x1 = stage(x0, dir * h0, [1.0], [f0]);
        let f1 = f.eval(t0 + dir * h0, &x1);
        stats.rhs_evals += 1;
        let d2 = rms_of::<N>(|i| (f1[i] - f0[i]) / sc(i)) / h0;
        if !d2.is_finite() {
            return h0;
        }
        let d12 = d1.max(d2);
        let h1 = if d12 <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d12).powf(0.2)
        };
        (100.0 * h0).min(h1).min(span)
    }
}

/// The size of the next trial step of [`Dopri5::advance`] and where it lands.
struct StepPlan {
    /// The step's length (unsigned): `h`, or what remains of the interval for the last step.
    h_try: Real,
    /// Whether this step lands on `t1` (what remains is at most [`LAST_STEP_STRETCH`]·h).
    last: bool,
    /// The shortest step that still moves `t` in floating point.
    h_min: Real,
    /// The time the step reaches: `t1` exactly for the last step.
    t_new: Real,
}

impl StepPlan {
    /// The step of length `h` from `t` towards `t1` (direction `dir`, ±1), or [`IntegrateError::StepSizeUnderflow`]
    /// when a step that is not the last is too short to move `t`.
    #[inline(always)]
    fn new(t: Real, t1: Real, h: Real, dir: Real) -> Result<StepPlan, IntegrateError> {
        let remaining = (t1 - t).abs();
        let last = remaining <= LAST_STEP_STRETCH * h;
        let h_try = if last { remaining } else { h };
        let h_min = (16.0 * Real::EPSILON * t.abs().max(t1.abs())).max(Real::MIN_POSITIVE);
        if !last && h_try < h_min {
            return Err(IntegrateError::StepSizeUnderflow { t, h: h_try });
        }
        let t_new = if last { t1 } else { t + dir * h_try };
        Ok(StepPlan {
            h_try,
            last,
            h_min,
            t_new,
        })
    }
}

/// One trial step of [`Dopri5`]: the fifth-order solution, the FSAL stage `f(t_new, x_new)`
/// and the scaled RMS error (or the first component that is not finite).
struct Trial<const N: usize> {
    x_new: [Real; N],
    k7: [Real; N],
    err: Result<Real, usize>,
}

/// The step-size factor after an accepted step with error `err ≤ 1`:
/// `clamp(0.9 · err^(−1/5), 0.2, 10)` (10 for a zero error), at most 1 right after a
/// rejection.
#[inline(always)]
fn accept_factor(err: Real, after_reject: bool) -> Real {
    let fac = if err == 0.0 {
        FAC_MAX
    } else {
        (SAFETY * err.powf(-0.2)).clamp(FAC_MIN, FAC_MAX)
    };
    if after_reject { fac.min(1.0) } else { fac }
}

/// `sqrt((1/N) Σ_i v(i)²)`.
fn rms_of<const N: usize>(v: impl Fn(usize) -> Real) -> Real {
    ((0..N).map(|i| v(i) * v(i)).sum::<Real>() / N as Real).sqrt()
}

/// The integrator of a run, chosen by the scenario (`integrator = "rk4" | "dopri5"`).
#[derive(Debug, Clone, PartialEq)]
pub enum Integrator {
    /// Fixed-step classic Runge–Kutta.
    Rk4(Rk4),
    /// Adaptive Dormand–Prince 5(4).
    Dopri5(Dopri5),
}

impl Default for Integrator {
    fn default() -> Self {
        Self::Rk4(Rk4::default())
    }
}

impl From<Rk4> for Integrator {
    fn from(value: Rk4) -> Self {
        Self::Rk4(value)
    }
}

impl From<Dopri5> for Integrator {
    fn from(value: Dopri5) -> Self {
        Self::Dopri5(value)
    }
}

impl Integrator {
    /// Advances `x` from `t0` to `t1` with the selected method; see [`Rk4::advance`] and
    /// [`Dopri5::advance`].
    pub fn advance<const N: usize, R: Rhs<N>>(
        &mut self,
        f: &mut R,
        t0: Real,
        t1: Real,
        x: &mut [Real; N],
    ) -> Result<StepStats, IntegrateError> {
        match self {
            Self::Rk4(m) => m.advance(f, t0, t1, x),
            Self::Dopri5(m) => m.advance(f, t0, t1, x),
        }
    }

    /// Forgets any state carried between intervals (a no-op for [`Rk4`]).
    pub fn reset(&mut self) {
        if let Self::Dopri5(m) = self {
            m.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Error of RK4 with `n` substeps over [0, t_end] against `exact`, max over components.
    fn rk4_error<const N: usize>(
        f: &mut impl Rhs<N>,
        x0: [Real; N],
        t_end: Real,
        n: u32,
        exact: [Real; N],
    ) -> Real {
        let mut x = x0;
        Rk4 { substeps: n }.advance(f, 0.0, t_end, &mut x).unwrap();
        x.iter()
            .zip(exact.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, Real::max)
    }

    fn assert_fourth_order<const N: usize>(
        f: &mut impl Rhs<N>,
        x0: [Real; N],
        t_end: Real,
        exact: [Real; N],
    ) {
        // Coarse steps are still pre-asymptotic; 256 steps keep the error far above rounding.
        for n in [32, 64, 128] {
            let e1 = rk4_error(f, x0, t_end, n, exact);
            let e2 = rk4_error(f, x0, t_end, 2 * n, exact);
            let ratio = e1 / e2;
            assert!(
                (14.0..=18.0).contains(&ratio),
                "n = {n}: error {e1:e} -> {e2:e}, ratio {ratio} not ≈ 16"
            );
        }
    }

    #[test]
    fn rk4_is_fourth_order_on_linear_decay() {
        let lambda = -2.0;
        let mut f = |_t: Real, x: &[Real; 1]| [lambda * x[0]];
        assert_fourth_order(&mut f, [1.0], 2.0, [(lambda * 2.0).exp()]);
    }

    #[test]
    fn rk4_is_fourth_order_on_nonlinear_problems() {
        // x' = −x², x(0) = 1: x(t) = 1/(1 + t).
        let mut f = |_t: Real, x: &[Real; 1]| [-x[0] * x[0]];
        assert_fourth_order(&mut f, [1.0], 4.0, [1.0 / 5.0]);
        // Forced oscillator x' = v, v' = −x + t (exercises the stage times), x(0) = 1, v(0) = 0:
        // x(t) = t + cos t − sin t.
        let mut g = |t: Real, x: &[Real; 2]| [x[1], -x[0] + t];
        let te: Real = 3.0;
        assert_fourth_order(
            &mut g,
            [1.0, 0.0],
            te,
            [te + te.cos() - te.sin(), 1.0 - te.sin() - te.cos()],
        );
    }

    #[test]
    fn rk4_substeps_match_separate_intervals_bitwise() {
        let mut f = |t: Real, x: &[Real; 2]| [x[1], -4.0 * x[0].sin() + (3.0 * t).cos()];
        let (t0, t1) = (0.0, 1e-3);
        let mut a = [0.3, -0.2];
        let stats = Rk4 { substeps: 4 }.advance(&mut f, t0, t1, &mut a).unwrap();
        assert_eq!(
            stats,
            StepStats {
                rhs_evals: 16,
                accepted: 4,
                rejected: 0
            }
        );
        let mut b = [0.3, -0.2];
        let h = (t1 - t0) / 4.0;
        for i in 0..4u32 {
            let ta = t0 + Real::from(i) * h;
            let tb = if i == 3 {
                t1
            } else {
                t0 + Real::from(i + 1) * h
            };
            Rk4 { substeps: 1 }.advance(&mut f, ta, tb, &mut b).unwrap();
        }
        assert_eq!(a, b);
    }

    #[test]
    fn rk4_lands_on_t1_and_zero_substeps_is_one() {
        let mut last_t = Real::NAN;
        let mut f = |t: Real, x: &[Real; 1]| {
            last_t = t;
            [x[0]]
        };
        let (t0, t1) = (0.1, 0.3);
        let mut x = [1.0];
        let s = Rk4 { substeps: 0 }.advance(&mut f, t0, t1, &mut x).unwrap();
        assert_eq!(s.accepted, 1);
        assert_eq!(last_t.to_bits(), t1.to_bits());
    }

    /// A method of order p is exact (to rounding) on ẋ = g(t) for g a polynomial of degree
    /// below p: its nodes c_i and weights b_i are then a quadrature rule of that degree,
    /// Σ b_i c_i^k = 1/(k+1). Dormand–Prince (order 5) on degree 4 and RK4 (order 4) on
    /// degree 3, with tolerances so loose that only that exactness can make the result
    /// this good: a wrong node or weight of either tableau fails it.
    #[test]
    fn the_tableaus_integrate_polynomials_in_t_exactly() {
        // ∫₀² (5t⁴ − 3t³ + 2t − 1) dt = 32 − 12 + 4 − 2 = 22
        let quartic = |t: Real, _: &[Real; 1]| [5.0 * t.powi(4) - 3.0 * t.powi(3) + 2.0 * t - 1.0];
        let mut x = [0.0];
        let mut dp = Dopri5::new(1e-2, 1e-2);
        dp.advance(&mut { quartic }, 0.0, 2.0, &mut x).unwrap();
        assert!((x[0] - 22.0).abs() < 1e-12, "Dormand–Prince: {}", x[0]);
        // ∫₀² (4t³ − 3t² + 2t − 1) dt = 16 − 8 + 4 − 2 = 10, in one RK4 step
        let cubic = |t: Real, _: &[Real; 1]| [4.0 * t.powi(3) - 3.0 * t * t + 2.0 * t - 1.0];
        let mut x = [0.0];
        Rk4 { substeps: 1 }
            .advance(&mut { cubic }, 0.0, 2.0, &mut x)
            .unwrap();
        assert!((x[0] - 10.0).abs() < 1e-13, "RK4: {}", x[0]);
    }

    /// A stage's sum starts from −0, the identity of addition: a component that is −0 with
    /// a derivative of −0 stays −0 (the trace prints it as such), as x + h·0 does.
    #[test]
    fn a_negative_zero_state_with_a_zero_derivative_stays_negative_zero() {
        let still = |_: Real, _: &[Real; 2]| [-0.0, -0.0];
        let mut x = [-0.0, 1.0];
        Rk4 { substeps: 2 }
            .advance(&mut { still }, 0.0, 0.5, &mut x)
            .unwrap();
        assert_eq!(x[0].to_bits(), (-0.0f64).to_bits());
        assert_eq!(x[1], 1.0);
    }

    /// The step-size control on a smooth problem: the next step grows from an accepted one
    /// by the factor of the error estimate, so few trials are rejected (18 of 267 here).
    #[test]
    fn dopri5_step_control_on_a_smooth_problem() {
        let f = |_t: Real, x: &[Real; 2]| [x[1], -x[0]];
        let mut s = Dopri5::new(1e-8, 1e-10);
        let mut x = [1.0, 0.0];
        let st = s.advance(&mut { f }, 0.0, 20.0, &mut x).unwrap();
        assert!(st.accepted > 20 && st.accepted < 2000, "{st:?}");
        assert!(st.rejected * 5 <= st.accepted, "{st:?}");
        // each trial, rejected or not, is six evaluations; the start heuristic two more
        assert_eq!(st.rhs_evals, 2 + 6 * (st.accepted + st.rejected), "{st:?}");
        // the tolerance is relative: the same oscillator 2¹⁰ times larger (an exact scaling,
        // with a negligible absolute tolerance) takes exactly the same steps
        let run = |x0: Real| {
            let mut s = Dopri5::new(1e-8, 1e-20);
            let mut x = [x0, x0];
            let st = s.advance(&mut { f }, 0.0, 20.0, &mut x).unwrap();
            (st, x[0] / x0)
        };
        let (small, big) = (run(1.0), run(1024.0));
        assert_eq!(small.0, big.0);
        assert!((small.1 - big.1).abs() < 1e-12, "{small:?} {big:?}");
        assert!((x[0] - Real::cos(20.0)).abs() < 1e-6, "{x:?}");
    }

    /// A trial whose stages turn non-finite (here: the right-hand side refuses |x| > 10, as
    /// a model outside its range would) is rejected and retried shorter, and counted: every
    /// trial costs six evaluations, accepted or rejected.
    #[test]
    fn dopri5_retries_and_counts_a_non_finite_trial() {
        let nan_seen = std::cell::Cell::new(0u32);
        let mut f = |_t: Real, x: &[Real; 1]| {
            if x[0].abs() > 10.0 {
                nan_seen.set(nan_seen.get() + 1);
                [Real::NAN]
            } else {
                [-100.0 * x[0]]
            }
        };
        let mut s = Dopri5::new(1e-6, 1e-9);
        // a first guess far too long for the decay rate: its stages overshoot
        s.h_suggest = 1.0;
        let mut x = [1.0];
        let st = s.advance(&mut f, 0.0, 0.1, &mut x).unwrap();
        assert!(nan_seen.get() > 0, "the non-finite path was taken");
        assert!(st.rejected >= 1, "{st:?}");
        assert_eq!(st.rhs_evals, 1 + 6 * (st.accepted + st.rejected), "{st:?}");
        assert!((x[0] - Real::exp(-10.0)).abs() < 1e-7, "{x:?}");
    }

    /// A right-hand side that stays non-finite from some state on is reported as such, with
    /// the component, where the integrator cannot get past it.
    #[test]
    fn dopri5_reports_a_right_hand_side_that_turns_non_finite() {
        // ẋ = x from 1, refused above 2 (reached at t = ln 2): the last steps before it have
        // every stage below 2 and only the new state's derivative non-finite
        let f = |_t: Real, x: &[Real; 2]| {
            if x[1] > 2.0 {
                [0.0, Real::NAN]
            } else {
                [0.0, x[1]]
            }
        };
        let mut s = Dopri5::new(1e-8, 1e-10);
        let mut x = [0.0, 1.0];
        match s.advance(&mut { f }, 0.0, 1.0, &mut x) {
            Err(IntegrateError::NonFinite { t, index }) => {
                assert_eq!(index, 1);
                assert!((t - Real::ln(2.0)).abs() < 1e-3, "at t = {t}");
            }
            other => panic!("{other:?}"),
        }
    }

    /// The starting step is Hairer's HINIT (HNW I, §II.4), computed here by hand from its
    /// definition, in both directions of time, with the span clipping it, with the two
    /// fallbacks (a zero state, a zero derivative) and their thresholds met exactly, with
    /// the 100·h0 cap binding, and on a right-hand side that depends on t.
    #[test]
    fn dopri5_starting_step_is_hairers_hinit() {
        type F<'a> = &'a dyn Fn(Real, [Real; 2]) -> [Real; 2];
        let rms = |v: [Real; 2]| ((v[0] * v[0] + v[1] * v[1]) / 2.0).sqrt();
        let hinit = |s: &Dopri5, x0: [Real; 2], f: F, t0: Real, t1: Real| {
            let (dir, span) = ((t1 - t0).signum(), (t1 - t0).abs());
            let sc = [s.atol + s.rtol * x0[0].abs(), s.atol + s.rtol * x0[1].abs()];
            let f0 = f(t0, x0);
            let d0 = rms([x0[0] / sc[0], x0[1] / sc[1]]);
            let d1 = rms([f0[0] / sc[0], f0[1] / sc[1]]);
            let h0 = if d0 < 1e-10 || d1 < 1e-10 {
                1e-6
            } else {
                0.01 * d0 / d1
            }
            .min(span);
            let f1 = f(
                t0 + dir * h0,
                [x0[0] + dir * h0 * f0[0], x0[1] + dir * h0 * f0[1]],
            );
            let d2 = rms([(f1[0] - f0[0]) / sc[0], (f1[1] - f0[1]) / sc[1]]) / h0;
            let d12 = d1.max(d2);
            let h1 = if d12 <= 1e-15 {
                (h0 * 1e-3).max(1e-6)
            } else {
                (0.01 / d12).powf(0.2)
            };
            (100.0 * h0).min(h1).min(span)
        };
        let mixed = Dopri5::new(1e-6, 1e-9);
        // with rtol = 0 and atol = 1 the norms are the plain RMS: d0 = |v| for x0 = [v, v]
        let plain = Dopri5::new(0.0, 1.0);
        let osc = |_: Real, x: [Real; 2]| [x[1], -4.0 * x[0]];
        // stiff enough that the probe's estimate of ‖f'‖ decides, and nonlinear, so that the
        // direction of the Euler probe step matters
        let quad = |_: Real, x: [Real; 2]| [x[1], -400.0 * x[0] * x[0]];
        let forced = |t: Real, x: [Real; 2]| [x[1], -4.0 * x[0] + t];
        let still = |_: Real, _: [Real; 2]| [0.0, 0.0];
        let tiny = |_: Real, _: [Real; 2]| [1e-10, 1e-10];
        let unit = |_: Real, _: [Real; 2]| [1.0, 1.0];
        for (s, x0, f, span) in [
            (&mixed, [1.0, 0.5], &osc as F, 10.0),
            (&mixed, [0.5, 1.0], &quad, 10.0),
            (&mixed, [0.5, 1.0], &quad, 2.0),
            (&mixed, [0.5, 1.0], &forced, 2.0),
            (&mixed, [3.0, -2.0], &osc, 1e-4),
            (&mixed, [0.0, 0.0], &osc, 10.0),
            (&mixed, [1.0, 0.5], &still, 10.0),
            // d0 and d1 exactly at the fallback's threshold 1e-10: not below it
            (&plain, [1e-10, 1e-10], &unit, 10.0),
            (&plain, [1.0, 1.0], &tiny, 10.0),
            // a small state with a large derivative: h0 = 1e-8, and 100·h0 is the minimum
            (&plain, [1e-6, 1e-6], &unit, 10.0),
        ] {
            for (t0, t1) in [(0.0, span), (5.0, 5.0 - span)] {
                let want = hinit(s, x0, f, t0, t1);
                let mut rhs = |t: Real, x: &[Real; 2]| f(t, *x);
                let mut stats = StepStats::default();
                let f0 = f(t0, x0);
                let got = s.initial_step(&mut rhs, t0, t1, &x0, &f0, &mut stats);
                assert!(
                    (got - want).abs() <= 1e-13 * want,
                    "{x0:?} over {t0} → {t1}: {got:e}, want {want:e}"
                );
                assert_eq!(stats.rhs_evals, 1);
            }
        }
        // the cases above are the ones meant: the threshold cases take the formula, and
        // the cap binds
        assert!((hinit(&plain, [1e-10, 1e-10], &unit, 0.0, 10.0) - 1e-10).abs() < 1e-22);
        assert!((hinit(&plain, [1e-6, 1e-6], &unit, 0.0, 10.0) - 1e-6).abs() < 1e-18);
    }

    /// A carried step longer than the interval is cut to the interval first: what the
    /// interval then suggests for the next one comes from that one short step (at most
    /// FAC_MAX times it), wherever the interval lies on the time axis.
    #[test]
    fn dopri5_cuts_a_carried_step_to_the_interval() {
        let f = |_t: Real, x: &[Real; 2]| [x[1], -x[0]];
        for t0 in [0.0, 100.0, -100.0] {
            let mut s = Dopri5::new(1e-8, 1e-10);
            s.h_suggest = 0.5;
            let mut x = [1.0, 0.0];
            let st = s.advance(&mut { f }, t0, t0 + 1e-3, &mut x).unwrap();
            assert_eq!((st.accepted, st.rejected), (1, 0));
            let next = s.step_suggestion();
            assert!(
                next > 0.0 && next <= FAC_MAX * 1e-3 * (1.0 + 1e-9),
                "{t0}: {next}"
            );
        }
    }

    /// One trial step against the Dormand–Prince tableau written out here (HNW I, Table
    /// II.5.2, with the embedded fourth-order weights b̂ rather than the code's e = b − b̂), on
    /// a right-hand side that depends on both t and x, so that every node c_i and every
    /// coefficient enters: the fifth-order solution, the FSAL stage and the RMS error
    /// `sqrt((1/N) Σ ((x⁵ − x⁴)_i / sc_i)²)`, `sc_i = atol + rtol·max(|x_i|, |x⁵_i|)`.
    #[test]
    fn a_trial_step_is_the_dormand_prince_tableau_by_hand() {
        let f = |t: Real, x: &[Real; 2]| [x[1], -(1.0 + t) * x[0] + 0.5 * t];
        let c = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
        let a: [&[Real]; 7] = [
            &[],
            &[0.2],
            &[3.0 / 40.0, 9.0 / 40.0],
            &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
            &[
                19372.0 / 6561.0,
                -25360.0 / 2187.0,
                64448.0 / 6561.0,
                -212.0 / 729.0,
            ],
            &[
                9017.0 / 3168.0,
                -355.0 / 33.0,
                46732.0 / 5247.0,
                49.0 / 176.0,
                -5103.0 / 18656.0,
            ],
            &[
                35.0 / 384.0,
                0.0,
                500.0 / 1113.0,
                125.0 / 192.0,
                -2187.0 / 6784.0,
                11.0 / 84.0,
            ],
        ];
        let b5 = a[6];
        let b4 = [
            5179.0 / 57600.0,
            0.0,
            7571.0 / 16695.0,
            393.0 / 640.0,
            -92097.0 / 339200.0,
            187.0 / 2100.0,
            1.0 / 40.0,
        ];
        let (rtol, atol) = (1e-4, 1e-6);
        let s = Dopri5::new(rtol, atol);
        for (t, h, x) in [(0.3, 0.4, [1.0, -0.5]), (2.0, -0.25, [-0.2, 3.0])] {
            let mut k = [[0.0; 2]; 7];
            for i in 0..7 {
                let mut xi = x;
                for (j, aij) in a[i].iter().enumerate() {
                    xi[0] += h * aij * k[j][0];
                    xi[1] += h * aij * k[j][1];
                }
                k[i] = f(t + c[i] * h, &xi);
            }
            let sum = |w: &[Real], n: usize| {
                x[n] + h * (0..w.len()).map(|j| w[j] * k[j][n]).sum::<Real>()
            };
            let x5 = [sum(b5, 0), sum(b5, 1)];
            let x4 = [sum(&b4, 0), sum(&b4, 1)];
            let sc = |n: usize| atol + rtol * x[n].abs().max(x5[n].abs());
            let err = (((x5[0] - x4[0]) / sc(0)).powi(2) + ((x5[1] - x4[1]) / sc(1)).powi(2)) / 2.0;
            let err = err.sqrt();

            let k1 = f(t, &x);
            let trial = s.trial(&mut { f }, t, t + h, h, &x, &k1);
            for n in 0..2 {
                assert!(
                    (trial.x_new[n] - x5[n]).abs() < 1e-14,
                    "t = {t}: {:?} vs {x5:?}",
                    trial.x_new
                );
            }
            assert_eq!(trial.k7, f(t + h, &trial.x_new));
            let got = trial.err.unwrap();
            // x⁵ − x⁴ is a difference of nearly equal numbers here: 1e-8 relative is far
            // above its rounding and far below any change of the norm or the weights
            assert!(
                err > 0.1 && (got - err).abs() < 1e-8 * err,
                "t = {t}: err {got} vs {err}"
            );
        }
    }

    /// The step carried to the next interval after a last step shortened to land on t1 is
    /// the step the interval was using, not the short step's own growth: here every error is
    /// tiny, the step grows by FAC_MAX to 1.25 s, the last step is 0.0625 s and would suggest
    /// only 0.625 s.
    #[test]
    fn a_shortened_last_step_carries_the_step_in_use() {
        let f = |_t: Real, x: &[Real; 1]| [-x[0]];
        let mut s = Dopri5::new(0.0, 1.0);
        s.h_suggest = 0.125;
        let mut x = [1.0];
        let st = s.advance(&mut { f }, 0.0, 0.1875, &mut x).unwrap();
        assert_eq!((st.accepted, st.rejected), (2, 0));
        assert_eq!(s.step_suggestion(), 1.25);
    }

    /// A last step that lands on t1 at full length carries the factor its own error gives,
    /// a shrink included: with the tolerance set so that the one step's error is 0.8, the
    /// suggestion is 0.5 · 0.9 · 0.8^(−1/5), below the 0.5 s tried.
    #[test]
    fn a_full_length_last_step_carries_its_own_factor() {
        let f = |_t: Real, x: &[Real; 2]| [x[1], -x[0]];
        let x0 = [1.0, 0.0];
        // the error of the 0.5 s step with atol = 1, rtol = 0, i.e. the unscaled RMS
        let raw = Dopri5::new(0.0, 1.0)
            .trial(&mut { f }, 0.0, 0.5, 0.5, &x0, &f(0.0, &x0))
            .err
            .unwrap();
        let mut s = Dopri5::new(0.0, raw / 0.8);
        s.h_suggest = 0.5;
        let mut x = x0;
        let st = s.advance(&mut { f }, 0.0, 0.5, &mut x).unwrap();
        assert_eq!((st.accepted, st.rejected), (1, 0));
        let want = 0.5 * 0.9 * Real::powf(0.8, -0.2);
        assert!(
            (s.step_suggestion() - want).abs() < 1e-9,
            "{} vs {want}",
            s.step_suggestion()
        );
    }

    /// After a non-finite trial the step shrinks five times and is tried again as long as it
    /// still moves t: a step of exactly the shortest such length (16 ε |t1| here) is tried,
    /// and succeeds. The right-hand side fails on the first trial's evaluations only.
    #[test]
    fn a_retry_at_exactly_the_shortest_step_is_still_tried() {
        let h_min = 16.0 * Real::EPSILON;
        assert_eq!(FAC_MIN * (5.0 * h_min), h_min, "the test's premise");
        let calls = std::cell::Cell::new(0u32);
        let mut f = |_t: Real, x: &[Real; 1]| {
            calls.set(calls.get() + 1);
            // call 1 is the first stage at t0; calls 2..=7 the first trial
            if (2..=7).contains(&calls.get()) {
                [Real::NAN]
            } else {
                [-x[0]]
            }
        };
        let mut s = Dopri5::new(1e-8, 1e-10);
        s.h_suggest = 5.0 * h_min;
        let mut x = [1.0];
        let st = s.advance(&mut f, 0.0, 1.0, &mut x).unwrap();
        assert_eq!(st.rejected, 1, "{st:?}");
        assert!((x[0] - Real::exp(-1.0)).abs() < 1e-8, "{x:?}");
    }

    /// A right-hand side that is finite at every stage of a step but not at its end point
    /// (the FSAL stage f(t_new, x_new)) makes the trial non-finite like any other stage: it
    /// is retried shorter and reported as [`IntegrateError::NonFinite`] once the step cannot
    /// shrink further, not as a step-size underflow.
    #[test]
    fn a_non_finite_end_point_derivative_is_reported_as_non_finite() {
        let calls = std::cell::Cell::new(0u32);
        let mut f = |_t: Real, x: &[Real; 1]| {
            calls.set(calls.get() + 1);
            // with a carried step (no HINIT probe), trial m's last evaluation is call 6m + 1
            let n = calls.get();
            if n > 1 && (n - 1).is_multiple_of(6) {
                [Real::NAN]
            } else {
                [-x[0]]
            }
        };
        let mut s = Dopri5::new(1e-8, 1e-10);
        s.h_suggest = 0.1;
        let mut x = [1.0];
        match s.advance(&mut f, 0.0, 1.0, &mut x) {
            Err(IntegrateError::NonFinite { t, index }) => {
                assert_eq!(index, 0);
                assert!(t > 0.0 && t < 1e-13, "at t = {t}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(x, [1.0], "the last accepted state is kept");
    }

    /// `From` picks the method given, and the enum's `reset` reaches Dormand–Prince's
    /// carried step.
    #[test]
    fn the_integrator_enum_wraps_the_method_given_and_resets_it() {
        assert_eq!(
            Integrator::from(Rk4 { substeps: 7 }),
            Integrator::Rk4(Rk4 { substeps: 7 })
        );
        let dp = Dopri5::new(1e-6, 1e-9);
        assert_eq!(Integrator::from(dp.clone()), Integrator::Dopri5(dp));
        let mut i = Integrator::from(Dopri5::new(1e-8, 1e-10));
        let f = |_t: Real, x: &[Real; 2]| [x[1], -x[0]];
        let mut x = [1.0, 0.0];
        i.advance(&mut { f }, 0.0, 0.5, &mut x).unwrap();
        let Integrator::Dopri5(d) = &i else { panic!() };
        assert!(d.step_suggestion() > 0.0);
        i.reset();
        let Integrator::Dopri5(d) = &i else { panic!() };
        assert_eq!(d.step_suggestion(), 0.0);
    }

    /// The work of several calls adds up field by field (what a caller totalling the
    /// stats of a run relies on).
    #[test]
    fn step_stats_add_field_by_field() {
        let mut a = StepStats {
            rhs_evals: 7,
            accepted: 2,
            rejected: 1,
        };
        a += StepStats {
            rhs_evals: 30,
            accepted: 5,
            rejected: 4,
        };
        assert_eq!(
            a,
            StepStats {
                rhs_evals: 37,
                accepted: 7,
                rejected: 5
            }
        );
    }

    /// Dormand–Prince over `intervals` consecutive sample periods of length `ts`, as the
    /// sampled loop drives it; checks every evaluation time lies in its interval, the last
    /// evaluation of each interval is exactly at its end, and the first exactly at its start.
    fn dopri_sampled<const N: usize>(
        solver: &mut Dopri5,
        f: impl Fn(Real, &[Real; N]) -> [Real; N],
        x0: [Real; N],
        ts: Real,
        intervals: u32,
    ) -> ([Real; N], StepStats) {
        let mut x = x0;
        let mut total = StepStats::default();
        for k in 0..intervals {
            let t0 = Real::from(k) * ts;
            let t1 = Real::from(k + 1) * ts;
            let mut first = None;
            let mut last = Real::NAN;
            let mut g = |t: Real, x: &[Real; N]| {
                assert!(t >= t0 && t <= t1, "evaluation at {t} outside [{t0}, {t1}]");
                first.get_or_insert(t);
                last = t;
                f(t, x)
            };
            total += solver.advance(&mut g, t0, t1, &mut x).unwrap();
            assert_eq!(first.unwrap().to_bits(), t0.to_bits(), "restart at t0");
            assert_eq!(last.to_bits(), t1.to_bits(), "lands on t1 of interval {k}");
        }
        (x, total)
    }

    #[test]
    fn dopri5_meets_tolerance_on_harmonic_oscillator() {
        let (rtol, atol) = (1e-8, 1e-10);
        let mut s = Dopri5::new(rtol, atol);
        let (x, stats) = dopri_sampled(
            &mut s,
            |_t, x: &[Real; 2]| [x[1], -x[0]],
            [1.0, 0.0],
            0.01,
            1000,
        );
        let te: Real = 10.0;
        let exact = [te.cos(), -te.sin()];
        for i in 0..2 {
            let tol = 10.0 * (atol + rtol * exact[i].abs());
            assert!(
                (x[i] - exact[i]).abs() < tol,
                "x[{i}] = {} vs {}, error {:e} > {tol:e}",
                x[i],
                exact[i],
                (x[i] - exact[i]).abs()
            );
        }
        assert!(stats.accepted >= 1000);
    }

    #[test]
    fn dopri5_meets_tolerance_on_one_long_interval() {
        // Logistic growth x' = x(1 − x), x(0) = 0.1: x(t) = 1/(1 + 9 e^{−t}).
        for (rtol, atol) in [(1e-6, 1e-9), (1e-9, 1e-12)] {
            let mut s = Dopri5::new(rtol, atol);
            let (x, stats) = dopri_sampled(
                &mut s,
                |_t, x: &[Real; 1]| [x[0] * (1.0 - x[0])],
                [0.1],
                8.0,
                1,
            );
            let exact = 1.0 / (1.0 + 9.0 * (-8.0 as Real).exp());
            let err = (x[0] - exact).abs();
            assert!(
                err < 10.0 * (atol + rtol * exact),
                "rtol {rtol}: error {err:e}"
            );
            assert!(stats.accepted > 5, "took {stats:?}");
        }
    }

    #[test]
    fn dopri5_restarts_for_piecewise_constant_input() {
        // x' = −x + u_k with u_k alternating ±1 per period: exact piecewise solution.
        use core::cell::Cell;
        let u = Cell::new(1.0);
        let mut s = Dopri5::new(1e-10, 1e-12);
        let ts = 0.05;
        let mut x = [0.0];
        let mut exact: Real = 0.0;
        for k in 0..40u32 {
            u.set(if k % 2 == 0 { 1.0 } else { -1.0 });
            let mut f = |_t: Real, x: &[Real; 1]| [-x[0] + u.get()];
            let (t0, t1) = (Real::from(k) * ts, Real::from(k + 1) * ts);
            s.advance(&mut f, t0, t1, &mut x).unwrap();
            exact = u.get() + (exact - u.get()) * (-ts).exp();
            assert!((x[0] - exact).abs() < 1e-10, "k = {k}: {} vs {exact}", x[0]);
        }
    }

    #[test]
    fn dopri5_carries_step_and_reset_forgets_it() {
        let f = |_t: Real, x: &[Real; 2]| [x[1], -x[0]];
        let mut a = Dopri5::new(1e-8, 1e-10);
        let mut xa = [1.0, 0.0];
        let first = a.advance(&mut { f }, 0.0, 0.5, &mut xa).unwrap();
        assert!(a.step_suggestion() > 0.0);
        a.reset();
        assert_eq!(a.step_suggestion(), 0.0);
        let mut xb = [1.0, 0.0];
        let again = a.advance(&mut { f }, 0.0, 0.5, &mut xb).unwrap();
        assert_eq!(first, again);
        assert_eq!(xa, xb);
        // With a carried guess, the starting heuristic's extra evaluation is skipped.
        let next = a.advance(&mut { f }, 0.5, 1.0, &mut xb).unwrap();
        assert_eq!(next.rhs_evals, 1 + 6 * (next.accepted + next.rejected));
        assert_eq!(first.rhs_evals, 2 + 6 * (first.accepted + first.rejected));
    }

    #[test]
    fn blow_up_is_an_error_not_a_nan() {
        // x' = x², x(0) = 1 has x = 1/(1 − t): singular at t = 1.
        let f = |_t: Real, x: &[Real; 1]| [x[0] * x[0]];
        for mut integ in [
            Integrator::Rk4(Rk4 { substeps: 4 }),
            Integrator::Dopri5(Dopri5::new(1e-8, 1e-10)),
        ] {
            let mut x = [1.0];
            let ts = 0.01;
            let mut result = Ok(StepStats::default());
            for k in 0..200u32 {
                result = integ.advance(
                    &mut { f },
                    Real::from(k) * ts,
                    Real::from(k + 1) * ts,
                    &mut x,
                );
                if result.is_err() {
                    break;
                }
            }
            let err = result.expect_err("integrated through the singularity");
            assert!(x[0].is_finite(), "{integ:?}: state {x:?}");
            match err {
                IntegrateError::NonFinite { t, index } => {
                    assert_eq!(index, 0);
                    assert!(t > 0.9 && t <= 1.1, "{t}");
                }
                IntegrateError::StepSizeUnderflow { t, .. }
                | IntegrateError::TooManySteps { t, .. } => {
                    // The numerical singularity sits within the global error of t = 1.
                    assert!((t - 1.0).abs() < 1e-6, "{t}");
                }
            }
        }
    }

    /// The time and state index of a `NonFinite` error; any other error fails the test.
    fn non_finite_at(e: &IntegrateError) -> (Real, usize) {
        match *e {
            IntegrateError::NonFinite { t, index } => (t, index),
            ref other => panic!("{other:?}"),
        }
    }

    #[test]
    fn non_finite_is_reported_with_time_and_index() {
        // Component 1 turns NaN once t > 0.5.
        let f = |t: Real, x: &[Real; 2]| [-x[0], if t > 0.5 { Real::NAN } else { 1.0 }];
        let mut x = [1.0, 0.0];
        let e = Rk4 { substeps: 10 }
            .advance(&mut { f }, 0.0, 1.0, &mut x)
            .unwrap_err();
        let (t, index) = non_finite_at(&e);
        assert_eq!(index, 1);
        assert!((t - 0.6).abs() < 1e-12, "{t}");
        assert!(x.iter().all(|v| v.is_finite()));
        assert!((x[1] - 0.5).abs() < 1e-12);
        let msg = e.to_string();
        assert!(msg.contains("x[1]") && msg.contains("0.6"), "{msg}");

        let mut x = [1.0, 0.0];
        let e = Dopri5::new(1e-8, 1e-10)
            .advance(&mut { f }, 0.0, 1.0, &mut x)
            .unwrap_err();
        let (t, index) = non_finite_at(&e);
        assert_eq!(index, 1);
        assert!((t - 0.5).abs() < 1e-9, "{t}");
        assert!(x.iter().all(|v| v.is_finite()));

        // A non-finite state on entry is reported at t0.
        let mut x = [Real::INFINITY, 0.0];
        let e = Dopri5::default()
            .advance(&mut { f }, 0.2, 0.3, &mut x)
            .unwrap_err();
        assert_eq!(e, IntegrateError::NonFinite { t: 0.2, index: 0 });
    }

    #[test]
    fn too_many_steps_is_reported() {
        let mut s = Dopri5::new(1e-12, 1e-14);
        s.max_steps = 5;
        let mut x = [1.0, 0.0];
        let e = s
            .advance(
                &mut |_t: Real, x: &[Real; 2]| [x[1], -x[0]],
                0.0,
                10.0,
                &mut x,
            )
            .unwrap_err();
        match e {
            IntegrateError::TooManySteps { t, max_steps } => {
                assert_eq!(max_steps, 5);
                assert!(t > 0.0 && t < 10.0);
                assert!(e.to_string().contains("max_steps = 5"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn integrates_backwards_and_handles_empty_interval() {
        let f = |_t: Real, x: &[Real; 1]| [x[0]];
        for mut integ in [
            Integrator::Rk4(Rk4 { substeps: 4 }),
            Integrator::from(Dopri5::new(1e-10, 1e-12)),
        ] {
            let mut x = [1.0];
            let s = integ.advance(&mut { f }, 0.4, 0.4, &mut x).unwrap();
            assert_eq!((s, x), (StepStats::default(), [1.0]));
            integ.advance(&mut { f }, 1.0, 0.0, &mut x).unwrap();
            assert!(
                (x[0] - (-1.0 as Real).exp()).abs() < 1e-4,
                "{integ:?}: {}",
                x[0]
            );
            integ.reset();
        }
    }
}
