//! The state-variable filter of the equation-error fit: `F(s) = λ³/(s + λ)³` applied to a
//! sampled signal, giving `F u`, `s F u` and `s² F u` without differentiating the data.
//!
//! Because Eq. 1–2 are linear in the parameters, filtering both sides by the same `F`
//! keeps them linear: `J θ̈ = …` becomes `J (s² F θ) = …`, where `s² F θ` is a state of the
//! filter driven by θ. The filter `ẋ = A x + b u` (companion form, `x₁ = F u/λ³`) is
//! discretized exactly for the input's inter-sample shape: angles are interpolated linearly
//! between samples, voltages are held (the ZOH of SPEC §6):
//!
//! ```text
//! x_{k+1} = Φ x_k + Γ₀ u_k + Γ₁ (u_{k+1} − u_k)        (Γ₁ = 0 for a held input)
//! Φ = e^{A Ts},  Γ₀ = ∫₀^Ts e^{A s} ds b,  Γ₁ = (1/Ts) ∫₀^Ts e^{A (Ts − σ)} σ dσ b
//! ```
//!
//! all three read off the exponential of one augmented 5 × 5 matrix.

use helictl_core::Real;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// How a sampled signal behaves between its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interp {
    /// Linear from `u_k` to `u_{k+1}` (measured angles).
    Linear,
    /// Constant `u_k` over `[t_k, t_{k+1})` (applied voltages).
    Hold,
}

/// The filter `λ³/(s + λ)³`, discretized for sample period `Ts`.
#[derive(Debug, Clone, PartialEq)]
pub struct Svf {
    /// Bandwidth `λ` (rad/s).
    pub lambda: Real,
    phi: Matrix3<Real>,
    g0: Vector3<Real>,
    g1: Vector3<Real>,
}

/// `e^M` by scaling and squaring with a 20-term Taylor series (‖M/2^s‖ ≤ 1/2).
fn expm5(m: &SMatrix<Real, 5, 5>) -> SMatrix<Real, 5, 5> {
    let norm = m.abs().row_sum().max();
    let mut s = 0;
    while norm / (1u64 << s) as Real > 0.5 && s < 60 {
        s += 1;
    }
    let a = m / (1u64 << s) as Real;
    let mut term = SMatrix::<Real, 5, 5>::identity();
    let mut sum = term;
    for k in 1..=20 {
        term = term * a / k as Real;
        sum += term;
    }
    for _ in 0..s {
        sum = sum * sum;
    }
    sum
}

impl Svf {
    /// The filter of bandwidth `lambda` (rad/s) for sample period `ts` (s).
    pub fn new(lambda: Real, ts: Real) -> Self {
        let l = lambda;
        let mut m = SMatrix::<Real, 5, 5>::zeros();
        // A (companion form of (s + λ)³ = s³ + 3λ s² + 3λ² s + λ³)
        m[(0, 1)] = 1.0;
        m[(1, 2)] = 1.0;
        m[(2, 0)] = -l * l * l;
        m[(2, 1)] = -3.0 * l * l;
        m[(2, 2)] = -3.0 * l;
        // b = e₃ driven by the input state u, u̇ = w/Ts, ẇ = 0
        m[(2, 3)] = 1.0;
        m[(3, 4)] = 1.0 / ts;
        let e = expm5(&(m * ts));
        Svf {
            lambda,
            phi: e.fixed_view::<3, 3>(0, 0).into_owned(),
            g0: e.fixed_view::<3, 1>(0, 3).into_owned(),
            g1: e.fixed_view::<3, 1>(0, 4).into_owned(),
        }
    }

    /// `[F u, s F u, s² F u]` at every sample of `u` (zero initial state).
    pub fn filter(&self, u: &[Real], interp: Interp) -> [Vec<Real>; 3] {
        let n = u.len();
        let l3 = self.lambda.powi(3);
        let mut out = [
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        ];
        let mut x = Vector3::zeros();
        for k in 0..n {
            for (o, xi) in out.iter_mut().zip(x.iter()) {
                o.push(l3 * xi);
            }
            let du = match interp {
                Interp::Linear if k + 1 < n => u[k + 1] - u[k],
                _ => 0.0,
            };
            x = self.phi * x + self.g0 * u[k] + self.g1 * du;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_a_sine_match_the_analytic_response() {
        // u = sin ωt: after the transient, F u = |F| sin(ωt + ∠F), s F u its derivative, …
        let (lambda, ts, w) = (20.0, 0.001, 3.0);
        let f = Svf::new(lambda, ts);
        let n = 5000;
        let u: Vec<Real> = (0..n).map(|k| (w * k as Real * ts).sin()).collect();
        let [y0, y1, y2] = f.filter(&u, Interp::Linear);
        // F(jω) = λ³/(jω + λ)³
        let mag = (lambda / (w * w + lambda * lambda).sqrt()).powi(3);
        let ph = -3.0 * (w / lambda).atan();
        for k in [3000, 4000, 4999] {
            let t = k as Real * ts;
            let e0 = mag * (w * t + ph).sin();
            let e1 = mag * w * (w * t + ph).cos();
            let e2 = -mag * w * w * (w * t + ph).sin();
            // linear interpolation of a sine sampled at 1 kHz errs by ~ω²Ts²/8
            assert!((y0[k] - e0).abs() < 1e-5, "{k}: {} vs {e0}", y0[k]);
            assert!((y1[k] - e1).abs() < 1e-4, "{k}");
            assert!((y2[k] - e2).abs() < 1e-3, "{k}");
        }
    }

    #[test]
    fn held_input_is_exact_for_a_step() {
        // a unit step held from t = 0: F u = 1 − e^{−λt}(1 + λt + (λt)²/2)
        let (lambda, ts) = (10.0, 0.01);
        let f = Svf::new(lambda, ts);
        let [y0, _, _] = f.filter(&[1.0; 200], Interp::Hold);
        for (k, y) in y0.iter().enumerate() {
            let lt = lambda * k as Real * ts;
            let e = 1.0 - (-lt).exp() * (1.0 + lt + lt * lt / 2.0);
            assert!((y - e).abs() < 1e-12, "{k}: {y} vs {e}");
        }
    }
}
