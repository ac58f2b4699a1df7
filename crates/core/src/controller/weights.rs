//! The NN weights Θ̂ (N×2) of the adaptive controllers and their update by one explicit step
//! per sample: Eq. 38 of the proposed law, `Θ̂̇ = Γ(Φ z2ᵀ − Θ̂Θ̂ᵀΘ̂ − σ_Θ Θ̂)`, and the
//! finite-time law's `Θ̂̇ = Γ(Φ z2ᵀ − σ_Θ Θ̂)`.
//!
//! [`Weights::output`] forms the NN output Θ̂ᵀΦ; [`Weights::update`] advances the weights and
//! keeps Θ̂ᵀΘ̂ of the new ones, which the cubic term of the next step needs (and whose trace is
//! ‖Θ̂‖²). A controller computes its control from the output first and updates the weights
//! after, so that the update, which only the next sample needs, is off the path from the
//! measurement to the command. The weights and the basis are stored by output in chunks of
//! [`LANES`] nodes so that every loop over the nodes vectorizes: the update elementwise, each
//! sum with one partial sum per lane. Each weight's update is the same arithmetic as node by
//! node; only the sums are added in a different order (the results agree to rounding).

#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::math::Avx2;
use crate::math::avx2_fn;
use crate::rbf::{INPUT_DIM, MAX_NODES, RbfNetwork};
use crate::{Real, Vec2};

/// Nodes per chunk, and the number of partial sums.
pub(crate) const LANES: usize = 4;
/// Chunks of [`LANES`] nodes in a buffer of [`MAX_NODES`].
const CHUNKS: usize = MAX_NODES / LANES;
const _: () = assert!(CHUNKS * LANES == MAX_NODES);

/// One value per node of a chunk.
type Lanes = [Real; LANES];

/// The basis Φ(Z) in chunks of [`LANES`] nodes, zero from the node count N on.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Basis {
    phi: [Lanes; CHUNKS],
    /// Chunks that hold nodes: ⌈N / LANES⌉.
    chunks: usize,
}

impl Basis {
    /// A zero basis for a network of `nodes` nodes.
    pub(crate) fn new(nodes: usize) -> Self {
        Basis {
            phi: [[0.0; LANES]; CHUNKS],
            chunks: nodes.div_ceil(LANES),
        }
    }

    /// Evaluates `Φ(z)` of `net` (Eq. 15).
    #[inline]
    pub(crate) fn eval(&mut self, net: &RbfNetwork, z: &[Real; INPUT_DIM]) {
        let flat: &mut [Real; MAX_NODES] = self
            .phi
            .as_flattened_mut()
            .try_into()
            .expect("CHUNKS * LANES == MAX_NODES");
        // writes Φ_j for j < N only: the rest stays 0
        net.basis(z, flat);
    }
}

/// Θ̂ and the Gram matrix Θ̂ᵀΘ̂ of its current value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Weights {
    /// `by_output[i]` holds Θ̂_{j,i} (weight of node j for output i) in chunks of nodes.
    /// Entries from the node count N on stay 0 (the update multiplies them by Φ_j = 0).
    by_output: [[Lanes; CHUNKS]; 2],
    /// Θ̂ᵀΘ̂ of the current weights.
    gram: [[Real; 2]; 2],
}

impl Weights {
    /// Θ̂ = 0.
    pub(crate) fn zero() -> Self {
        Weights {
            by_output: [[[0.0; LANES]; CHUNKS]; 2],
            gram: [[0.0; 2]; 2],
        }
    }

    /// Row j of Θ̂ (both outputs' weights of node j).
    pub(crate) fn row(&self, j: usize) -> [Real; 2] {
        let (c, l) = (j / LANES, j % LANES);
        [self.by_output[0][c][l], self.by_output[1][c][l]]
    }

    /// The NN output Θ̂ᵀΦ (Eq. 32).
    #[inline]
    pub(crate) fn output(&self, basis: &Basis) -> Vec2 {
        let [wa, wb] = &self.by_output;
        let n = basis.chunks;
        let (wa, wb, phi) = (&wa[..n], &wb[..n], &basis.phi[..n]);
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            if let Some(avx2) = Avx2::detect() {
                return output_avx2(avx2, wa, wb, phi);
            }
        }
        output_kernel::<Lanes>((), wa, wb, phi)
    }

    /// One explicit step of `Θ̂ ← Θ̂ + kg (Φ z2ᵀ − [Θ̂Θ̂ᵀΘ̂] − σ Θ̂)` (Eq. 38; the finite-time
    /// law without the bracketed cubic term, `CUBIC = false`); returns ‖Θ̂‖² (Frobenius) of
    /// the new weights. A step that overflows restarts the weights from Θ̂ = 0 (and returns 0).
    #[inline]
    pub(crate) fn update<const CUBIC: bool>(
        &mut self,
        basis: &Basis,
        z2: Vec2,
        kg: Real,
        sigma: Real,
    ) -> Real {
        let law = Law {
            gram: self.gram,
            z2,
            kg,
            sigma,
        };
        let [wa, wb] = &mut self.by_output;
        let n = basis.chunks;
        let (wa, wb, phi) = (&mut wa[..n], &mut wb[..n], &basis.phi[..n]);
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        let [aa, ab, bb] = match Avx2::detect() {
            Some(avx2) => update_avx2::<CUBIC>(avx2, wa, wb, phi, &law),
            None => update_kernel::<Lanes, CUBIC>((), wa, wb, phi, &law),
        };
        #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
        let [aa, ab, bb] = update_kernel::<Lanes, CUBIC>((), wa, wb, phi, &law);
        self.gram = [[aa, ab], [ab, bb]];
        let norm_sq = aa + bb;
        if norm_sq.is_finite() {
            norm_sq
        } else {
            // The step overflowed (a state or gain far out of scale): the weights restart
            // from 0 rather than carry ∞ or NaN into every later command.
            *self = Weights::zero();
            0.0
        }
    }
}

/// The coefficients of one update.
struct Law {
    /// Θ̂ᵀΘ̂ of the weights before the update.
    gram: [[Real; 2]; 2],
    z2: Vec2,
    /// `Ts·Γ`.
    kg: Real,
    sigma: Real,
}

/// Four lanes of f64 and the operations the kernels use, lane by lane: plain arrays, and
/// AVX2 registers where the processor has them. The kernels are written once over this
/// trait, so both builds do the same IEEE operations in the same order and agree to the bit.
///
/// A value of a lane type exists only after [`load`](Lanes4::load) or
/// [`splat`](Lanes4::splat), which take the type's [`Token`](Lanes4::Token): the proof that
/// its instructions may run (`()` for arrays, [`Avx2`] for AVX2 registers). So the methods
/// on a value are safe to call: the token was there when it was made.
trait Lanes4: Copy {
    /// The proof that this lane type's instructions may run.
    type Token: Copy;
    fn load(t: Self::Token, v: &Lanes) -> Self;
    fn store(self, v: &mut Lanes);
    fn splat(t: Self::Token, v: Real) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn lanes(self) -> Lanes;
}

impl Lanes4 for Lanes {
    type Token = ();
    #[inline(always)]
    fn load((): (), v: &Lanes) -> Self {
        *v
    }
    #[inline(always)]
    fn store(self, v: &mut Lanes) {
        *v = self;
    }
    #[inline(always)]
    fn splat((): (), v: Real) -> Self {
        [v; LANES]
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] + o[l])
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] - o[l])
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        core::array::from_fn(|l| self[l] * o[l])
    }
    #[inline(always)]
    fn lanes(self) -> Lanes {
        self
    }
}

/// Four lanes in an AVX2 register. Made only by [`Lanes4::load`] and [`Lanes4::splat`] with
/// an [`Avx2`] token, so every value proves that the processor has AVX2 (and the AVX it
/// implies), which is what each intrinsic below requires; loads and stores go through
/// `Lanes`, 4 contiguous f64, with the unaligned instructions.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[derive(Clone, Copy)]
#[repr(transparent)]
struct Avx2Lanes(core::arch::x86_64::__m256d);

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl Lanes4 for Avx2Lanes {
    type Token = Avx2;
    #[inline(always)]
    fn load(_: Avx2, v: &Lanes) -> Self {
        // SAFETY: the token proves AVX2; `v` is 4 readable f64 (unaligned load).
        Avx2Lanes(unsafe { core::arch::x86_64::_mm256_loadu_pd(v.as_ptr()) })
    }
    #[inline(always)]
    fn store(self, v: &mut Lanes) {
        // SAFETY: `self` was made with the token; `v` is 4 writable f64 (unaligned store).
        unsafe { core::arch::x86_64::_mm256_storeu_pd(v.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    fn splat(_: Avx2, v: Real) -> Self {
        // SAFETY: the token proves AVX2.
        Avx2Lanes(unsafe { core::arch::x86_64::_mm256_set1_pd(v) })
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        // SAFETY: `self` was made with the token.
        Avx2Lanes(unsafe { core::arch::x86_64::_mm256_add_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        // SAFETY: `self` was made with the token.
        Avx2Lanes(unsafe { core::arch::x86_64::_mm256_sub_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        // SAFETY: `self` was made with the token.
        Avx2Lanes(unsafe { core::arch::x86_64::_mm256_mul_pd(self.0, o.0) })
    }
    #[inline(always)]
    fn lanes(self) -> Lanes {
        let mut v = [0.0; LANES];
        self.store(&mut v);
        v
    }
}

/// Θ̂ᵀΦ, one partial sum per lane (lane l sums the nodes j ≡ l mod [`LANES`] in order).
#[inline(always)]
fn output_kernel<V: Lanes4>(t: V::Token, wa: &[Lanes], wb: &[Lanes], phi: &[Lanes]) -> Vec2 {
    let (mut acc_a, mut acc_b) = (V::splat(t, 0.0), V::splat(t, 0.0));
    for ((a, b), p) in wa.iter().zip(wb).zip(phi) {
        let p = V::load(t, p);
        acc_a = acc_a.add(V::load(t, a).mul(p));
        acc_b = acc_b.add(V::load(t, b).mul(p));
    }
    Vec2::new(total(acc_a.lanes()), total(acc_b.lanes()))
}

/// Updates the weights, `a + kg (φ z2 − cubic − σ a)` for each as written node by node, and
/// returns `[Σa², Σab, Σb²]` of the new ones (partial sums as in [`output_kernel`]).
#[inline(always)]
fn update_kernel<V: Lanes4, const CUBIC: bool>(
    t: V::Token,
    wa: &mut [Lanes],
    wb: &mut [Lanes],
    phi: &[Lanes],
    law: &Law,
) -> [Real; 3] {
    let splat = |v| V::splat(t, v);
    let m = law.gram.map(|row| row.map(splat));
    let (z0, z1) = (splat(law.z2[0]), splat(law.z2[1]));
    let (kg, sigma) = (splat(law.kg), splat(law.sigma));
    let (mut aa, mut ab, mut bb) = (splat(0.0), splat(0.0), splat(0.0));
    for ((ca, cb), cp) in wa.iter_mut().zip(wb.iter_mut()).zip(phi) {
        let (a, b, ph) = (V::load(t, ca), V::load(t, cb), V::load(t, cp));
        let (drive_a, drive_b) = if CUBIC {
            let cubic_a = a.mul(m[0][0]).add(b.mul(m[1][0]));
            let cubic_b = a.mul(m[0][1]).add(b.mul(m[1][1]));
            (ph.mul(z0).sub(cubic_a), ph.mul(z1).sub(cubic_b))
        } else {
            (ph.mul(z0), ph.mul(z1))
        };
        let na = a.add(kg.mul(drive_a.sub(sigma.mul(a))));
        let nb = b.add(kg.mul(drive_b.sub(sigma.mul(b))));
        na.store(ca);
        nb.store(cb);
        aa = aa.add(na.mul(na));
        ab = ab.add(na.mul(nb));
        bb = bb.add(nb.mul(nb));
    }
    [total(aa.lanes()), total(ab.lanes()), total(bb.lanes())]
}

avx2_fn! {
    /// [`output_kernel`] on AVX2 registers.
    fn output_avx2(avx2: Avx2, wa: &[Lanes], wb: &[Lanes], phi: &[Lanes]) -> Vec2 {
        output_kernel::<Avx2Lanes>(avx2, wa, wb, phi)
    }
}

avx2_fn! {
    /// [`update_kernel`] on AVX2 registers.
    fn update_avx2<const CUBIC: bool>(
        avx2: Avx2,
        wa: &mut [Lanes],
        wb: &mut [Lanes],
        phi: &[Lanes],
        law: &Law,
    ) -> [Real; 3] {
        update_kernel::<Avx2Lanes, CUBIC>(avx2, wa, wb, phi, law)
    }
}

/// The partial sums added pairwise, the upper half onto the lower one first (the natural
/// order for a vector register).
#[inline(always)]
fn total(v: Lanes) -> Real {
    (v[0] + v[2]) + (v[1] + v[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The law node by node with sums in node order, as the controllers first wrote it.
    fn reference_pass(
        rows: &mut [[Real; 2]],
        phi: &[Real],
        z2: Vec2,
        kg: Real,
        sigma: Real,
        cubic: bool,
    ) -> (Vec2, Real) {
        let mut m = [[0.0; 2]; 2];
        for r in rows.iter() {
            m[0][0] += r[0] * r[0];
            m[0][1] += r[0] * r[1];
            m[1][1] += r[1] * r[1];
        }
        m[1][0] = m[0][1];
        let mut out = Vec2::zeros();
        for (r, &ph) in rows.iter_mut().zip(phi) {
            out[0] += r[0] * ph;
            out[1] += r[1] * ph;
            let [a, b] = *r;
            let c = if cubic {
                [a * m[0][0] + b * m[1][0], a * m[0][1] + b * m[1][1]]
            } else {
                [0.0, 0.0]
            };
            r[0] += kg * (ph * z2[0] - c[0] - sigma * a);
            r[1] += kg * (ph * z2[1] - c[1] - sigma * b);
        }
        let norm_sq = rows.iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum();
        (out, norm_sq)
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[test]
    fn avx2_kernels_are_bitwise_the_generic_ones() {
        let Some(avx2) = Avx2::detect() else {
            return;
        };
        let phi: [Lanes; 16] = core::array::from_fn(|c| {
            core::array::from_fn(|l| libm::exp(-((c * 4 + l) as Real) * 0.05))
        });
        let mut w1: [[Lanes; 16]; 2] = core::array::from_fn(|i| {
            core::array::from_fn(|c| {
                core::array::from_fn(|l| libm::sin((i * 64 + c * 4 + l) as Real))
            })
        });
        let mut w2 = w1;
        let law = Law {
            gram: [[0.3, -0.1], [-0.1, 0.7]],
            z2: Vec2::new(0.02, -0.5),
            kg: 0.015,
            sigma: 0.01,
        };
        for _ in 0..50 {
            let [a1, b1] = &mut w1;
            let [a2, b2] = &mut w2;
            let o1 = output_kernel::<Lanes>((), a1, b1, &phi);
            let o2 = output_avx2(avx2, a2, b2, &phi);
            assert_eq!(
                (o1[0].to_bits(), o1[1].to_bits()),
                (o2[0].to_bits(), o2[1].to_bits())
            );
            let g1 = update_kernel::<Lanes, true>((), a1, b1, &phi, &law);
            let g2 = update_avx2::<true>(avx2, a2, b2, &phi, &law);
            assert_eq!(g1.map(Real::to_bits), g2.map(Real::to_bits));
            let g1 = update_kernel::<Lanes, false>((), a1, b1, &phi, &law);
            let g2 = update_avx2::<false>(avx2, a2, b2, &phi, &law);
            assert_eq!(g1.map(Real::to_bits), g2.map(Real::to_bits));
        }
        assert_eq!(
            w1.map(|o| o.map(|c| c.map(Real::to_bits))),
            w2.map(|o| o.map(|c| c.map(Real::to_bits)))
        );
    }

    #[test]
    fn output_and_update_agree_with_the_law_node_by_node() {
        for n in [1, 3, 4, 63, 64, 65, 256] {
            let net = RbfNetwork::new(n, &crate::rbf::CenterSpec::default(), 16.0).unwrap();
            let mut w = Weights::zero();
            let mut basis = Basis::new(n);
            let mut rows = vec![[0.0; 2]; n];
            for k in 0..300 {
                let t = k as Real * 0.01;
                let z: [Real; 8] = core::array::from_fn(|i| libm::sin(t * (1.0 + i as Real)));
                basis.eval(&net, &z);
                let mut phi = [0.0; MAX_NODES];
                net.basis(&z, &mut phi);
                let z2 = Vec2::new(libm::sin(3.0 * t), libm::cos(2.0 * t));
                for cubic in [true, false] {
                    let (want, want_norm) =
                        reference_pass(&mut rows, &phi[..n], z2, 0.015, 0.01, cubic);
                    let output = w.output(&basis);
                    let norm_sq = if cubic {
                        w.update::<true>(&basis, z2, 0.015, 0.01)
                    } else {
                        w.update::<false>(&basis, z2, 0.015, 0.01)
                    };
                    let scale = 1.0 + want.norm();
                    assert!((output - want).norm() <= 1e-14 * scale, "n {n} step {k}");
                    assert!((norm_sq - want_norm).abs() <= 1e-14 * (1.0 + want_norm));
                    for (j, r) in rows.iter().enumerate() {
                        let g = w.row(j);
                        assert!((g[0] - r[0]).abs() <= 1e-14 && (g[1] - r[1]).abs() <= 1e-14);
                    }
                }
            }
            for j in n..MAX_NODES {
                assert_eq!(w.row(j), [0.0, 0.0], "padding node {j} moved");
            }
        }
    }
}
