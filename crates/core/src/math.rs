//! Elementary functions for the inner loops: the RBF basis and the plant's right-hand side.
//!
//! [`exp`] is the algorithm of `libm::exp` (FreeBSD msun `e_exp.c`: reduction
//! `x = k ln2 + r` with `ln2` split in two, the degree-5 Remez rational approximation of
//! `r (e^r + 1)/(e^r − 1)`, scaling by `2^k`) written without branches, so that a loop over
//! the 64 RBF nodes vectorizes. Its results are libm's to the bit but for rare 1-ulp
//! differences (see [`exp`]).
//!
//! [`exp_in_place`] applies [`exp`] to a slice; with the `std` feature on x86-64 the loop
//! runs in a build for AVX2 when the processor has it ([`Avx2`]), with the same bits as
//! results.
//!
//! [`sincos`] inlines libm's sine and cosine kernels for |x| ≤ π/4, with libm's results to the bit.

use crate::Real;

const LN2_HI: Real = Real::from_bits(0x3fe62e42_fee00000);
const LN2_LO: Real = Real::from_bits(0x3dea39ef_35793c76);
const INV_LN2: Real = core::f64::consts::LOG2_E;
const P1: Real = Real::from_bits(0x3fc55555_5555553e);
const P2: Real = Real::from_bits(0xbf66c16c_16bebd93);
const P3: Real = Real::from_bits(0x3f11566a_af25de2c);
const P4: Real = Real::from_bits(0xbebbbd41_c5d26bf1);
const P5: Real = Real::from_bits(0x3e663769_72bea4d0);
/// `1.5·2^52`: adding it rounds `x/ln2` to an integer held in the low mantissa bits.
const SHIFT: Real = 6_755_399_441_055_744.0;
/// Above this `e^x` overflows (`libm::exp` returns +∞).
const OVERFLOW: Real = Real::from_bits(0x40862e42_fefa39ef);
/// Below this `e^x` underflows to 0.
const UNDERFLOW: Real = Real::from_bits(0xc0874910_d52d3051);

/// `e^x` by the algorithm of `libm::exp`, branch-free.
///
/// libm picks the multiple k of ln2 with a cascade of tests (0 for |x| ≤ ln2/2, ±1 up to
/// 1.5 ln2, `trunc(x/ln2 ± ½)` beyond); here k is `x/ln2` rounded to the nearest integer,
/// which is the same k except within an ulp of the half-integers of x/ln2, where both choices
/// leave |r| ≤ ln2/2 up to rounding. The result is libm's to the bit except there, where it
/// may differ by 1 ulp (1 argument in 5·10⁶ in the test below); both are within 1 ulp of
/// e^x. The cascade is what kept a vectorized libm-identical version twice as slow.
#[inline(always)]
pub(crate) fn exp(x0: Real) -> Real {
    // Clamped so that the scale 2^k below stays representable; the selects at the end put
    // libm's values for overflow and underflow back, and NaN passes through the arithmetic.
    let x = x0.clamp(UNDERFLOW, OVERFLOW);
    let kb = x * INV_LN2 + SHIFT;
    let kf = kb - SHIFT; // k = round(x / ln2), |k| ≤ 1075
    let hi = x - kf * LN2_HI; // exact: LN2_HI has 32 trailing zero bits
    let lo = kf * LN2_LO;
    let r = hi - lo;
    let t = r * r;
    let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    // 2^k as the product of two normal powers of two 2^(e1−1023)·2^(e2−1023) with
    // e1 + e2 = k + 2046, so that k = 1024 and subnormal results (k down to −1075) round
    // once, as libm's scalbn does. Integer shifts of u64 vectorize on SSE2.
    let e = kb
        .to_bits()
        .wrapping_sub(SHIFT.to_bits())
        .wrapping_add(2046);
    let e1 = e >> 1;
    let e2 = e.wrapping_sub(e1);
    let v = y * Real::from_bits(e1 << 52) * Real::from_bits(e2 << 52);
    let v = if x0 > OVERFLOW { Real::INFINITY } else { v };
    if x0 < UNDERFLOW { 0.0 } else { v }
}

/// Below this magnitude a double can have a fractional part (2^52).
const INTEGRAL: Real = 4_503_599_627_370_496.0;

/// `libm::round(x)` (nearest integer, ties away from 0), bitwise, inlined: libm's own
/// `trunc(x + copysign(½ − ¼ε, x))` with the truncation done by a conversion to `i64`,
/// exact below 2^52; larger magnitudes, ±∞ and NaN are returned as they are, as libm does.
/// The RBF basis picks its nearest node with it on every evaluation.
#[inline(always)]
pub(crate) fn round(x: Real) -> Real {
    if x.abs() < INTEGRAL {
        let t = x + (0.5 - 0.25 * Real::EPSILON).copysign(x);
        // `as` truncates toward 0; the sign puts back libm's −0 for t in (−1, 0)
        ((t as i64) as Real).copysign(t)
    } else {
        x
    }
}

/// The proof that the processor has AVX2: [`Avx2::detect`], which asks the processor (once,
/// then cached by std), is the only way to make one, so code that holds an `Avx2` may run
/// AVX2 instructions. Loops over the RBF nodes run in their AVX2 build with it: LLVM
/// vectorizes such loops 4 lanes wide with AVX2 and 2 wide with the baseline SSE2. The AVX2
/// build changes no result: the same IEEE operations run in the same order, and fused
/// multiply-add (which would round differently) is a separate feature that stays off.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2 {
    /// Private: no `Avx2` but from [`Avx2::detect`].
    _detected: (),
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl Avx2 {
    /// The token, when the processor has AVX2.
    #[inline(always)]
    pub(crate) fn detect() -> Option<Avx2> {
        std::is_x86_feature_detected!("avx2").then_some(Avx2 { _detected: () })
    }
}

/// `fn name(avx2: Avx2, args..) -> R { body }`: a safe function whose body is compiled for
/// AVX2 (`#[target_feature(enable = "avx2")]`). It is sound because its first argument is
/// an [`Avx2`], which exists only where the processor has AVX2.
macro_rules! avx2_fn {
    (
        $(#[$meta:meta])*
        fn $name:ident $(<$(const $c:ident : $ct:ty),*>)?
            ($tok:ident : Avx2 $(, $arg:ident : $ty:ty)* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$meta])*
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        #[inline]
        fn $name $(<$(const $c : $ct),*>)? (
            $tok: crate::math::Avx2 $(, $arg: $ty)*
        ) $(-> $ret)? {
            #[target_feature(enable = "avx2")]
            unsafe fn build $(<$(const $c : $ct),*>)? (
                $tok: crate::math::Avx2 $(, $arg: $ty)*
            ) $(-> $ret)? $body
            // SAFETY: the token `Avx2` exists only where the processor has AVX2.
            unsafe { build $(::<$($c),*>)? ($tok $(, $arg)*) }
        }
    };
}
pub(crate) use avx2_fn;

/// `x ← e^x` for every element (see the module docs).
#[inline]
pub(crate) fn exp_in_place(xs: &mut [Real]) {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if let Some(avx2) = Avx2::detect() {
            exp_in_place_avx2(avx2, xs);
            return;
        }
    }
    exp_in_place_generic(xs);
}

#[inline(always)]
fn exp_in_place_generic(xs: &mut [Real]) {
    for x in xs.iter_mut() {
        *x = exp(*x);
    }
}

avx2_fn! {
    /// [`exp_in_place_generic`] compiled with AVX2.
    fn exp_in_place_avx2(_avx2: Avx2, xs: &mut [Real]) {
        exp_in_place_generic(xs);
    }
}

/// The parameters of [`diagonal_gaussians`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Gaussian {
    /// `m`, the mean of the input's components.
    pub mean: Real,
    /// `Σ_k (z_k − m)²`.
    pub spread: Real,
    /// The input's dimension.
    pub dim: Real,
    /// `1/b²`.
    pub inv_width_sq: Real,
}

/// `out_j = e^(−(dim·(m − v_j)² + spread)/b²)` for every node: the RBF basis for centres
/// `v_j·1` (see `RbfNetwork::basis`), in one loop, run in its AVX2 build where available.
#[inline]
pub(crate) fn diagonal_gaussians(out: &mut [Real], values: &[Real], g: Gaussian) {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if let Some(avx2) = Avx2::detect() {
            diagonal_gaussians_avx2(avx2, out, values, g);
            return;
        }
    }
    diagonal_gaussians_generic(out, values, g);
}

#[inline(always)]
fn diagonal_gaussians_generic(out: &mut [Real], values: &[Real], g: Gaussian) {
    for (o, &v) in out.iter_mut().zip(values) {
        let d = g.mean - v;
        *o = exp(-(g.dim * d * d + g.spread) * g.inv_width_sq);
    }
}

avx2_fn! {
    /// [`diagonal_gaussians_generic`] compiled with AVX2.
    fn diagonal_gaussians_avx2(_avx2: Avx2, out: &mut [Real], values: &[Real], g: Gaussian) {
        diagonal_gaussians_generic(out, values, g);
    }
}

/// `out[j₀ + k] = (K·ρ^k)·w_|k|` for every node (the geometric form of the diagonal basis,
/// see `RbfNetwork::basis`): powers of ρ above j₀, of 1/ρ below it, four lanes at a time.
#[inline]
pub(crate) fn geometric_gaussians(out: &mut [Real], j0: usize, k: Real, rho: Real, w: &[Real]) {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if let Some(avx2) = Avx2::detect() {
            geometric_gaussians_avx2(avx2, out, j0, k, rho, w);
            return;
        }
    }
    geometric_gaussians_generic(out, j0, k, rho, w);
}

#[inline(always)]
fn geometric_gaussians_generic(out: &mut [Real], j0: usize, k: Real, rho: Real, w: &[Real]) {
    let n = out.len();
    let (below, above) = out.split_at_mut(j0);
    scaled_powers(above, k, rho, &w[..n - j0]);
    if j0 > 0 {
        let inv = 1.0 / rho;
        scaled_powers_reversed(below, k * inv, inv, &w[1..=j0]);
    }
}

/// The first power of each of four lanes, `[s, s·r, s·r², (s·r²)·r]`, and their stride r⁴.
#[inline(always)]
fn lane_powers(s: Real, r: Real) -> ([Real; 4], Real) {
    let r2 = r * r;
    let r4 = r2 * r2;
    ([s, s * r, s * r2, (s * r2) * r], r4)
}

/// `dst[i] = (s·r^i)·w[i]`, the powers in four lanes with stride r⁴ (a dependency chain a
/// quarter of the length).
#[inline(always)]
fn scaled_powers(dst: &mut [Real], s: Real, r: Real, w: &[Real]) {
    let mut d = dst.chunks_exact_mut(4);
    let mut wc = w.chunks_exact(4);
    let p = quads_of_powers(&mut d, &mut wc, s, r, |l| l);
    for ((o, &wv), pl) in d.into_remainder().iter_mut().zip(wc.remainder()).zip(p) {
        *o = pl * wv;
    }
}

/// The four-lane loop of [`scaled_powers`] and [`scaled_powers_reversed`]: for each pair of
/// chunks of four, `d[lane(l)] = p[l]·w[l]`, then `p[l] ← p[l]·r⁴`, from the
/// [`lane_powers`] of `s` and `r`; returns the powers that follow the last chunk.
#[inline(always)]
fn quads_of_powers<'d, 'w>(
    d: impl Iterator<Item = &'d mut [Real]>,
    w: impl Iterator<Item = &'w [Real]>,
    s: Real,
    r: Real,
    lane: impl Fn(usize) -> usize,
) -> [Real; 4] {
    let (mut p, r4) = lane_powers(s, r);
    for (d, wv) in d.zip(w) {
        for l in 0..4 {
            d[lane(l)] = p[l] * wv[l];
            p[l] *= r4;
        }
    }
    p
}

/// [`scaled_powers`] written back to front: `dst[len − 1 − i] = (s·r^i)·w[i]`, the same
/// operations in the same order (`dst` and `w` of one length).
#[inline(always)]
fn scaled_powers_reversed(dst: &mut [Real], s: Real, r: Real, w: &[Real]) {
    let mut d = dst.rchunks_exact_mut(4);
    let mut wc = w.chunks_exact(4);
    let p = quads_of_powers(&mut d, &mut wc, s, r, |l| 3 - l);
    let rest = d.into_remainder();
    let m = rest.len();
    for (l, (&wv, pl)) in wc.remainder().iter().zip(p).enumerate().take(m) {
        rest[m - 1 - l] = pl * wv;
    }
}

avx2_fn! {
    /// [`geometric_gaussians_generic`] compiled with AVX2.
    fn geometric_gaussians_avx2(
        _avx2: Avx2,
        out: &mut [Real],
        j0: usize,
        k: Real,
        rho: Real,
        w: &[Real],
    ) {
        geometric_gaussians_generic(out, j0, k, rho, w);
    }
}

const S1: Real = Real::from_bits(0xbfc55555_55555549);
const S2: Real = Real::from_bits(0x3f811111_1110f8a6);
const S3: Real = Real::from_bits(0xbf2a01a0_19c161d5);
const S4: Real = Real::from_bits(0x3ec71de3_57b1fe7d);
const S5: Real = Real::from_bits(0xbe5ae5e6_8a2b9ceb);
const S6: Real = Real::from_bits(0x3de5d93a_5acfd57c);
const C1: Real = Real::from_bits(0x3fa55555_5555554c);
const C2: Real = Real::from_bits(0xbf56c16c_16c15177);
const C3: Real = Real::from_bits(0x3efa01a0_19cb1590);
const C4: Real = Real::from_bits(0xbe927e4f_809c52ad);
const C5: Real = Real::from_bits(0x3e21ee9e_bdb4b1c4);
const C6: Real = Real::from_bits(0xbda8fae9_be8838d4);

/// `(sin x, cos x)`, bitwise equal to `libm::sincos(x)`.
///
/// The helicopter's pitch stays well inside |θ| ≤ π/4, where libm evaluates its two
/// polynomial kernels (FreeBSD msun `k_sin.c`, `k_cos.c`) without argument reduction; they
/// are written out here so that they inline into the plant's right-hand side, which the
/// integrator evaluates 16 times per sample on its critical path. Other arguments go to
/// `libm::sincos`.
#[inline(always)]
pub(crate) fn sincos(x: Real) -> (Real, Real) {
    let ix = ((x.to_bits() >> 32) as u32) & 0x7fff_ffff;
    // libm's own thresholds: |x| ≲ π/4 and |x| ≳ 2^−27·√2 (below, it returns (x, 1))
    if (0x3e46_a09e..=0x3fe9_21fb).contains(&ix) {
        let z = x * x;
        let w = z * z;
        let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
        let v = z * x;
        let sin = x + v * (S1 + z * r);
        let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        // libm's k_cos(x, y) with tail y = 0 (its `z * r − x * y` is then exactly `z * r`)
        let cos = w + (((1.0 - w) - hz) + z * r);
        (sin, cos)
    } else {
        libm::sincos(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{Lcg, unit_of};

    /// Units in the last place between two finite doubles of the same sign.
    fn ulps(a: Real, b: Real) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn exp_is_libm_but_for_rare_one_ulp_differences() {
        let mut rng = Lcg(0x9e37_79b9_7f4a_7c15);
        let mut unit = || rng.unit();
        let (mut checked, mut differ) = (0u32, 0u32);
        let mut check = |x: Real| {
            let (want, got) = (libm::exp(x), exp(x));
            checked += 1;
            if want.to_bits() != got.to_bits() {
                differ += 1;
                assert!(
                    ulps(want, got) <= 1,
                    "exp({x:e}): libm {want:e}, ours {got:e}"
                );
            }
        };
        for _ in 0..200_000 {
            check(-750.0 + 1465.0 * unit()); // overflow, normal, subnormal and zero results
            check(-40.0 * unit()); // the RBF range
            check((unit() - 0.5) * 1e-6); // near 0, where libm takes its short paths
            check((unit() - 0.5) * 1e-18);
        }
        // where the choice of k differs (within an ulp of the half-integers of x/ln2) the
        // results stay within 1 ulp
        for n in -1074..=1023 {
            for off in -2i64..=2 {
                let x = (n as Real + 0.5) * core::f64::consts::LN_2;
                check(Real::from_bits((x.to_bits() as i64 + off) as u64));
            }
        }
        assert!(differ * 1000 < checked, "{differ} of {checked} differ");
        // special values exactly
        for x in [
            0.0,
            -0.0,
            OVERFLOW,
            Real::from_bits(OVERFLOW.to_bits() + 1),
            UNDERFLOW,
            Real::from_bits(UNDERFLOW.to_bits() + 1), // one ulp further from 0
            1e300,
            -1e300,
            Real::INFINITY,
            Real::NEG_INFINITY,
        ] {
            assert_eq!(exp(x).to_bits(), libm::exp(x).to_bits(), "exp({x:e})");
        }
        assert!(exp(Real::NAN).is_nan());
    }

    #[test]
    fn round_is_bitwise_libm() {
        let check = |x: Real| {
            let (got, want) = (round(x), libm::round(x));
            assert!(
                got.to_bits() == want.to_bits() || (x.is_nan() && got.is_nan()),
                "round({x:e}) = {got:e}, libm {want:e}"
            );
        };
        for i in -4000..=4000 {
            let x = i as Real * 0.125; // every half-integer, and quarters between
            for off in -2i64..=2 {
                check(Real::from_bits((x.to_bits() as i64 + off) as u64));
            }
        }
        let mut rng = Lcg(0x1234_5678_9abc_def1);
        for _ in 0..200_000 {
            let s = rng.next_bits();
            check(Real::from_bits(s)); // every exponent, NaN and ±∞ among them
            check(unit_of(s) * 200.0 - 100.0);
        }
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            0.49999999999999994,
            -0.49999999999999994,
            INTEGRAL,
            -INTEGRAL,
            INTEGRAL - 0.5,
            -(INTEGRAL - 0.5),
            INTEGRAL / 2.0 + 0.5,
            1e300,
            Real::INFINITY,
            Real::NEG_INFINITY,
            Real::NAN,
        ] {
            check(x);
        }
    }

    #[test]
    fn sincos_is_bitwise_libm() {
        let check = |x: Real| {
            let ((s, c), (ws, wc)) = (sincos(x), libm::sincos(x));
            assert!(
                (s.to_bits(), c.to_bits()) == (ws.to_bits(), wc.to_bits())
                    || (x.is_nan() && s.is_nan() && c.is_nan()),
                "sincos({x:e}) = ({s:e}, {c:e}), libm ({ws:e}, {wc:e})"
            );
        };
        for i in 0..400_000 {
            let x = (i as Real - 200_000.0) * 1e-5; // ±2 rad: both sides of π/4
            check(x);
            check(x * 1e-7);
        }
        for b in [0x3e46_a09e_u64, 0x3fe9_21fb, 0x3fe9_21fc] {
            for lo in [0, 1, 0xffff_ffff] {
                let x = Real::from_bits((b << 32) | lo);
                check(x);
                check(-x);
                check(Real::from_bits(x.to_bits() - 1));
            }
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            3.0,
            -100.0,
            1e22,
            Real::INFINITY,
            Real::NAN,
        ] {
            check(x);
        }
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[test]
    fn avx2_gaussians_are_bitwise_the_portable_ones() {
        let Some(avx2) = Avx2::detect() else {
            return;
        };
        let values: [Real; 67] = core::array::from_fn(|j| -1.0 + 2.0 * j as Real / 66.0);
        for k in 0..200 {
            let g = Gaussian {
                mean: libm::sin(k as Real * 0.37) * 3.0,
                spread: k as Real * 0.05,
                dim: 8.0,
                inv_width_sq: 1.0 / 16.0,
            };
            let (mut a, mut b) = ([0.0; 67], [0.0; 67]);
            diagonal_gaussians_generic(&mut a, &values, g);
            diagonal_gaussians_avx2(avx2, &mut b, &values, g);
            assert_eq!(a.map(Real::to_bits), b.map(Real::to_bits));
        }
    }

    #[test]
    fn slice_version_is_the_scalar_one() {
        // both sides of every half-integer of x/ln2, odd lengths for the vector remainders
        let mut v: [Real; 4099] = core::array::from_fn(|i| {
            let x = (i as Real - 2050.0) * 0.5 * core::f64::consts::LN_2;
            Real::from_bits((x.to_bits() as i64 + (i % 3) as i64 - 1) as u64)
        });
        v[5] = Real::NAN;
        v[6] = -800.0;
        v[7] = 800.0;
        v[8] = 1e-12;
        let want = v.map(exp);
        for len in [0, 1, 3, 64, 67, v.len()] {
            let mut got = v;
            exp_in_place(&mut got[..len]);
            for (i, (a, b)) in got[..len].iter().zip(&want).enumerate() {
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "exp({:e}) = {a:e} in the slice, {b:e} alone",
                    v[i]
                );
            }
        }
    }
}
