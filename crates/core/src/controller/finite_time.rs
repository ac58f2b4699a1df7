//! Adaptive NN finite-time baseline (SPEC §5): our reconstruction of the finite-time
//! backstepping family the paper compares against ("[44]"), not that paper's exact law.
//!
//! ```text
//! α  = q̇_d − ½ z1 − k1 sig^(2γ−1)(z1)
//! u  = H⁻¹ ( −G − z1 − Θ̂ᵀΦ + α̇ − ½ z2 − k2 sig^(2γ−1)(z2) )
//! Θ̂̇ = Γ ( Φ z2ᵀ − σ_Θ Θ̂ )
//! ```
//! with `sig^a(x) = |x|^a sign(x)` elementwise, linear `x v^(a−1)` for |x| < v so its slope
//! (and α̇) stays finite. Same RBF network and Γ as the proposed controller; σ_Θ = 1 by
//! default because with σ_Θ = 0.01 the σ-modification law winds up during the initial
//! saturation.

use super::weights::{Basis, Weights};
use super::{Controller, ControllerContext, Diagnostics, cancel_input_gain, gap, nn_input};
use crate::constraint::Constraint;
use crate::dual::{Dual, seed, split};
use crate::error::{ParamError, non_negative, positive};
use crate::plant::{InverseModel, State};
use crate::rbf::{CenterSpec, RbfNetwork};
use crate::reference::RefSample;
use crate::{Real, Vec2};

/// Gains of the finite-time controller (scenario `kind = "finite-time"`).
/// Defaults: Sec. IV (k1 = k2 = 4), γ = 0.75, σ_Θ = 1.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct FiniteTimeParams {
    /// k1 > 0: gain on sig^(2γ−1)(z1) in α.
    pub k1: Real,
    /// k2 > 0: gain on sig^(2γ−1)(z2) in u.
    pub k2: Real,
    /// γ ∈ (0.5, 1): the power of V̇ ≤ −cV^γ + d.
    pub gamma: Real,
    /// v > 0: half-width of the linear region of sig (rad or rad/s).
    pub sig_linear: Real,
    /// Γ_Θ > 0: NN adaptation rate.
    pub gamma_theta: Real,
    /// σ_Θ ≥ 0: leakage of Θ̂.
    pub sigma_theta: Real,
    /// Number of RBF nodes.
    pub nodes: usize,
    /// RBF centres.
    pub centers: CenterSpec,
    /// RBF width b².
    pub width_sq: Real,
}

impl Default for FiniteTimeParams {
    fn default() -> Self {
        FiniteTimeParams {
            k1: 4.0,
            k2: 4.0,
            gamma: 0.75,
            sig_linear: 0.01,
            gamma_theta: 15.0,
            sigma_theta: 1.0,
            nodes: 64,
            centers: CenterSpec::default(),
            width_sq: 16.0,
        }
    }
}

impl FiniteTimeParams {
    /// Checks every gain.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("k1", self.k1)?;
        positive("k2", self.k2)?;
        crate::error::finite("gamma", self.gamma)?;
        if !(self.gamma > 0.5 && self.gamma < 1.0) {
            return Err(ParamError::OutOfRange {
                field: "gamma",
                value: self.gamma,
                valid: "in the open interval (0.5, 1)",
            });
        }
        positive("sig_linear", self.sig_linear)?;
        positive("gamma_theta", self.gamma_theta)?;
        non_negative("sigma_theta", self.sigma_theta)?;
        RbfNetwork::new(self.nodes, &self.centers, self.width_sq)?;
        Ok(())
    }
}

/// `sig^a(x)` with its linear core `x·v^(a−1)` for |x| < v: the exponent, the core's
/// half-width and its slope, computed once (the slope is what every step in the core uses).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sig {
    a: Real,
    v: Real,
    slope: Real,
}

impl Sig {
    /// sig^a with its linear core on |x| < v.
    pub(crate) fn new(a: Real, v: Real) -> Self {
        Sig {
            a,
            v,
            slope: libm::pow(v, a - 1.0),
        }
    }

    /// `sig^a(x)` on a dual number.
    #[inline]
    pub(crate) fn eval(&self, x: Dual) -> Dual {
        if x.re.abs() < self.v {
            x.scale(self.slope)
        } else {
            let m = Dual::new(x.re.abs(), x.du * x.re.signum()).powf(self.a);
            if x.re < 0.0 { -m } else { m }
        }
    }
}

/// The finite-time controller.
#[derive(Debug, Clone)]
pub struct FiniteTime {
    p: FiniteTimeParams,
    /// The nominal model G, H⁻¹ of Eq. 6–7, its constant part computed once.
    model: InverseModel,
    constraint: Constraint,
    ts: Real,
    net: RbfNetwork,
    /// sig^(2γ−1) of α and u.
    sig: Sig,
    theta_hat: Weights,
    phi: Basis,
    diag: Diagnostics,
}

impl FiniteTime {
    /// Builds the controller; errors name the offending gain.
    pub fn new(p: &FiniteTimeParams, ctx: &ControllerContext) -> Result<Self, ParamError> {
        p.validate()?;
        ctx.validate()?;
        Ok(FiniteTime {
            p: p.clone(),
            model: ctx.plant.inverse_model(),
            constraint: ctx.constraint,
            ts: ctx.sample_period,
            net: RbfNetwork::new(p.nodes, &p.centers, p.width_sq)?,
            sig: Sig::new(2.0 * p.gamma - 1.0, p.sig_linear),
            theta_hat: Weights::zero(),
            phi: Basis::new(p.nodes),
            diag: Diagnostics::default(),
        })
    }

    /// α and α̇ from z1 (seeded with ż1) and q̇_d (seeded with q̈_d).
    pub(crate) fn virtual_control(&self, z1: [Dual; 2], qd_dot: [Dual; 2]) -> [Dual; 2] {
        // two direct calls: `[0, 1].map(…)` compiled to an out-of-line call per element
        let axis = |i: usize| qd_dot[i] - z1[i].scale(0.5) - self.sig.eval(z1[i]).scale(self.p.k1);
        [axis(0), axis(1)]
    }
}

impl Controller for FiniteTime {
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        let p = &self.p;
        let z1 = y.q1 - r.qd;
        let z1_dot = y.q2 - r.qd_dot;
        let al = self.virtual_control(seed(z1, z1_dot), seed(r.qd_dot, r.qd_ddot));
        let (alpha, alpha_dot) = split(al);
        let z2 = y.q2 - alpha;
        let sig2 = Vec2::new(
            self.sig.eval(Dual::constant(z2[0])).re,
            self.sig.eval(Dual::constant(z2[1])).re,
        );

        self.phi.eval(&self.net, &nn_input(y, r));
        let nn = self.theta_hat.output(&self.phi);
        let (g, h_inv) = self.model.g_vec_and_h_inv(y);
        let bracket = -g - z1 - nn + alpha_dot - z2 * 0.5 - sig2 * p.k2;
        let u = cancel_input_gain(h_inv, bracket);
        // Θ̂̇ = Γ(Φ z2ᵀ − σ_Θ Θ̂), one explicit step of Ts, after u, which does not need it.
        let norm_sq =
            self.theta_hat
                .update::<false>(&self.phi, z2, self.ts * p.gamma_theta, p.sigma_theta);

        self.diag.theta_hat_norm = libm::sqrt(norm_sq);
        self.diag.v1 = 0.5 * z1.norm_squared();
        let c = self.constraint.c(t);
        self.diag.barrier_gap = gap(c, &z1);
        self.diag.c = Some(c);
        self.diag.z2 = z2;
        self.diag.alpha_dot = alpha_dot;
        super::finite_command(u)
    }

    fn reset(&mut self) {
        self.theta_hat = Weights::zero();
        self.diag = Diagnostics::default();
    }

    fn diagnostics(&self) -> Diagnostics {
        self.diag
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantParams;
    use crate::reference::Reference;

    #[test]
    fn alpha_dot_matches_finite_difference_on_both_sides_of_the_linear_core() {
        let ctx = ControllerContext {
            plant: PlantParams::paper(),
            constraint: Constraint::default(),
            sample_period: 1e-3,
        };
        let c = FiniteTime::new(&FiniteTimeParams::default(), &ctx).unwrap();
        let reference = Reference::default();
        for amp in [0.004, 0.3] {
            let q1 = |t: Real| [amp * libm::sin(1.3 * t + 0.2), amp * libm::cos(0.7 * t)];
            let q1d = |t: Real| {
                [
                    amp * 1.3 * libm::cos(1.3 * t + 0.2),
                    -amp * 0.7 * libm::sin(0.7 * t),
                ]
            };
            let eval = |t: Real| {
                let r = reference.sample(t);
                let (a, b) = (q1(t), q1d(t));
                let z1 = [0, 1].map(|i| Dual::new(a[i] - r.qd[i], b[i] - r.qd_dot[i]));
                let qd = seed(r.qd_dot, r.qd_ddot);
                (c.virtual_control(z1, qd), [0, 1].map(|i| a[i] - r.qd[i]))
            };
            let h = 1e-6;
            let mut checked = 0;
            for k in 0..60 {
                let t = 0.05 + k as Real * 0.1;
                let (al, z) = eval(t);
                let (ap, zp) = eval(t + h);
                let (am, zm) = eval(t - h);
                let v = c.p.sig_linear;
                // skip points where the sig branch changes inside the difference stencil
                if (0..2).any(|i| (zp[i].abs() < v) != (zm[i].abs() < v) || z[i].abs() < 1e-4) {
                    continue;
                }
                for i in 0..2 {
                    let fd = (ap[i].re - am[i].re) / (2.0 * h);
                    let rel = (fd - al[i].du).abs() / al[i].du.abs().max(1e-3);
                    assert!(rel < 1e-6, "amp {amp} t {t} axis {i}: {} vs {fd}", al[i].du);
                }
                checked += 1;
            }
            assert!(checked > 20);
        }
    }

    #[test]
    fn gamma_outside_its_range_is_rejected() {
        let ctx = ControllerContext {
            plant: PlantParams::paper(),
            constraint: Constraint::default(),
            sample_period: 1e-3,
        };
        for g in [0.5, 1.0, Real::NAN] {
            let p = FiniteTimeParams {
                gamma: g,
                ..Default::default()
            };
            assert_eq!(FiniteTime::new(&p, &ctx).unwrap_err().field(), "gamma");
        }
    }
}
