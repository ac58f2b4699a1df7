//! The NN weights Θ̂ (N×2) of the adaptive controllers and their update by one explicit step
//! per sample: Eq. 38 of the proposed law, `Θ̂̇ = Γ(Φ z2ᵀ − Θ̂Θ̂ᵀΘ̂ − σ_Θ Θ̂)`, and the
//! finite-time law's `Θ̂̇ = Γ(Φ z2ᵀ − σ_Θ Θ̂)`.
//!
//! A step forms the NN output Θ̂ᵀΦ with the current weights, updates them, and keeps Θ̂ᵀΘ̂ of
//! the new weights, which the cubic term of the next step needs (and whose trace is ‖Θ̂‖²).
//! The weights are stored by output (two arrays of N) so that every loop over the nodes
//! vectorizes: the update elementwise, each sum with one partial sum per lane of [`LANES`]
//! nodes. Each weight's update is the same arithmetic as node by node; only the sums are
//! added in a different order (the results agree to rounding).

use crate::rbf::MAX_NODES;
use crate::{Real, Vec2};

/// Nodes per chunk of the pass, and the number of partial sums.
pub(crate) const LANES: usize = 4;
const _: () = assert!(MAX_NODES / LANES * LANES == MAX_NODES);

/// Θ̂ and the Gram matrix Θ̂ᵀΘ̂ of its current value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Weights {
    /// `by_output[i][j]` = Θ̂_{j,i}: weight of node j for output i. Entries from the node
    /// count N on stay 0 (the pass multiplies them by Φ_j = 0).
    by_output: [[Real; MAX_NODES]; 2],
    /// Θ̂ᵀΘ̂ of the current weights.
    gram: [[Real; 2]; 2],
}

/// What one pass returns.
pub(crate) struct Pass {
    /// Θ̂ᵀΦ(Z) with the weights before the update (the NN term of the control law).
    pub output: Vec2,
    /// ‖Θ̂‖² (Frobenius) of the updated weights.
    pub norm_sq: Real,
}

impl Weights {
    /// Θ̂ = 0.
    pub(crate) fn zero() -> Self {
        Weights {
            by_output: [[0.0; MAX_NODES]; 2],
            gram: [[0.0; 2]; 2],
        }
    }

    /// Row j of Θ̂ (both outputs' weights of node j).
    pub(crate) fn row(&self, j: usize) -> [Real; 2] {
        [self.by_output[0][j], self.by_output[1][j]]
    }

    /// The pass of the module docs for the first `n` nodes: returns Θ̂ᵀΦ and updates
    /// `Θ̂ ← Θ̂ + kg (Φ z2ᵀ − [Θ̂Θ̂ᵀΘ̂] − σ Θ̂)`, the bracketed cubic term only if `CUBIC`.
    /// `phi[..n]` holds Φ; the rest of the chunk is set to 0 here. Runs the AVX2 build where
    /// the processor has it (same results, see [`crate::math::has_avx2`]).
    #[inline]
    pub(crate) fn step<const CUBIC: bool>(
        &mut self,
        phi: &mut [Real; MAX_NODES],
        n: usize,
        z2: Vec2,
        kg: Real,
        sigma: Real,
    ) -> Pass {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            if crate::math::has_avx2() {
                // SAFETY: the processor supports AVX2, checked just above.
                return unsafe { self.step_avx2::<CUBIC>(phi, n, z2, kg, sigma) };
            }
        }
        self.step_generic::<CUBIC>(phi, n, z2, kg, sigma)
    }

    /// [`Weights::step_generic`] compiled with AVX2.
    ///
    /// # Safety
    /// The processor must support AVX2.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2<const CUBIC: bool>(
        &mut self,
        phi: &mut [Real; MAX_NODES],
        n: usize,
        z2: Vec2,
        kg: Real,
        sigma: Real,
    ) -> Pass {
        self.step_generic::<CUBIC>(phi, n, z2, kg, sigma)
    }

    #[inline(always)]
    fn step_generic<const CUBIC: bool>(
        &mut self,
        phi: &mut [Real; MAX_NODES],
        n: usize,
        z2: Vec2,
        kg: Real,
        sigma: Real,
    ) -> Pass {
        let padded = n.div_ceil(LANES) * LANES;
        phi[n..padded].fill(0.0);
        let m = self.gram;
        let [wa, wb] = &mut self.by_output;
        let (wa, wb, phi) = (&mut wa[..padded], &mut wb[..padded], &phi[..padded]);
        let output = Vec2::new(total(dot(wa, phi)), total(dot(wb, phi)));
        // a + kg (φ z2 − cubic − σ a) for every weight: an elementwise loop over the nodes
        for ((a, b), &ph) in wa.iter_mut().zip(wb.iter_mut()).zip(phi) {
            let (drive_a, drive_b) = if CUBIC {
                let cubic = [*a * m[0][0] + *b * m[1][0], *a * m[0][1] + *b * m[1][1]];
                (ph * z2[0] - cubic[0], ph * z2[1] - cubic[1])
            } else {
                (ph * z2[0], ph * z2[1])
            };
            (*a, *b) = (
                *a + kg * (drive_a - sigma * *a),
                *b + kg * (drive_b - sigma * *b),
            );
        }
        let (aa, ab, bb) = (total(dot(wa, wa)), total(dot(wa, wb)), total(dot(wb, wb)));
        self.gram = [[aa, ab], [ab, bb]];
        Pass {
            output,
            norm_sq: aa + bb,
        }
    }
}

/// `Σ_j x_j y_j` as [`LANES`] partial sums, lane l summing the nodes j ≡ l (mod LANES) in
/// order; `x.len()` is a multiple of [`LANES`]. One sum per loop, so that LLVM vectorizes
/// it across the lanes.
#[inline(always)]
fn dot(x: &[Real], y: &[Real]) -> [Real; LANES] {
    let mut acc = [0.0; LANES];
    for (cx, cy) in x.chunks_exact(LANES).zip(y.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] += cx[l] * cy[l];
        }
    }
    acc
}

/// The partial sums added pairwise.
#[inline(always)]
fn total(v: [Real; LANES]) -> Real {
    (v[0] + v[1]) + (v[2] + v[3])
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

    #[test]
    fn pass_agrees_with_the_law_node_by_node() {
        for n in [1, 3, 4, 63, 64, 65, 256] {
            let mut w = Weights::zero();
            let mut rows = vec![[0.0; 2]; n];
            let mut phi = [0.7; MAX_NODES]; // the pass must ignore entries from n on
            for k in 0..300 {
                let t = k as Real * 0.01;
                for (j, p) in phi.iter_mut().enumerate().take(n) {
                    *p = libm::exp(-libm::pow(libm::sin(t + j as Real * 0.1), 2.0));
                }
                let z2 = Vec2::new(libm::sin(3.0 * t), libm::cos(2.0 * t));
                for cubic in [true, false] {
                    let (want, want_norm) =
                        reference_pass(&mut rows, &phi[..n], z2, 0.015, 0.01, cubic);
                    let got = if cubic {
                        w.step::<true>(&mut phi, n, z2, 0.015, 0.01)
                    } else {
                        w.step::<false>(&mut phi, n, z2, 0.015, 0.01)
                    };
                    let scale = 1.0 + want.norm();
                    assert!(
                        (got.output - want).norm() <= 1e-14 * scale,
                        "n {n} step {k}"
                    );
                    assert!((got.norm_sq - want_norm).abs() <= 1e-14 * (1.0 + want_norm));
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
