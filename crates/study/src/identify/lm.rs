//! Least squares: the linear fit with its covariance, and Levenberg–Marquardt for nonlinear
//! residuals with box bounds, both on nalgebra `DMatrix`.
//!
//! For residuals `r(p) ∈ Rᵐ` of `n` parameters the estimate minimizes `½‖r‖²`, and near the
//! optimum the covariance of the estimate is `s² (JᵀJ)⁻¹` with `J = ∂r/∂p` and
//! `s² = ‖r‖²/(m − n)` (Gauss–Markov for independent errors of equal variance).

use helictl_core::Real;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A least-squares estimate's uncertainty: `s² (JᵀJ)⁻¹`, its standard errors and the
/// condition number of `J`.
#[derive(Debug, Clone, PartialEq)]
pub struct Covariance {
    /// Residual variance `s² = ‖r‖²/(m − n)`.
    pub s2: Real,
    /// `s² (JᵀJ)⁻¹` (pseudo-inverse on the eigenvalues above `1e-14·λ_max`).
    pub cov: DMatrix<Real>,
    /// Condition number of `J`: `√(λ_max/λ_min)` of `JᵀJ` (∞ when singular).
    pub condition: Real,
}

impl Covariance {
    /// Standard errors, `√diag(cov)`.
    pub fn std_errors(&self) -> Vec<Real> {
        (0..self.cov.nrows())
            .map(|i| self.cov[(i, i)].max(0.0).sqrt())
            .collect()
    }

    /// The correlation matrix `cov_ij / (σ_i σ_j)` (0 where a σ is 0).
    pub fn correlations(&self) -> DMatrix<Real> {
        let s = self.std_errors();
        DMatrix::from_fn(self.cov.nrows(), self.cov.ncols(), |i, j| {
            if s[i] > 0.0 && s[j] > 0.0 {
                self.cov[(i, j)] / (s[i] * s[j])
            } else if i == j {
                1.0
            } else {
                0.0
            }
        })
    }
}

/// `s² (JᵀJ)⁻¹` from the Jacobian `j` (m × n) and the residuals `r` at the estimate.
pub fn covariance(j: &DMatrix<Real>, r: &DVector<Real>) -> Covariance {
    let (m, n) = j.shape();
    let dof = m.saturating_sub(n).max(1) as Real;
    let s2 = r.norm_squared() / dof;
    let jtj = j.tr_mul(j);
    let (inv, condition) = pseudo_inverse_sym(&jtj);
    Covariance {
        s2,
        cov: inv * s2,
        condition,
    }
}

/// `A⁻¹` of a symmetric positive semi-definite `A` through its eigen-decomposition
/// (eigenvalues below `1e-14·λ_max` are dropped), and `√(λ_max/λ_min)`.
pub fn pseudo_inverse_sym(a: &DMatrix<Real>) -> (DMatrix<Real>, Real) {
    let n = a.nrows();
    if n == 0 {
        return (DMatrix::zeros(0, 0), 1.0);
    }
    let eig = SymmetricEigen::new(a.clone());
    let (lmax, condition) = spread(&eig.eigenvalues);
    let floor = 1e-14 * lmax;
    let mut d = DMatrix::zeros(n, n);
    for i in 0..n {
        let l = eig.eigenvalues[i];
        if l > floor && l > 0.0 {
            d[(i, i)] = 1.0 / l;
        }
    }
    let inv = &eig.eigenvectors * d * eig.eigenvectors.transpose();
    (inv, condition)
}

/// `√(λ_max/λ_min)` of a symmetric positive semi-definite matrix (∞ when singular; 1 when
/// it is empty).
pub(crate) fn condition_sym(a: &DMatrix<Real>) -> Real {
    if a.nrows() == 0 {
        return 1.0;
    }
    spread(&SymmetricEigen::new(a.clone()).eigenvalues).1
}

/// The largest of a symmetric matrix's `eigenvalues` (at least 0), `λ_max`, and
/// `√(λ_max/λ_min)` (∞ when `λ_min ≤ 0`).
fn spread(eigenvalues: &DVector<Real>) -> (Real, Real) {
    let lmax = eigenvalues.iter().cloned().fold(0.0, Real::max);
    let lmin = eigenvalues.iter().cloned().fold(Real::INFINITY, Real::min);
    let condition = if lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        Real::INFINITY
    };
    (lmax, condition)
}

/// A linear least-squares fit `y ≈ X p`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearFit {
    /// The estimate.
    pub p: DVector<Real>,
    /// The residuals `y − X p`.
    pub residuals: DVector<Real>,
    /// Its uncertainty.
    pub covariance: Covariance,
}

/// Solves `min ‖X p − y‖²` by the QR decomposition of `X` (with the pseudo-inverse of the
/// normal equations when `X` is rank-deficient); `None` when `X` has no rows or columns.
pub fn linear_least_squares(x: &DMatrix<Real>, y: &DVector<Real>) -> Option<LinearFit> {
    let (m, n) = x.shape();
    if m == 0 || n == 0 || m < n {
        return None;
    }
    let qr = x.clone().qr();
    let qty = qr.q().tr_mul(y);
    let p = qr
        .r()
        .solve_upper_triangular(&qty)
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .unwrap_or_else(|| {
            let (inv, _) = pseudo_inverse_sym(&x.tr_mul(x));
            inv * x.tr_mul(y)
        });
    let residuals = y - x * &p;
    let covariance = covariance(x, &residuals);
    Some(LinearFit {
        p,
        residuals,
        covariance,
    })
}

/// Settings of [`levenberg_marquardt`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Most iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: Real,
    /// Stop when the step's norm is below this (in the parameters' units).
    pub step_tolerance: Real,
    /// Initial damping `λ` (relative to `diag(JᵀJ)`).
    pub lambda0: Real,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 50,
            cost_tolerance: 1e-10,
            step_tolerance: 1e-12,
            lambda0: 1e-3,
        }
    }
}

/// The result of [`levenberg_marquardt`].
#[derive(Debug, Clone, PartialEq)]
pub struct LmResult {
    /// The estimate.
    pub p: DVector<Real>,
    /// The residuals at `p`.
    pub residuals: DVector<Real>,
    /// The Jacobian at `p` (the last one evaluated at an accepted point).
    pub jacobian: DMatrix<Real>,
    /// `½‖r‖²` at `p`.
    pub cost: Real,
    /// Iterations done (a two-pass fit: of both passes).
    pub iterations: usize,
    /// Whether a tolerance was met (rather than the iteration cap).
    pub converged: bool,
}

/// Why [`levenberg_marquardt`] could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LmError {
    /// The residuals or the Jacobian at the starting point could not be computed.
    #[error("the residuals at the starting point are not finite")]
    BadStart,
}

/// Levenberg–Marquardt with Marquardt's scaling: each step solves
/// `(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr` (Cholesky, with a small ridge when singular), clips
/// `p + δ` into `[lower, upper]`, accepts it if the cost falls (then `λ ← λ/3`), else rejects
/// it (`λ ← 4λ`). `residuals` returns `None` where the model cannot be evaluated (treated as
/// an infinite cost); `jacobian(p, r)` returns `∂r/∂p` at an accepted point.
pub fn levenberg_marquardt<R, J>(
    p0: &DVector<Real>,
    lower: &DVector<Real>,
    upper: &DVector<Real>,
    mut residuals: R,
    mut jacobian: J,
    opts: &LmOptions,
) -> Result<LmResult, LmError>
where
    R: FnMut(&DVector<Real>) -> Option<DVector<Real>>,
    J: FnMut(&DVector<Real>, &DVector<Real>) -> Option<DMatrix<Real>>,
{
    let clip = |p: DVector<Real>| DVector::from_fn(p.len(), |i, _| p[i].clamp(lower[i], upper[i]));
    let finite = |r: &DVector<Real>| r.iter().all(|v| v.is_finite());
    let mut p = clip(p0.clone());
    let mut r = residuals(&p).filter(finite).ok_or(LmError::BadStart)?;
    let mut cost: Real = 0.5 * r.norm_squared();
    let mut jac = jacobian(&p, &r).ok_or(LmError::BadStart)?;
    let mut lambda = opts.lambda0;
    let mut iterations = 0;
    let mut converged = false;
    let n = p.len();
    while iterations < opts.max_iterations {
        iterations += 1;
        let jtj = jac.tr_mul(&jac);
        let g = jac.tr_mul(&r);
        let mut accepted = false;
        let mut small_step = false;
        // inner loop: raise λ until a step lowers the cost
        for _ in 0..30 {
            let mut a = jtj.clone();
            for i in 0..n {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let delta = match a.clone().cholesky() {
                Some(c) => c.solve(&(-&g)),
                None => {
                    for i in 0..n {
                        a[(i, i)] += 1e-9 * (1.0 + jtj[(i, i)]);
                    }
                    match a.cholesky() {
                        Some(c) => c.solve(&(-&g)),
                        None => break,
                    }
                }
            };
            let trial = clip(&p + &delta);
            let step = (&trial - &p).norm();
            if step < opts.step_tolerance * (1.0 + p.norm()) {
                small_step = true;
                break;
            }
            match residuals(&trial).filter(finite) {
                Some(rt) => {
                    let ct = 0.5 * rt.norm_squared();
                    if ct < cost {
                        let rel = (cost - ct) / cost.max(Real::MIN_POSITIVE);
                        p = trial;
                        r = rt;
                        cost = ct;
                        lambda = (lambda / 3.0).max(1e-12);
                        accepted = true;
                        if rel < opts.cost_tolerance {
                            converged = true;
                        }
                        break;
                    }
                    lambda *= 4.0;
                }
                None => lambda *= 4.0,
            }
            if lambda > 1e16 {
                break;
            }
        }
        if accepted {
            match jacobian(&p, &r) {
                Some(j) => jac = j,
                None => break,
            }
        }
        if !accepted || converged || small_step {
            converged = converged || small_step || !accepted;
            break;
        }
    }
    Ok(LmResult {
        p,
        residuals: r,
        jacobian: jac,
        cost,
        iterations,
        converged,
    })
}

/// The forward-difference Jacobian of `f` at `p` (where `f(p) = r0`), step
/// `h_i = rel·max(|p_i|, 1)`; `None` if an evaluation fails.
pub fn forward_jacobian<F>(
    mut f: F,
    p: &DVector<Real>,
    r0: &DVector<Real>,
    rel: Real,
) -> Option<DMatrix<Real>>
where
    F: FnMut(&DVector<Real>) -> Option<DVector<Real>>,
{
    let mut j = DMatrix::zeros(r0.len(), p.len());
    for i in 0..p.len() {
        let h = rel * p[i].abs().max(1.0);
        let mut q = p.clone();
        q[i] += h;
        let r = f(&q)?;
        j.set_column(i, &((r - r0) / h));
    }
    Some(j)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_core::{Rng, SeedableRng};

    fn normal(rng: &mut ChaCha8Rng) -> Real {
        let u1 = 1.0 - (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        let u2 = (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    #[test]
    fn lm_solves_rosenbrock_as_least_squares() {
        // r = [10 (p1 − p0²), 1 − p0]: minimum 0 at (1, 1), from the classic start
        let res = |p: &DVector<Real>| {
            Some(DVector::from_vec(vec![
                10.0 * (p[1] - p[0] * p[0]),
                1.0 - p[0],
            ]))
        };
        let jac = |p: &DVector<Real>, _: &DVector<Real>| {
            Some(DMatrix::from_row_slice(
                2,
                2,
                &[-20.0 * p[0], 10.0, -1.0, 0.0],
            ))
        };
        let inf = DVector::from_element(2, Real::INFINITY);
        let out = levenberg_marquardt(
            &DVector::from_vec(vec![-1.2, 1.0]),
            &(-&inf),
            &inf,
            res,
            jac,
            &LmOptions {
                max_iterations: 200,
                ..LmOptions::default()
            },
        )
        .unwrap();
        assert!(
            (out.p[0] - 1.0).abs() < 1e-8 && (out.p[1] - 1.0).abs() < 1e-8,
            "{:?}",
            out.p
        );
        assert!(out.cost < 1e-16);
    }

    #[test]
    fn lm_respects_bounds() {
        // minimum at p = −2, bound p ≥ 0.5: the estimate sits on the bound
        let res = |p: &DVector<Real>| Some(DVector::from_vec(vec![p[0] + 2.0]));
        let out = levenberg_marquardt(
            &DVector::from_vec(vec![3.0]),
            &DVector::from_vec(vec![0.5]),
            &DVector::from_vec(vec![10.0]),
            res,
            |p, r| forward_jacobian(res, p, r, 1e-7),
            &LmOptions::default(),
        )
        .unwrap();
        assert_eq!(out.p[0], 0.5);
    }

    #[test]
    fn linear_fit_covariance_matches_the_monte_carlo_spread() {
        // y = X p + σ e with known X and σ: the estimates' sample covariance over many noise
        // draws must match σ² (XᵀX)⁻¹, and the reported s² (XᵀX)⁻¹ must too on average.
        let (m, sigma) = (60, 0.3);
        let x = DMatrix::from_fn(m, 3, |i, j| {
            let t = i as Real / m as Real;
            match j {
                0 => 1.0,
                1 => t,
                _ => (5.0 * t).sin(),
            }
        });
        let p_true = DVector::from_vec(vec![0.5, -1.0, 2.0]);
        let (exact, _) = pseudo_inverse_sym(&x.tr_mul(&x));
        let exact = exact * (sigma * sigma);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let draws = 4000;
        let mut mean = DVector::zeros(3);
        let mut ests = Vec::new();
        let mut reported = DMatrix::zeros(3, 3);
        for _ in 0..draws {
            let e = DVector::from_fn(m, |_, _| sigma * normal(&mut rng));
            let y = &x * &p_true + e;
            let fit = linear_least_squares(&x, &y).unwrap();
            mean += &fit.p / draws as Real;
            reported += &fit.covariance.cov / draws as Real;
            ests.push(fit.p);
        }
        let mut sample = DMatrix::zeros(3, 3);
        for p in &ests {
            let d = p - &mean;
            sample += &d * d.transpose() / (draws - 1) as Real;
        }
        for i in 0..3 {
            // unbiased: the mean within 4 standard errors of the mean
            let se_mean = (exact[(i, i)] / draws as Real).sqrt();
            assert!((mean[i] - p_true[i]).abs() < 4.0 * se_mean, "{i}");
            for j in 0..3 {
                let scale = (exact[(i, i)] * exact[(j, j)]).sqrt();
                // a variance estimated from 4000 draws is good to about √(2/4000) ≈ 2.2 %
                assert!(
                    (sample[(i, j)] - exact[(i, j)]).abs() < 0.08 * scale,
                    "{i},{j}"
                );
                assert!(
                    (reported[(i, j)] - exact[(i, j)]).abs() < 0.02 * scale,
                    "{i},{j}"
                );
            }
        }
    }

    #[test]
    fn lm_on_a_linear_problem_gives_the_linear_fit_and_its_covariance() {
        let x = DMatrix::from_fn(20, 2, |i, j| if j == 0 { 1.0 } else { i as Real });
        let y = DVector::from_fn(20, |i, _| 1.0 + 0.5 * i as Real + 0.1 * (i as Real).sin());
        let lin = linear_least_squares(&x, &y).unwrap();
        let res = |p: &DVector<Real>| Some(&x * p - &y);
        let inf = DVector::from_element(2, Real::INFINITY);
        let out = levenberg_marquardt(
            &DVector::zeros(2),
            &(-&inf),
            &inf,
            res,
            |_, _| Some(x.clone()),
            &LmOptions::default(),
        )
        .unwrap();
        assert!((&out.p - &lin.p).norm() < 1e-9);
        let c = covariance(&out.jacobian, &out.residuals);
        assert!((&c.cov - &lin.covariance.cov).norm() < 1e-9 * lin.covariance.cov.norm());
        assert!(c.condition > 1.0 && c.condition.is_finite());
    }
}
