//! The proposed adaptive NN fixed-time controller (Eq. 24–39, SPEC §4), with and without the
//! logarithmic barrier of Eq. 27.

use super::weights::{Basis, Weights};
use super::{Controller, ControllerContext, Diagnostics, cancel_input_gain, gap, nn_input};
use crate::constraint::Constraint;
use crate::dual::{Dual, DualVec2, dot_self, seed, split};
use crate::error::{ParamError, non_negative, positive};
use crate::plant::{InverseModel, State};
use crate::rbf::{CenterSpec, RbfNetwork};
use crate::reference::RefSample;
use crate::{Real, Vec2};

/// Relative floor of the barrier gap `g = c² − z1ᵀz1`: when ‖z1‖ reaches c the log of
/// Eq. 27 is undefined, so g is clamped to `G_FLOOR·c²` (and the step counted as a
/// violation) instead of producing NaN.
pub const G_FLOOR: Real = 1e-6;

/// Gains of the proposed controller (scenario `kind = "proposed"` /
/// `"proposed-unconstrained"`). Defaults: the paper's simulation values (Sec. IV-A).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ProposedParams {
    /// k11 > 0: gain on V1^(1/2) in α (Eq. 30).
    pub k11: Real,
    /// k12 > 0: gain on V1² in α (Eq. 30).
    pub k12: Real,
    /// k21 > 0: gain on (½z2ᵀz2)^(1/2) in u (Eq. 37).
    pub k21: Real,
    /// k22 > 0: gain on (½z2ᵀz2)² in u (Eq. 37, SPEC's corrected term).
    pub k22: Real,
    /// v1 > 0: floor of z1ᵀz1 in the z1/(z1ᵀz1) factor (Remark 3).
    pub v1: Real,
    /// v2 > 0: floor of z2ᵀz2 in the z2/(z2ᵀz2) factor (Remark 4).
    pub v2: Real,
    /// ρ_c ≥ 0: the controller's bound on |ċ/c| in α (Eq. 30–31); must be ≥ the constraint's
    /// actual decay rate.
    pub rho_c: Real,
    /// ϱ > 0: width of tanh(z2/ϱ) in Eq. 37 and 39.
    pub tanh_width: Real,
    /// Γ_Θ > 0: NN adaptation rate (Eq. 38), Γ = gamma_theta·I.
    pub gamma_theta: Real,
    /// φ_δ > 0: rate of δ̂ (Eq. 39).
    pub phi_delta: Real,
    /// σ_Θ ≥ 0: leakage of Θ̂ (Eq. 38).
    pub sigma_theta: Real,
    /// σ_δ ≥ 0: leakage of δ̂ (Eq. 39).
    pub sigma_delta: Real,
    /// Number of RBF nodes N (Eq. 15), 1..=256.
    pub nodes: usize,
    /// RBF centres.
    pub centers: CenterSpec,
    /// RBF width b² ("variance", Eq. 15).
    pub width_sq: Real,
}

impl Default for ProposedParams {
    fn default() -> Self {
        ProposedParams {
            k11: 2.0,
            k12: 2.0,
            k21: 8.0,
            k22: 5.0,
            v1: 0.05,
            v2: 0.1,
            rho_c: 1.0,
            tanh_width: 0.45,
            gamma_theta: 15.0,
            phi_delta: 2.0,
            sigma_theta: 0.01,
            sigma_delta: 0.01,
            nodes: 64,
            centers: CenterSpec::default(),
            width_sq: 16.0,
        }
    }
}

impl ProposedParams {
    /// The fixed-time bound of Eq. 57, `T_max = 2/μ1 + 4/((1−ε')μ2)`, from the design gains
    /// only: μ1 = min(k11, k21), μ2 = min(k12, k22) (the gain part of Eq. 54–55; the
    /// adaptation terms k13, k14, k23, k24 depend on unknown Θ*). `eps_prime ∈ (0, 1)`.
    pub fn fixed_time_bound(&self, eps_prime: Real) -> Real {
        let mu1 = self.k11.min(self.k21);
        let mu2 = self.k12.min(self.k22);
        2.0 / mu1 + 4.0 / ((1.0 - eps_prime) * mu2)
    }

    /// Checks every gain: positive gains > 0, leakages ≥ 0, network parameters valid.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("k11", self.k11)?;
        positive("k12", self.k12)?;
        positive("k21", self.k21)?;
        positive("k22", self.k22)?;
        positive("v1", self.v1)?;
        positive("v2", self.v2)?;
        non_negative("rho_c", self.rho_c)?;
        positive("tanh_width", self.tanh_width)?;
        positive("gamma_theta", self.gamma_theta)?;
        positive("phi_delta", self.phi_delta)?;
        non_negative("sigma_theta", self.sigma_theta)?;
        non_negative("sigma_delta", self.sigma_delta)?;
        RbfNetwork::new(self.nodes, &self.centers, self.width_sq)?;
        Ok(())
    }
}

/// The proposed controller. `constrained = false` gives the variant of Sec. V-B
/// (V1 = ½z1ᵀz1, no barrier).
#[derive(Debug, Clone)]
pub struct Proposed {
    p: ProposedParams,
    /// The nominal model G, H⁻¹ of Eq. 6–7, its constant part computed once.
    model: InverseModel,
    constraint: Constraint,
    ts: Real,
    constrained: bool,
    net: RbfNetwork,
    /// Θ̂ (N×2) with its Gram matrix.
    theta_hat: Weights,
    delta_hat: Real,
    phi: Basis,
    diag: Diagnostics,
}

/// Result of evaluating the virtual control α (Eq. 30) in dual arithmetic.
pub(crate) struct Virtual {
    pub alpha: DualVec2,
    /// Barrier gap g = c² − z1ᵀz1 after the floor (1 for the unconstrained law).
    pub g: Real,
    /// V1 (Eq. 27, or ½ z1ᵀz1).
    pub v1: Real,
    pub violated: bool,
}

impl Proposed {
    /// Builds the controller. Errors name the offending gain; `rho_c` below the constraint's
    /// decay `constraint.rho` is rejected for the constrained law (Eq. 31 needs
    /// |ċ/c| ≤ ρ_c).
    pub fn new(
        p: &ProposedParams,
        ctx: &ControllerContext,
        constrained: bool,
    ) -> Result<Self, ParamError> {
        p.validate()?;
        ctx.validate()?;
        if constrained && p.rho_c < ctx.constraint.rho {
            return Err(ParamError::Conflict {
                field: "rho_c",
                value: p.rho_c,
                other: "constraint.rho",
                other_value: ctx.constraint.rho,
                requirement: "rho_c >= constraint.rho is required: the barrier design bounds |dc/dt / c| by rho_c (Eq. 30-31)",
            });
        }
        let net = RbfNetwork::new(p.nodes, &p.centers, p.width_sq)?;
        Ok(Proposed {
            p: p.clone(),
            model: ctx.plant.inverse_model(),
            constraint: ctx.constraint,
            ts: ctx.sample_period,
            constrained,
            net,
            theta_hat: Weights::zero(),
            delta_hat: 0.0,
            phi: Basis::new(p.nodes),
            diag: Diagnostics::default(),
        })
    }

    /// Θ̂ row j.
    pub fn theta_hat(&self, j: usize) -> [Real; 2] {
        self.theta_hat.row(j)
    }

    /// δ̂.
    pub fn delta_hat(&self) -> Real {
        self.delta_hat
    }

    /// The virtual control α of Eq. 30 (or its unconstrained form) with its exact time
    /// derivative: z1 is seeded with ż1 = q2 − q̇_d, c with ċ and q̇_d with q̈_d.
    pub(crate) fn virtual_control(&self, z1: DualVec2, c: Dual, qd_dot: DualVec2) -> Virtual {
        let p = &self.p;
        let s = dot_self(&z1);
        // Remark 3: z1ᵀz1 below v1 is replaced by v1 (a constant, derivative 0).
        let n1 = if s.re >= p.v1 {
            s
        } else {
            Dual::constant(p.v1)
        };
        let (alpha, g, v1, violated);
        if self.constrained {
            let c2 = c * c;
            let mut gd = c2 - s;
            let floor = G_FLOOR * c2.re;
            let viol = gd.re <= floor;
            // L = ½ ln(c²/g) (Eq. 27); −½ ln(1 − s/c²) keeps precision for small errors.
            let l = if viol {
                gd = Dual::constant(floor);
                (c2 / gd).ln().scale(0.5)
            } else {
                (-(s / c2)).ln_1p().scale(-0.5)
            };
            let ratio = gd / n1;
            let shape = ratio * (l.sqrt().scale(p.k11) + (l * l).scale(p.k12));
            let lin = 0.5 + p.rho_c;
            alpha = [
                -(z1[0] * shape) + qd_dot[0] - z1[0].scale(lin),
                -(z1[1] * shape) + qd_dot[1] - z1[1].scale(lin),
            ];
            g = gd.re;
            v1 = l.re;
            violated = viol;
        } else {
            let l = s.scale(0.5);
            let shape = (l.sqrt().scale(p.k11) + (l * l).scale(p.k12)) / n1;
            alpha = [
                -(z1[0] * shape) + qd_dot[0] - z1[0].scale(0.5),
                -(z1[1] * shape) + qd_dot[1] - z1[1].scale(0.5),
            ];
            g = 1.0;
            v1 = l.re;
            violated = false;
        }
        Virtual {
            alpha,
            g,
            v1,
            violated,
        }
    }
}

impl Controller for Proposed {
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        let p = &self.p;
        let z1 = y.q1 - r.qd;
        let z1_dot = y.q2 - r.qd_dot;
        let (c, c_dot) = self.constraint.c_and_c_dot(t);
        let c = Dual::new(c, c_dot);
        let vc = self.virtual_control(seed(z1, z1_dot), c, seed(r.qd_dot, r.qd_ddot));
        let (alpha, alpha_dot) = split(vc.alpha);
        let z2 = y.q2 - alpha;

        // NN output Θ̂ᵀΦ(Z) of Eq. 32 with the current weights.
        self.phi.eval(&self.net, &nn_input(y, r));
        let nn = self.theta_hat.output(&self.phi);

        let s2 = z2.norm_squared();
        let n2 = s2.max(p.v2);
        let th = Vec2::new(
            libm::tanh(z2[0] / p.tanh_width),
            libm::tanh(z2[1] / p.tanh_width),
        );
        let barrier = if self.constrained { 0.5 / vc.g } else { 0.5 };
        // Eq. 37 with SPEC's corrected last term −k22·¼(z2ᵀz2)z2.
        let (g, h_inv) = self.model.g_vec_and_h_inv(y);
        let bracket = -g - z2 * barrier - nn + alpha_dot
            - th * self.delta_hat
            - z2 * 0.5
            - z2 * (p.k21 / n2 * libm::sqrt(0.5 * s2))
            - z2 * (p.k22 * 0.25 * s2);
        let u = cancel_input_gain(h_inv, bracket);

        // Eq. 38 and 39, one explicit step of Ts each, after u, which does not need them.
        let norm_sq =
            self.theta_hat
                .update::<true>(&self.phi, z2, self.ts * p.gamma_theta, p.sigma_theta);
        let dh = self.delta_hat;
        let next = dh + self.ts * p.phi_delta * (z2.dot(&th) - dh * dh * dh - p.sigma_delta * dh);
        // δ̂ holds its value through a step that would make it non-finite (Θ̂ restarts from 0
        // in Weights::update)
        if next.is_finite() {
            self.delta_hat = next;
        }

        self.diag.theta_hat_norm = libm::sqrt(norm_sq);
        self.diag.delta_hat = self.delta_hat;
        self.diag.v1 = vc.v1;
        self.diag.barrier_gap = gap(c.re, &z1);
        self.diag.c = Some(c.re);
        if vc.violated {
            self.diag.violations += 1;
        }
        self.diag.z2 = z2;
        self.diag.alpha_dot = alpha_dot;
        super::finite_command(u)
    }

    fn reset(&mut self) {
        self.theta_hat = Weights::zero();
        self.delta_hat = 0.0;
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

    fn ctx(constraint: Constraint) -> ControllerContext {
        ControllerContext {
            plant: PlantParams::paper(),
            constraint,
            sample_period: 1e-3,
        }
    }

    /// α along a smooth path q1(t) with q2 = q̇1, by the controller's dual evaluation.
    fn alpha_on_path(
        c: &Proposed,
        q1: &dyn Fn(Real) -> [Real; 2],
        q1_dot: &dyn Fn(Real) -> [Real; 2],
        t: Real,
    ) -> (Vec2, Vec2, Real) {
        let r = Reference::default().sample(t);
        let (a, b) = (q1(t), q1_dot(t));
        let z1 = [
            Dual::new(a[0] - r.qd[0], b[0] - r.qd_dot[0]),
            Dual::new(a[1] - r.qd[1], b[1] - r.qd_dot[1]),
        ];
        let cc = Dual::new(c.constraint.c(t), c.constraint.c_dot(t));
        let v = c.virtual_control(z1, cc, seed(r.qd_dot, r.qd_ddot));
        let s = (a[0] - r.qd[0]).powi(2) + (a[1] - r.qd[1]).powi(2);
        let (alpha, alpha_dot) = split(v.alpha);
        (alpha, alpha_dot, s)
    }

    fn check_alpha_dot(constrained: bool, amp: Real, constraint: Constraint, want_above_v1: bool) {
        let c = Proposed::new(&ProposedParams::default(), &ctx(constraint), constrained).unwrap();
        let q1 = move |t: Real| [amp * libm::sin(1.3 * t + 0.2), amp * libm::cos(0.7 * t)];
        let q1_dot = move |t: Real| {
            [
                amp * 1.3 * libm::cos(1.3 * t + 0.2),
                -amp * 0.7 * libm::sin(0.7 * t),
            ]
        };
        let h = 1e-5;
        let mut checked = 0;
        for k in 0..40 {
            let t = 0.05 + k as Real * 0.123;
            let (_, ad, s) = alpha_on_path(&c, &q1, &q1_dot, t);
            let (ap, _, sp) = alpha_on_path(&c, &q1, &q1_dot, t + h);
            let (am, _, sm) = alpha_on_path(&c, &q1, &q1_dot, t - h);
            let v1 = c.p.v1;
            // the central difference is only meaningful away from the switch of Remark 3
            if (s >= v1) != want_above_v1 || (sp >= v1) != (sm >= v1) {
                continue;
            }
            let fd = (ap - am) / (2.0 * h);
            let rel = (fd - ad).norm() / ad.norm().max(1e-3);
            assert!(rel < 1e-6, "t={t}: dual {ad:?} vs fd {fd:?} (rel {rel})");
            checked += 1;
        }
        assert!(
            checked >= 10,
            "only {checked} points on the requested side of v1"
        );
    }

    /// [`check_alpha_dot`] for the constrained and the unconstrained law, in the funnel
    /// [`Constraint`] `{ k, rho, h }` given as `[k, rho, h]`.
    fn check_alpha_dot_of_both_laws(amp: Real, [k, rho, h]: [Real; 3], want_above_v1: bool) {
        for constrained in [true, false] {
            check_alpha_dot(constrained, amp, Constraint { k, rho, h }, want_above_v1);
        }
    }

    #[test]
    fn alpha_dot_matches_finite_difference_below_v1() {
        // ‖z1‖ < 0.05 so z1ᵀz1 < v1 = 0.05; funnel wide enough to stay feasible.
        check_alpha_dot_of_both_laws(0.04, [0.3, 0.8, 0.4], false);
    }

    #[test]
    fn alpha_dot_matches_finite_difference_above_v1() {
        // reference amplitude ~0.26 plus path amplitude 0.5: z1ᵀz1 > 0.05 most of the time
        check_alpha_dot_of_both_laws(0.5, [0.5, 0.8, 1.2], true);
    }

    #[test]
    fn rho_c_below_the_funnel_decay_is_rejected_naming_both() {
        let p = ProposedParams {
            rho_c: 0.5,
            ..Default::default()
        };
        let e = Proposed::new(
            &p,
            &ctx(Constraint {
                k: 0.5,
                rho: 1.0,
                h: 0.02,
            }),
            true,
        )
        .unwrap_err();
        let msg = std::format!("{e}");
        assert!(
            msg.contains("rho_c") && msg.contains("constraint.rho"),
            "{msg}"
        );
        // the unconstrained law does not use c(t)
        assert!(
            Proposed::new(
                &p,
                &ctx(Constraint {
                    k: 0.5,
                    rho: 1.0,
                    h: 0.02
                }),
                false
            )
            .is_ok()
        );
    }

    #[test]
    fn bad_gains_are_rejected_with_the_field() {
        type Mutation = fn(&mut ProposedParams);
        let cases: [(&str, Mutation); 6] = [
            ("k11", |p| p.k11 = 0.0),
            ("k22", |p| p.k22 = Real::NAN),
            ("v1", |p| p.v1 = -1.0),
            ("tanh_width", |p| p.tanh_width = 0.0),
            ("nodes", |p| p.nodes = 0),
            ("sigma_theta", |p| p.sigma_theta = -0.1),
        ];
        for (field, f) in cases {
            let mut p = ProposedParams::default();
            f(&mut p);
            let e = Proposed::new(&p, &ctx(Constraint::default()), true).unwrap_err();
            assert_eq!(e.field(), field, "{e}");
        }
        let e = Proposed::new(
            &ProposedParams::default(),
            &ctx(Constraint {
                k: 0.0,
                rho: 0.0,
                h: -0.1,
            }),
            true,
        )
        .unwrap_err();
        assert_eq!(e.field(), "h");
    }

    #[test]
    fn violation_is_counted_and_output_stays_finite() {
        let mut c = Proposed::new(
            &ProposedParams::default(),
            &ctx(Constraint::default()),
            true,
        )
        .unwrap();
        let r = Reference::default().sample(0.0);
        // ‖z1‖ = 0.05 > c = 0.02
        let y = State::from_array([0.05, 0.0, 0.0, 0.0]);
        let u = c.step(0.0, &y, &r);
        assert!(u.iter().all(|v| v.is_finite()));
        assert_eq!(c.diagnostics().violations, 1);
        assert!(c.diagnostics().barrier_gap < 0.0);
        c.reset();
        assert_eq!(c.diagnostics().violations, 0);
        assert_eq!(c.delta_hat(), 0.0);
    }

    #[test]
    fn fixed_time_bound_from_the_gains() {
        let p = ProposedParams::default();
        // μ1 = min(2, 8) = 2, μ2 = min(2, 5) = 2: 2/2 + 4/(0.5·2) = 5
        assert!((p.fixed_time_bound(0.5) - 5.0).abs() < 1e-12);
    }
}
