//! CMA-ES, the (μ/μ_w, λ) evolution strategy with cumulative step-size adaptation and the
//! rank-one and rank-μ covariance updates, as in N. Hansen, "The CMA Evolution Strategy: A
//! Tutorial" (2016), with its default constants. Seeded (ChaCha8), so a run is
//! reproducible; ask/tell, so the caller evaluates a generation however it likes (in
//! parallel).

use helictl_core::Real;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// The state of one CMA-ES run.
#[derive(Debug, Clone)]
pub struct CmaEs {
    n: usize,
    lambda: usize,
    mu: usize,
    weights: Vec<Real>,
    mueff: Real,
    cc: Real,
    cs: Real,
    c1: Real,
    cmu: Real,
    damps: Real,
    chi_n: Real,
    /// The distribution mean `m`.
    pub mean: DVector<Real>,
    /// The step size `σ`.
    pub sigma: Real,
    c: DMatrix<Real>,
    b: DMatrix<Real>,
    d: DVector<Real>,
    pc: DVector<Real>,
    ps: DVector<Real>,
    rng: ChaCha8Rng,
    generation: usize,
}

impl CmaEs {
    /// A run from `x0` with step size `sigma0` and `seed`; population `λ = 4 + ⌊3 ln n⌋`
    /// unless `lambda` is given (at least 2).
    pub fn new(x0: &[Real], sigma0: Real, seed: u64, lambda: Option<usize>) -> Self {
        let n = x0.len().max(1);
        let nf = n as Real;
        let lambda = lambda
            .unwrap_or(4 + (3.0 * nf.ln()).floor() as usize)
            .max(2);
        let mu = lambda / 2;
        let raw: Vec<Real> = (1..=mu)
            .map(|i| ((lambda as Real + 1.0) / 2.0).ln() - (i as Real).ln())
            .collect();
        let sum: Real = raw.iter().sum();
        let weights: Vec<Real> = raw.iter().map(|w| w / sum).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<Real>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        CmaEs {
            n,
            lambda,
            mu,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean: DVector::from_column_slice(x0),
            sigma: sigma0,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            rng: ChaCha8Rng::seed_from_u64(seed),
            generation: 0,
        }
    }

    /// The population size λ.
    pub fn lambda(&self) -> usize {
        self.lambda
    }

    /// Generations told so far.
    pub fn generation(&self) -> usize {
        self.generation
    }

    fn normal(&mut self) -> Real {
        let u1 = 1.0 - (self.rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        let u2 = (self.rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// λ new candidates `x_k = m + σ B D z_k`, `z_k ~ N(0, I)`.
    pub fn ask(&mut self) -> Vec<DVector<Real>> {
        (0..self.lambda)
            .map(|_| {
                let z = DVector::from_fn(self.n, |_, _| self.normal());
                let y = &self.b * z.component_mul(&self.d);
                &self.mean + y * self.sigma
            })
            .collect()
    }

    /// Updates the distribution from the candidates `xs` of the last [`ask`](Self::ask)
    /// and `order`, their indices from best to worst (at least μ of them).
    pub fn tell(&mut self, xs: &[DVector<Real>], order: &[usize]) {
        let n = self.n as Real;
        let old = self.mean.clone();
        let ys: Vec<DVector<Real>> = order
            .iter()
            .take(self.mu)
            .map(|&k| (&xs[k] - &old) / self.sigma)
            .collect();
        let mut yw = DVector::zeros(self.n);
        for (w, y) in self.weights.iter().zip(&ys) {
            yw += y * *w;
        }
        self.mean = &old + &yw * self.sigma;
        // C^{-1/2} y_w = B D⁻¹ Bᵀ y_w
        let inv_d = self.d.map(|v| 1.0 / v);
        let c_inv_sqrt_yw = &self.b * (self.b.tr_mul(&yw)).component_mul(&inv_d);
        self.ps = &self.ps * (1.0 - self.cs)
            + c_inv_sqrt_yw * (self.cs * (2.0 - self.cs) * self.mueff).sqrt();
        self.generation += 1;
        let ps_norm = self.ps.norm();
        let denom = (1.0 - (1.0 - self.cs).powi(2 * self.generation as i32)).sqrt();
        let hsig = ps_norm / denom < (1.4 + 2.0 / (n + 1.0)) * self.chi_n;
        let h = if hsig { 1.0 } else { 0.0 };
        self.pc = &self.pc * (1.0 - self.cc)
            + &yw * (h * (self.cc * (2.0 - self.cc) * self.mueff).sqrt());
        let mut rank_mu = DMatrix::zeros(self.n, self.n);
        for (w, y) in self.weights.iter().zip(&ys) {
            rank_mu += y * y.transpose() * *w;
        }
        let keep = 1.0 - self.c1 - self.cmu + (1.0 - h) * self.c1 * self.cc * (2.0 - self.cc);
        self.c = &self.c * keep + &self.pc * self.pc.transpose() * self.c1 + rank_mu * self.cmu;
        self.sigma *= ((self.cs / self.damps) * (ps_norm / self.chi_n - 1.0)).exp();
        // enforce symmetry, then B and D from the eigen-decomposition
        let c = (&self.c + self.c.transpose()) * 0.5;
        let eig = SymmetricEigen::new(c.clone());
        self.c = c;
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|v| v.max(1e-300).sqrt());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimize(
        f: impl Fn(&DVector<Real>) -> Real,
        x0: &[Real],
        sigma: Real,
        seed: u64,
        gens: usize,
    ) -> (DVector<Real>, Real) {
        let mut es = CmaEs::new(x0, sigma, seed, None);
        let mut best = (
            DVector::from_column_slice(x0),
            f(&DVector::from_column_slice(x0)),
        );
        for _ in 0..gens {
            let xs = es.ask();
            let fs: Vec<Real> = xs.iter().map(&f).collect();
            let mut order: Vec<usize> = (0..xs.len()).collect();
            order.sort_by(|&a, &b| fs[a].total_cmp(&fs[b]));
            if fs[order[0]] < best.1 {
                best = (xs[order[0]].clone(), fs[order[0]]);
            }
            es.tell(&xs, &order);
        }
        best
    }

    #[test]
    fn minimizes_a_sphere() {
        let (x, fx) = minimize(
            |x| x.norm_squared(),
            &[3.0, -2.0, 1.0, 4.0, -1.0],
            2.0,
            1,
            300,
        );
        assert!(fx < 1e-12, "{fx} at {x:?}");
    }

    #[test]
    fn minimizes_rosenbrock_in_four_dimensions() {
        let rosen = |x: &DVector<Real>| {
            (0..x.len() - 1)
                .map(|i| 100.0 * (x[i + 1] - x[i] * x[i]).powi(2) + (1.0 - x[i]).powi(2))
                .sum::<Real>()
        };
        for seed in [1, 2, 3] {
            let (x, fx) = minimize(rosen, &[-1.0, 1.0, -1.0, 1.0], 0.5, seed, 1500);
            assert!(fx < 1e-10, "seed {seed}: {fx} at {x:?}");
            for v in x.iter() {
                assert!((v - 1.0).abs() < 1e-4, "seed {seed}: {x:?}");
            }
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_run() {
        let run = |seed| {
            let mut es = CmaEs::new(&[1.0, 2.0], 0.3, seed, None);
            for _ in 0..5 {
                let xs = es.ask();
                let order: Vec<usize> = {
                    let mut o: Vec<usize> = (0..xs.len()).collect();
                    o.sort_by(|&a, &b| xs[a].norm().total_cmp(&xs[b].norm()));
                    o
                };
                es.tell(&xs, &order);
            }
            (es.mean.clone(), es.sigma)
        };
        assert_eq!(run(4), run(4));
        assert_ne!(run(4), run(5));
    }
}
