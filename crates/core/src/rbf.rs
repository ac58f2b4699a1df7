//! Gaussian RBF network, Eq. 15 and 32: `Φ_j(Z) = exp(−‖Z − c_j‖² / b²)`.
//!
//! Input `Z = [q1, q2, q̇_d, q̈_d] ∈ R⁸` (Eq. 32). Centres and basis live in fixed-size
//! arrays of capacity [`MAX_NODES`], so evaluating the basis never allocates.

use crate::Real;
use crate::error::{ParamError, positive};

/// Dimension of the network input Z (Eq. 32).
pub const INPUT_DIM: usize = 8;
// `RbfNetwork::basis` sums Z pairwise for eight components.
const _: () = assert!(INPUT_DIM == 8);
/// Largest number of nodes a network can hold (fixed capacity of every buffer).
pub const MAX_NODES: usize = 256;

/// A named centre layout (scenario key `centers = "diagonal" | "grid"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum CenterLayout {
    /// `c_j = (−1 + 2(j−1)/(N−1))·1₈`: evenly spaced on the diagonal of [−1, 1]⁸ (SPEC §4).
    Diagonal,
    /// The full tensor grid of p points per dimension on [−1, 1]⁸, N = p⁸ nodes; with the
    /// capacity of [`MAX_NODES`] this allows N = 1 (p = 1, the origin) or N = 256 (p = 2,
    /// the corners of the cube).
    Grid,
}

/// Where the centres come from: a layout, or an explicit list of N points of R⁸.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(untagged))]
#[allow(clippy::large_enum_variant)] // fixed capacity by design: no heap in no_std
pub enum CenterSpec {
    /// A named layout.
    Layout(CenterLayout),
    /// Explicit centres, one `[Real; 8]` per node (their number must equal `nodes`).
    Explicit(heapless::Vec<[Real; INPUT_DIM], MAX_NODES>),
}

impl Default for CenterSpec {
    fn default() -> Self {
        CenterSpec::Layout(CenterLayout::Diagonal)
    }
}

/// An RBF network's structure: N centres and a common width b² (the weights Θ̂ belong to
/// the controller, which adapts them).
#[derive(Debug, Clone, PartialEq)]
pub struct RbfNetwork {
    nodes: usize,
    centers: [[Real; INPUT_DIM]; MAX_NODES],
    inv_width_sq: Real,
    /// Every centre has equal components (`c_j = v_j·1₈`, the diagonal layout): the basis
    /// then needs one distance per node instead of eight (see [`RbfNetwork::basis`]).
    on_diagonal: bool,
    /// `v_j = c_j[0]`, contiguous for the vectorized diagonal basis.
    diagonal: [Real; MAX_NODES],
    /// Diagonal centres evenly spaced, `v_j = v_0 + j·d`: the basis is then a geometric
    /// sequence (see [`RbfNetwork::basis`]).
    geometric: Option<Geometric>,
}

/// What the geometric form of the basis needs of evenly spaced diagonal centres.
#[derive(Debug, Clone, PartialEq)]
struct Geometric {
    /// The spacing `d = v_1 − v_0` (may be negative).
    step: Real,
    /// `1/d`.
    inv_step: Real,
    /// `16·d/b²`: `ln ρ = r·16d/b²`.
    rate: Real,
    /// `w_k = e^(−8 k² d²/b²)`, `k = 0..N`.
    weights: [Real; MAX_NODES],
}

/// Largest |ln ρ|·(N − 1) for which the geometric form is used: `ρ^k` and `K·ρ^k` then stay
/// far from overflow (e^600 ≈ 10^260).
const GEOMETRIC_MAX_LOG: Real = 600.0;

impl Geometric {
    /// The geometric form of `values[..nodes]`, if they are evenly spaced (to rounding) and
    /// the sequence cannot overflow at the centres' own range.
    fn of(values: &[Real], inv_width_sq: Real) -> Option<Geometric> {
        let n = values.len();
        if n < 2 {
            return None;
        }
        let (v0, last) = (values[0], values[n - 1]);
        let step = (last - v0) / (n - 1) as Real;
        let scale = v0.abs().max(last.abs());
        let even = step != 0.0
            && values
                .iter()
                .enumerate()
                .all(|(j, &v)| (v - (v0 + j as Real * step)).abs() <= 8.0 * Real::EPSILON * scale);
        // Inside the centres' range |r| ≤ |d|/2, so |ln ρ|·(N − 1) ≤ 8 d² (N − 1)/b².
        let dim = INPUT_DIM as Real;
        let spread = dim * step * step * inv_width_sq;
        // false for a NaN too
        let fits = spread * (n - 1) as Real <= GEOMETRIC_MAX_LOG;
        if !even || !fits {
            return None;
        }
        let mut weights = [0.0; MAX_NODES];
        for (k, w) in weights.iter_mut().enumerate().take(n) {
            let k = k as Real;
            *w = crate::math::exp(-spread * k * k);
        }
        Some(Geometric {
            step,
            inv_step: 1.0 / step,
            rate: 2.0 * dim * step * inv_width_sq,
            weights,
        })
    }
}

impl RbfNetwork {
    /// A network of `nodes` Gaussians of width `width_sq = b² > 0` with centres `centers`.
    ///
    /// Errors: `nodes` = 0 or > [`MAX_NODES`]; `grid` with N not a p⁸ that fits; explicit
    /// centres whose count differs from `nodes` or that are not finite; `width_sq` ≤ 0.
    pub fn new(nodes: usize, centers: &CenterSpec, width_sq: Real) -> Result<Self, ParamError> {
        if nodes == 0 || nodes > MAX_NODES {
            return Err(ParamError::BadCount {
                field: "nodes",
                value: nodes,
                valid: "in 1..=256",
            });
        }
        positive("width_sq", width_sq)?;
        let mut c = [[0.0; INPUT_DIM]; MAX_NODES];
        match centers {
            CenterSpec::Layout(CenterLayout::Diagonal) => {
                for (j, cj) in c.iter_mut().enumerate().take(nodes) {
                    let v = if nodes == 1 {
                        0.0
                    } else {
                        -1.0 + 2.0 * j as Real / (nodes - 1) as Real
                    };
                    *cj = [v; INPUT_DIM];
                }
            }
            CenterSpec::Layout(CenterLayout::Grid) => {
                let p = match nodes {
                    1 => 1usize,
                    256 => 2,
                    _ => {
                        return Err(ParamError::BadCount {
                            field: "nodes",
                            value: nodes,
                            valid: "1 or 256 for centers = \"grid\" (p⁸ nodes, p points per dimension)",
                        });
                    }
                };
                for (j, cj) in c.iter_mut().enumerate().take(nodes) {
                    let mut rest = j;
                    for d in cj.iter_mut() {
                        let k = rest % p;
                        rest /= p;
                        *d = if p == 1 {
                            0.0
                        } else {
                            -1.0 + 2.0 * k as Real / (p - 1) as Real
                        };
                    }
                }
            }
            CenterSpec::Explicit(list) => {
                if list.len() != nodes {
                    return Err(ParamError::BadCount {
                        field: "centers",
                        value: list.len(),
                        valid: "exactly `nodes` explicit centres",
                    });
                }
                for (cj, src) in c.iter_mut().zip(list.iter()) {
                    for &v in src {
                        crate::error::finite("centers", v)?;
                    }
                    *cj = *src;
                }
            }
        }
        let on_diagonal = c[..nodes].iter().all(|cj| cj.iter().all(|&v| v == cj[0]));
        let diagonal = c.map(|cj| cj[0]);
        let inv_width_sq = 1.0 / width_sq;
        let geometric = if on_diagonal {
            Geometric::of(&diagonal[..nodes], inv_width_sq)
        } else {
            None
        };
        Ok(RbfNetwork {
            nodes,
            diagonal,
            centers: c,
            inv_width_sq,
            on_diagonal,
            geometric,
        })
    }

    /// Number of nodes N.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// Centre `c_j`.
    pub fn center(&self, j: usize) -> &[Real; INPUT_DIM] {
        &self.centers[j]
    }

    /// Evaluates `Φ(Z)` (Eq. 15) into `out[..N]` and returns that slice. Each
    /// `Φ_j ∈ (0, 1]`, and `Φ_j = 1` exactly at its centre.
    ///
    /// For centres on the diagonal, `c_j = v_j·1₈`, the squared distance is computed as
    /// `‖Z − v_j 1‖² = 8 (m − v_j)² + Σ_k (z_k − m)²` with `m` the mean of Z: the same value up
    /// to rounding, one subtraction per node instead of eight, still ≥ 0 and exactly 0 at a
    /// centre (m is then v_j exactly). The exponentials run as one vectorized pass.
    ///
    /// For evenly spaced diagonal centres, `v_j = v_0 + j·d` (the default layout), the basis
    /// is a geometric sequence times fixed weights. With `j₀` the node nearest m and
    /// `r = m − v_{j₀}`, node `j = j₀ + k` has `8(m − v_j)² = 8r² − 16rdk + 8d²k²`, so
    ///
    /// ```text
    /// Φ_j = K·ρ^k·w_|k|,  K = e^(−(8r² + Σ_k (z_k − m)²)/b²),  ρ = e^(16rd/b²),  w_k = e^(−8d²k²/b²)
    /// ```
    ///
    /// with `w_k` computed once: two exponentials per evaluation (K and ρ; `ρ⁻¹ = 1/ρ` for
    /// the nodes below j₀) instead of N. Centred on j₀, `K·ρ^k ≥ Φ_j`, so no partial product
    /// underflows where Φ_j does not, and `Φ_{j₀} = 1` exactly at a centre. The value agrees
    /// with the direct form to about 10⁻¹⁴ relative (N rounding steps of the powers); inputs
    /// so far outside the centres that `ρ^(N−1)` could overflow take the direct form.
    #[inline]
    pub fn basis<'a>(&self, z: &[Real; INPUT_DIM], out: &'a mut [Real; MAX_NODES]) -> &'a [Real] {
        let out = &mut out[..self.nodes];
        if self.on_diagonal {
            // Pairwise sum: exact for eight equal values, so that m = v_j at a centre.
            let sum = ((z[0] + z[1]) + (z[2] + z[3])) + ((z[4] + z[5]) + (z[6] + z[7]));
            let m = sum * (1.0 / INPUT_DIM as Real);
            let spread: Real = z.iter().map(|&zk| (zk - m) * (zk - m)).sum();
            if let Some(g) = &self.geometric {
                let last = (self.nodes - 1) as Real;
                // `f64::round` is not in `core` (the crate builds without std): libm's, inlined.
                let j0 = crate::math::round((m - self.diagonal[0]) * g.inv_step).clamp(0.0, last);
                // `clamp` keeps a NaN; it fails the range test below and takes the direct form.
                let r = m - self.diagonal[j0 as usize];
                let log_rho = r * g.rate;
                if log_rho.abs() * last <= GEOMETRIC_MAX_LOG {
                    let dim = INPUT_DIM as Real;
                    let k = crate::math::exp(-(dim * r * r + spread) * self.inv_width_sq);
                    let rho = crate::math::exp(log_rho);
                    crate::math::geometric_gaussians(
                        out,
                        j0 as usize,
                        k,
                        rho,
                        &g.weights[..self.nodes],
                    );
                    return out;
                }
            }
        }
        self.basis_direct(z, out)
    }

    /// [`basis`](Self::basis) without the geometric form: the exponentials node by node (for
    /// diagonal centres from one distance per node).
    #[inline]
    fn basis_direct<'a>(&self, z: &[Real; INPUT_DIM], out: &'a mut [Real]) -> &'a [Real] {
        if self.on_diagonal {
            let sum = ((z[0] + z[1]) + (z[2] + z[3])) + ((z[4] + z[5]) + (z[6] + z[7]));
            let m = sum * (1.0 / INPUT_DIM as Real);
            let spread: Real = z.iter().map(|&zk| (zk - m) * (zk - m)).sum();
            crate::math::diagonal_gaussians(
                out,
                &self.diagonal[..self.nodes],
                crate::math::Gaussian {
                    mean: m,
                    spread,
                    dim: INPUT_DIM as Real,
                    inv_width_sq: self.inv_width_sq,
                },
            );
        } else {
            let centers = &self.centers[..self.nodes];
            for (o, c) in out.iter_mut().zip(centers) {
                let mut d2 = 0.0;
                for k in 0..INPUT_DIM {
                    let d = z[k] - c[k];
                    d2 += d * d;
                }
                *o = -d2 * self.inv_width_sq;
            }
            crate::math::exp_in_place(out);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn diagonal_centres_span_the_cube_diagonal() {
        let n = RbfNetwork::new(64, &CenterSpec::default(), 16.0).unwrap();
        assert_eq!(n.center(0), &[-1.0; 8]);
        assert_eq!(n.center(63), &[1.0; 8]);
        assert!((n.center(1)[3] - (-1.0 + 2.0 / 63.0)).abs() < 1e-15);
    }

    #[test]
    fn grid_has_every_corner_once() {
        let n = RbfNetwork::new(256, &CenterSpec::Layout(CenterLayout::Grid), 16.0).unwrap();
        let mut seen = [false; 256];
        for j in 0..256 {
            let code = n
                .center(j)
                .iter()
                .enumerate()
                .fold(0usize, |acc, (d, &v)| acc | (usize::from(v > 0.0) << d));
            assert!(!seen[code]);
            seen[code] = true;
        }
        assert!(RbfNetwork::new(64, &CenterSpec::Layout(CenterLayout::Grid), 16.0).is_err());
    }

    #[test]
    fn bad_parameters_name_the_field() {
        assert_eq!(
            RbfNetwork::new(0, &CenterSpec::default(), 16.0)
                .unwrap_err()
                .field(),
            "nodes"
        );
        assert_eq!(
            RbfNetwork::new(300, &CenterSpec::default(), 16.0)
                .unwrap_err()
                .field(),
            "nodes"
        );
        assert_eq!(
            RbfNetwork::new(4, &CenterSpec::default(), 0.0)
                .unwrap_err()
                .field(),
            "width_sq"
        );
        assert_eq!(
            RbfNetwork::new(4, &CenterSpec::default(), Real::NAN)
                .unwrap_err()
                .field(),
            "width_sq"
        );
        let mut list = heapless::Vec::new();
        list.push([0.0; 8]).unwrap();
        assert_eq!(
            RbfNetwork::new(2, &CenterSpec::Explicit(list), 1.0)
                .unwrap_err()
                .field(),
            "centers"
        );
    }

    #[test]
    fn explicit_centres_are_used() {
        let mut list = heapless::Vec::new();
        list.push([0.5; 8]).unwrap();
        list.push([-0.5; 8]).unwrap();
        let n = RbfNetwork::new(2, &CenterSpec::Explicit(list), 2.0).unwrap();
        let mut buf = [0.0; MAX_NODES];
        let phi = n.basis(&[0.5; 8], &mut buf);
        assert_eq!(phi[0], 1.0);
        assert!((phi[1] - libm::exp(-8.0 / 2.0)).abs() < 1e-15);
    }

    /// Φ from its definition, for comparison.
    fn basis_by_definition(n: &RbfNetwork, z: &[Real; 8], b2: Real) -> [Real; MAX_NODES] {
        let mut out = [0.0; MAX_NODES];
        for (j, o) in out.iter_mut().enumerate().take(n.nodes()) {
            let d2: Real = z
                .iter()
                .zip(n.center(j))
                .map(|(a, c)| (a - c) * (a - c))
                .sum();
            *o = libm::exp(-d2 / b2);
        }
        out
    }

    #[test]
    fn diagonal_shortcut_agrees_with_the_definition() {
        let n = RbfNetwork::new(64, &CenterSpec::default(), 16.0).unwrap();
        assert!(n.on_diagonal);
        let grid = RbfNetwork::new(256, &CenterSpec::Layout(CenterLayout::Grid), 16.0).unwrap();
        assert!(!grid.on_diagonal);
        let mut buf = [0.0; MAX_NODES];
        for k in 0..500 {
            let t = k as Real * 0.37;
            let z: [Real; 8] =
                core::array::from_fn(|i| 3.0 * libm::sin(t * (1.0 + i as Real) + i as Real));
            for net in [&n, &grid] {
                let want = basis_by_definition(net, &z, 16.0);
                let got = net.basis(&z, &mut buf);
                for (j, (&g, &w)) in got.iter().zip(&want).enumerate() {
                    assert!((g - w).abs() <= 1e-14 * w, "node {j}: {g} vs {w}");
                }
            }
        }
    }

    /// Near a centre of a narrow network the basis keeps full precision: the spread about
    /// the mean is summed as squares `(z_k − m)²` (no cancellation), so Φ is within a few
    /// ulps of `e^(−‖Z − c‖²/b²)`, in the geometric form (evenly spaced centres) and the
    /// direct one (uneven centres). Here z = c ± a with 0.5 ± a exact, so the distance is
    /// 8a² to rounding; a difference of squares `(z_k + m)(z_k − m)` would be off by tens of
    /// ulps (its terms are about a, its sum 8a²).
    #[test]
    fn the_basis_is_accurate_to_a_few_ulps_near_a_centre() {
        let b2 = 1e-3;
        let even: heapless::Vec<[Real; 8], MAX_NODES> =
            [0.5, 0.6, 0.7].iter().map(|&v| [v; 8]).collect();
        let uneven: heapless::Vec<[Real; 8], MAX_NODES> =
            [0.5, 0.6, 0.75].iter().map(|&v| [v; 8]).collect();
        let geometric = RbfNetwork::new(3, &CenterSpec::Explicit(even), b2).unwrap();
        let direct = RbfNetwork::new(3, &CenterSpec::Explicit(uneven), b2).unwrap();
        assert!(geometric.geometric.is_some() && direct.geometric.is_none());
        let ulp = Real::powi(2.0, -53);
        let mut buf = [0.0; MAX_NODES];
        for i in 0..200 {
            // a from 0.003 to 0.015, a multiple of 2^−53
            let a = libm::round((0.003 + 0.012 * i as Real / 199.0) / ulp) * ulp;
            let z = [
                0.5 + a,
                0.5 - a,
                0.5 + a,
                0.5 - a,
                0.5 + a,
                0.5 - a,
                0.5 + a,
                0.5 - a,
            ];
            let want = libm::exp(-(8.0 * a * a) / b2);
            for net in [&geometric, &direct] {
                let got = net.basis(&z, &mut buf)[0];
                let ulps = got.to_bits().abs_diff(want.to_bits());
                assert!(
                    ulps <= 8,
                    "a = {a}: Φ = {got:e}, e^(−8a²/b²) = {want:e}: {ulps} ulps"
                );
            }
        }
    }

    #[test]
    fn geometric_form_agrees_with_the_direct_form() {
        // Random inputs (a fixed LCG), node counts and widths; the geometric form must be the
        // one taken for the default layout, and agree with the direct form to 1e-12 relative.
        let mut rng = crate::testing::Lcg(0x2545_f491_4f6c_dd1d);
        let mut unit = || rng.unit();
        let mut geo = [0.0; MAX_NODES];
        let mut direct = [0.0; MAX_NODES];
        let mut compared = 0u64;
        for case in 0..4000 {
            let nodes = [64, 2, 3, 17, 100, 256][case % 6];
            let b2 = [16.0, 0.5, 2.0, 50.0][case % 4];
            let n = RbfNetwork::new(nodes, &CenterSpec::default(), b2).unwrap();
            assert!(n.geometric.is_some(), "{nodes} nodes, b² = {b2}");
            let spread = [0.5, 1.5, 3.0][case % 3];
            let z: [Real; 8] = core::array::from_fn(|_| spread * (2.0 * unit() - 1.0));
            let g = n.basis(&z, &mut geo);
            let d = n.basis_direct(&z, &mut direct);
            for (j, (&a, &b)) in g.iter().zip(d.iter()).enumerate() {
                if b < 1e-300 {
                    assert!(a < 1e-290, "case {case} node {j}: {a} vs {b}");
                    continue;
                }
                assert!(
                    (a - b).abs() <= 1e-12 * b,
                    "case {case}, {nodes} nodes, b² = {b2}, node {j}: geometric {a} vs direct {b} (rel {:e})",
                    (a - b).abs() / b
                );
                compared += 1;
            }
        }
        assert!(compared > 100_000, "{compared}");
    }

    #[test]
    fn geometric_form_only_for_evenly_spaced_diagonal_centres() {
        let grid = RbfNetwork::new(256, &CenterSpec::Layout(CenterLayout::Grid), 16.0).unwrap();
        assert!(grid.geometric.is_none());
        let uneven: heapless::Vec<[Real; 8], MAX_NODES> =
            [-1.0, 0.0, 0.1, 1.0].iter().map(|&v| [v; 8]).collect();
        let n = RbfNetwork::new(4, &CenterSpec::Explicit(uneven), 16.0).unwrap();
        assert!(n.on_diagonal && n.geometric.is_none());
        let even: heapless::Vec<[Real; 8], MAX_NODES> =
            [-0.5, 0.0, 0.5, 1.0].iter().map(|&v| [v; 8]).collect();
        let n = RbfNetwork::new(4, &CenterSpec::Explicit(even), 16.0).unwrap();
        assert!(n.geometric.is_some());
        // evenly spaced up to the rounding of their decimal spelling, far from the origin:
        // the tolerance scales with the centres' magnitude (8 ε · max |v|)
        let far: heapless::Vec<[Real; 8], MAX_NODES> = (0..16)
            .map(|j| [(7777.0 + 7.0 * j as Real) / 10.0; 8])
            .collect();
        let uneven_by_rounding = far
            .iter()
            .enumerate()
            .any(|(j, c)| c[0] != far[0][0] + j as Real * ((far[15][0] - far[0][0]) / 15.0));
        assert!(uneven_by_rounding, "the test's premise");
        let n = RbfNetwork::new(16, &CenterSpec::Explicit(far), 16.0).unwrap();
        assert!(n.geometric.is_some());
        // and near the origin a gap of 1e-10 relative is not rounding
        let near: heapless::Vec<[Real; 8], MAX_NODES> = [0.0, 1e-3, 2e-3 * (1.0 + 1e-10), 3e-3]
            .iter()
            .map(|&v| [v; 8])
            .collect();
        let n = RbfNetwork::new(4, &CenterSpec::Explicit(near), 16.0).unwrap();
        assert!(n.on_diagonal && n.geometric.is_none());
        // The geometric form is kept up to |ln ρ|·(N − 1) = 8 d² (N − 1)/b² = 600 at the
        // centres' range: just wider than that width it is used, just narrower it is not.
        for nodes in [256usize, 5] {
            let d = 2.0 / (nodes - 1) as Real;
            let b2_edge = 8.0 * d * d * (nodes - 1) as Real / GEOMETRIC_MAX_LOG;
            for (factor, used) in [(1.001, true), (0.999, false)] {
                let n = RbfNetwork::new(nodes, &CenterSpec::default(), b2_edge * factor).unwrap();
                assert_eq!(
                    n.geometric.is_some(),
                    used,
                    "{nodes} nodes, b² = {factor} × the edge"
                );
            }
        }
        // Per input, the geometric form is used while |ln ρ|·(N − 1) ≤ 600 at the input's
        // own offset r from the nearest centre (one past the end here, on the diagonal):
        // at r = 600 b²/(16 d (N − 1)) = 0.1875 for 64 nodes of b² = 0.01. Just inside, the
        // result is the geometric form (it differs from the direct one by rounding in some
        // node); just outside, the direct form to the bit.
        let narrowish = RbfNetwork::new(64, &CenterSpec::default(), 0.01).unwrap();
        assert!(narrowish.geometric.is_some());
        let (mut a, mut b) = ([0.0; MAX_NODES], [0.0; MAX_NODES]);
        for (r, geometric) in [(0.1875 * 0.999, true), (0.1875 * 1.001, false)] {
            let z = [1.0 + r; 8];
            let g = narrowish.basis(&z, &mut a);
            let d = narrowish.basis_direct(&z, &mut b);
            assert!(
                d[63] > 1e-20 && d[40] > 0.0,
                "r = {r}: the nearest nodes are not 0"
            );
            let same = g
                .iter()
                .zip(d.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert_eq!(!same, geometric, "r = {r}");
        }
        // So narrow that the powers could overflow: the direct form.
        let narrow = RbfNetwork::new(256, &CenterSpec::default(), 1e-4).unwrap();
        assert!(narrow.geometric.is_none());
        // Far outside the centres, and NaN, also take the direct form.
        let n = RbfNetwork::new(64, &CenterSpec::default(), 16.0).unwrap();
        let mut a = [0.0; MAX_NODES];
        let mut b = [0.0; MAX_NODES];
        for z in [[1e6; 8], [-1e6; 8], [Real::NAN; 8]] {
            let g = n.basis(&z, &mut a);
            let d = n.basis_direct(&z, &mut b);
            for (x, y) in g.iter().zip(d.iter()) {
                assert!(
                    x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
                    "{x} vs {y}"
                );
            }
        }
    }

    proptest! {
        #[test]
        fn basis_is_in_unit_interval_and_peaks_at_centres(
            z in proptest::array::uniform8(-3.0f64..3.0), nodes in 1usize..=256, b2 in 0.1f64..50.0
        ) {
            let n = RbfNetwork::new(nodes, &CenterSpec::default(), b2).unwrap();
            let mut buf = [0.0; MAX_NODES];
            let phi = n.basis(&z, &mut buf);
            prop_assert_eq!(phi.len(), nodes);
            for (j, &p) in phi.iter().enumerate() {
                prop_assert!(p > 0.0 || z.iter().zip(n.center(j)).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / b2 > 700.0);
                prop_assert!(p <= 1.0);
            }
            let c = *n.center(nodes / 2);
            let mut buf2 = [0.0; MAX_NODES];
            prop_assert_eq!(n.basis(&c, &mut buf2)[nodes / 2], 1.0);
        }
    }
}
