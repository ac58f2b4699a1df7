//! A deliberately plain reference implementation of the plant (SPEC §1, Eq. 1–7), the RK4
//! step of the loop (SPEC §6), the proposed controller (SPEC §4, Eq. 24–39), the adaptive NN
//! finite-time baseline (SPEC §5), PD (Eq. 62) and open loop, written from SPEC.md and the
//! paper, not from helictl-core's code.
//!
//! Everything is nalgebra vectors and matrices in the form the equations are printed in: G and
//! H with their divisions, one `exp` per RBF node, `Θ̂ Θ̂ᵀ Θ̂` as a matrix product, α̇ by finite
//! differences of α along the measured trajectory. No fast paths, no dual numbers, no
//! vectorized kernels: where this module and the optimized code disagree beyond rounding and
//! the finite difference's error, one of them does not implement SPEC.
//!
//! Only parameter *values* are read from helictl's types (gains, plant parameters,
//! constraint), so that the reference is configured exactly like the code under test.

#![allow(dead_code)] // each test binary uses a different part

use helictl_control::uncertainty::Disturbance;
use helictl_core::constraint::Constraint;
use helictl_core::controller::{
    ControllerContext, ControllerParams, FiniteTimeParams, PdParams, ProposedParams,
};
use helictl_core::plant::{PlantParams, PlantScale};
use helictl_core::rbf::{CenterLayout, CenterSpec};
use helictl_core::reference::RefSample;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// A 2-vector.
pub type V2 = Vector2<f64>;
/// Number of RBF nodes the reference supports: the paper's N = 64 (every preset uses it).
pub const NODES: usize = 64;
/// Θ̂, N×2.
pub type Theta = SMatrix<f64, NODES, 2>;
/// The NN input Z of Eq. 32.
pub type Z8 = SVector<f64, 8>;

/// Step of the finite difference for α̇ (s). The path of α is sampled at t ± h: the central
/// difference has truncation error h²/6·|α⃛| and rounding error about 2⁻⁵²·|α|/h; with
/// |α| ≲ 10 rad/s along the paper's runs the rounding part is ≲ 2e-9 and the truncation part
/// far below it for the smooth stretches (see the tolerances where this is compared).
pub const FD_STEP: f64 = 1e-6;

/// Relative floor of the barrier gap: SPEC §4 asks for "a small positive floor" without a
/// value; helictl documents `g ≥ 1e-6·c²`, which is a choice and not an equation, so the
/// reference takes that number over.
pub const G_FLOOR: f64 = 1e-6;

// ---------------------------------------------------------------------------------------
// Plant (SPEC §1)

/// Plant parameters (SPEC §1 table), as plain numbers.
#[derive(Debug, Clone, Copy)]
pub struct Plant {
    pub j_f: f64,
    pub j_d: f64,
    pub l: f64,
    pub m: f64,
    pub d_f: f64,
    pub d_d: f64,
    pub k_pp: f64,
    pub k_py: f64,
    pub k_yp: f64,
    pub k_yy: f64,
    pub g: f64,
}

impl Plant {
    pub fn new(p: &PlantParams) -> Self {
        Plant {
            j_f: p.j_f,
            j_d: p.j_d,
            l: p.l,
            m: p.m,
            d_f: p.d_f,
            d_d: p.d_d,
            k_pp: p.k_pp,
            k_py: p.k_py,
            k_yp: p.k_yp,
            k_yy: p.k_yy,
            g: p.g,
        }
    }

    /// The true plant's parameters: each nominal value times its factor (SPEC §1
    /// "Uncertainty"); g is not scaled.
    pub fn scaled(&self, s: &PlantScale) -> Self {
        Plant {
            j_f: self.j_f * s.j_f,
            j_d: self.j_d * s.j_d,
            l: self.l * s.l,
            m: self.m * s.m,
            d_f: self.d_f * s.d_f,
            d_d: self.d_d * s.d_d,
            k_pp: self.k_pp * s.k_pp,
            k_py: self.k_py * s.k_py,
            k_yp: self.k_yp * s.k_yp,
            k_yy: self.k_yy * s.k_yy,
            g: self.g,
        }
    }

    /// G(q) of SPEC §1 (Eq. 6 with cos θ), with its divisions as printed.
    pub fn g_vec(&self, x: &[f64; 4]) -> V2 {
        let (th, thd, psd) = (x[0], x[2], x[3]);
        let ml2 = self.m * self.l * self.l;
        let g1 = (-self.m * self.g * self.l * th.cos()
            - self.d_f * thd
            - ml2 * psd * psd * th.sin() * th.cos())
            / (self.j_f + ml2);
        let g2 = (-self.d_d * psd + 2.0 * ml2 * psd * thd * th.sin() * th.cos())
            / (self.j_d + ml2 * th.cos() * th.cos());
        V2::new(g1, g2)
    }

    /// H(θ) of SPEC §1 (Eq. 7).
    pub fn h_mat(&self, theta: f64) -> Matrix2<f64> {
        let ml2 = self.m * self.l * self.l;
        let jp = self.j_f + ml2;
        let jy = self.j_d + ml2 * theta.cos() * theta.cos();
        Matrix2::new(
            self.k_pp / jp,
            self.k_py / jp,
            self.k_yp / jy,
            self.k_yy / jy,
        )
    }

    /// q̇2 = G + H u.
    pub fn accel(&self, x: &[f64; 4], u: &V2) -> V2 {
        self.g_vec(x) + self.h_mat(x[0]) * u
    }

    /// The thrust matrix K of Eq. 1–2 (torque per volt).
    pub fn thrust(&self) -> Matrix2<f64> {
        Matrix2::new(self.k_pp, self.k_py, self.k_yp, self.k_yy)
    }
}

/// The simulated plant: scaled parameters plus the disturbance acceleration on q̇2.
#[derive(Debug, Clone)]
pub struct TruePlant {
    pub plant: Plant,
    pub disturbance: Disturbance,
}

impl TruePlant {
    pub fn new(nominal: &PlantParams, scale: &PlantScale, d: &Disturbance) -> Self {
        TruePlant {
            plant: Plant::new(nominal).scaled(scale),
            disturbance: d.clone(),
        }
    }

    /// d(t) (rad/s²) for the kinds the presets use.
    pub fn d(&self, t: f64) -> V2 {
        match &self.disturbance {
            Disturbance::None => V2::zeros(),
            Disturbance::Constant { value } => V2::new(value[0], value[1]),
            Disturbance::Sine {
                amplitude,
                omega,
                phase,
            } => V2::new(
                amplitude[0] * (omega * t + phase[0]).sin(),
                amplitude[1] * (omega * t + phase[1]).sin(),
            ),
            other => panic!("the reference does not model the disturbance {other:?}"),
        }
    }

    /// ẋ = [q2, G + H v + d(t)].
    pub fn derivative(&self, t: f64, x: &[f64; 4], v: &V2) -> [f64; 4] {
        let a = self.plant.accel(x, v) + self.d(t);
        [x[2], x[3], a[0], a[1]]
    }
}

/// Classic RK4 (SPEC §6 step 4) over [t0, t1] in `substeps` equal steps.
pub fn rk4(
    f: impl Fn(f64, &[f64; 4]) -> [f64; 4],
    t0: f64,
    t1: f64,
    substeps: u32,
    x: [f64; 4],
) -> [f64; 4] {
    let n = substeps.max(1);
    let h = (t1 - t0) / n as f64;
    let add = |a: &[f64; 4], k: &[f64; 4], s: f64| [0, 1, 2, 3].map(|i| a[i] + s * k[i]);
    let mut x = x;
    for i in 0..n {
        let t = t0 + i as f64 * h;
        let k1 = f(t, &x);
        let k2 = f(t + h / 2.0, &add(&x, &k1, h / 2.0));
        let k3 = f(t + h / 2.0, &add(&x, &k2, h / 2.0));
        let k4 = f(t + h, &add(&x, &k3, h));
        x = [0, 1, 2, 3].map(|j| x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]));
    }
    x
}

// ---------------------------------------------------------------------------------------
// Shared pieces of the NN controllers

/// c(t) = k e^(−ρt) + h (Eq. 28).
pub fn c_of(c: &Constraint, t: f64) -> f64 {
    c.k * (-c.rho * t).exp() + c.h
}

/// ċ(t) = −ρ k e^(−ρt).
pub fn c_dot_of(c: &Constraint, t: f64) -> f64 {
    -c.rho * c.k * (-c.rho * t).exp()
}

/// RBF centres of SPEC §4: `c_j = (−1 + 2(j−1)/(N−1))·1₈` for the diagonal layout, or the
/// explicit list.
pub fn centers(spec: &CenterSpec, nodes: usize) -> Vec<Z8> {
    assert_eq!(nodes, NODES, "the reference is written for N = {NODES}");
    match spec {
        CenterSpec::Layout(CenterLayout::Diagonal) => (1..=nodes)
            .map(|j| Z8::repeat(-1.0 + 2.0 * (j - 1) as f64 / (nodes - 1) as f64))
            .collect(),
        CenterSpec::Explicit(list) => list.iter().map(|c| Z8::from_row_slice(c)).collect(),
        CenterSpec::Layout(CenterLayout::Grid) => panic!("grid centres are not in the reference"),
    }
}

/// Φ(Z) of Eq. 15: one exponential per node.
pub fn basis(centers: &[Z8], width_sq: f64, z: &Z8) -> SVector<f64, NODES> {
    SVector::from_fn(|j, _| (-(z - centers[j]).norm_squared() / width_sq).exp())
}

/// Z = [q1, q2, q̇_d, q̈_d] (Eq. 32).
pub fn nn_input(y: &[f64; 4], r: &RefSample) -> Z8 {
    Z8::from_row_slice(&[
        y[0],
        y[1],
        y[2],
        y[3],
        r.qd_dot[0],
        r.qd_dot[1],
        r.qd_ddot[0],
        r.qd_ddot[1],
    ])
}

fn v2(v: &helictl_core::Vec2) -> V2 {
    V2::new(v[0], v[1])
}

/// The rates q2 of the state `y` = (q1, q2), its tracking error z1 = q1 − q_d and that
/// error's rate ż1 = q2 − q̇_d.
fn errors(y: &[f64; 4], r: &RefSample) -> (V2, V2, V2) {
    let q1 = V2::new(y[0], y[1]);
    let q2 = V2::new(y[2], y[3]);
    (q2, q1 - v2(&r.qd), q2 - v2(&r.qd_dot))
}

/// A derivative by finite differences with a bound on its error.
#[derive(Debug, Clone, Copy)]
pub struct Fd {
    /// The difference quotient with step h.
    pub value: V2,
    /// Bound on |value − exact| per component: |D(h) − D(2h)| (for a function with three
    /// continuous derivatives on the stencil D(h) − D(2h) = −3·(error of D(h)) to leading order;
    /// where the function is only C¹, as z1·‖z1‖ at z1 = 0, the two errors are O(h) and the
    /// difference equals the error of D(h)), plus the rounding of the quotient,
    /// 8·2⁻⁵²·max|f|/h.
    pub err: f64,
}

/// The time derivative of `f` at τ = 0 by finite differences. `f(τ)` returns the value, the
/// smooth piece of a piecewise definition the point lies on (Remark 3's `max`, the barrier
/// floor, sig's linear core), and the magnitude of the largest summand of the value (what its
/// rounding error is relative to). Central differences when t ± 2h lie on the piece of t;
/// otherwise second-order one-sided differences on the side that stays on it (the optimized
/// code differentiates the piece of t). `None` when neither side does (never seen on the
/// presets).
pub fn derivative_on_piece<B: PartialEq>(f: impl Fn(f64) -> (V2, B, f64), h: f64) -> Option<Fd> {
    let b0 = f(0.0).1;
    let on = |taus: &[f64]| taus.iter().all(|&t| f(t).1 == b0);
    let v = |t: f64| f(t).0;
    let central = |h: f64| (v(h) - v(-h)) / (2.0 * h);
    let forward = |h: f64| (-3.0 * v(0.0) + 4.0 * v(h) - v(2.0 * h)) / (2.0 * h);
    let backward = |h: f64| (3.0 * v(0.0) - 4.0 * v(-h) + v(-2.0 * h)) / (2.0 * h);
    let (d1, d2, span) = if on(&[-2.0 * h, -h, h, 2.0 * h]) {
        (central(h), central(2.0 * h), [-2.0 * h, 2.0 * h])
    } else if on(&[h, 2.0 * h, 4.0 * h]) {
        (forward(h), forward(2.0 * h), [0.0, 4.0 * h])
    } else if on(&[-h, -2.0 * h, -4.0 * h]) {
        (backward(h), backward(2.0 * h), [-4.0 * h, 0.0])
    } else {
        return None;
    };
    let size = [span[0], 0.0, span[1]]
        .iter()
        .map(|&t| f(t).2)
        .fold(0.0, f64::max);
    Some(Fd {
        value: d1,
        err: (d1 - d2).abs().max() + 8.0 * f64::EPSILON * size / h,
    })
}

/// The largest component magnitude of the summands `vs`, summed: a bound on what the
/// rounding of their sum is relative to.
fn magnitude(vs: &[V2]) -> f64 {
    vs.iter().map(|v| v.abs().max()).sum()
}

/// What one reference step computed.
#[derive(Debug, Clone)]
pub struct RefStep {
    /// u_cmd (V).
    pub u: V2,
    pub alpha: V2,
    /// Each summand of α (Eq. 30 or SPEC §5's α), by name.
    pub alpha_terms: Vec<(&'static str, V2)>,
    /// α̇ by finite differences with its error bound (`None`: no piece-consistent stencil).
    pub alpha_dot: Option<Fd>,
    pub z2: V2,
    /// Each term of the bracket of Eq. 37 (or of the baseline's law) as its contribution
    /// H⁻¹·term to u, by name.
    pub terms: Vec<(&'static str, V2)>,
    /// ‖z1‖ ≥ c: the barrier's gap was floored.
    pub violated: bool,
    /// c²/g ≥ 1: the factor by which the cancellation in g = c² − z1ᵀz1 magnifies rounding
    /// errors in the barrier term and in α (1 without a barrier or with the gap floored).
    pub cancellation: f64,
    /// ‖H⁻¹‖∞ (max row sum): how much an error in α̇ moves u (0 where α̇ is not used).
    pub h_inv_norm: f64,
}

impl RefStep {
    /// The step of a law without a backstepping stage (PD, open loop): `u` its one term, no
    /// α (whose derivative is exactly zero), no barrier.
    pub fn direct(u: V2) -> RefStep {
        RefStep {
            u,
            alpha: V2::zeros(),
            alpha_terms: vec![],
            alpha_dot: Some(Fd {
                value: V2::zeros(),
                err: 0.0,
            }),
            z2: V2::zeros(),
            terms: vec![("u", u)],
            violated: false,
            cancellation: 1.0,
            h_inv_norm: 0.0,
        }
    }
}

/// ‖m‖∞, the largest row sum of |m_ij|.
pub fn inf_norm(m: &Matrix2<f64>) -> f64 {
    (m[(0, 0)].abs() + m[(0, 1)].abs()).max(m[(1, 0)].abs() + m[(1, 1)].abs())
}

// ---------------------------------------------------------------------------------------
// Proposed controller (SPEC §4)

/// The proposed controller (constrained, Eq. 30/37, or the unconstrained variant of
/// Sec. V-B), with its adaptive states Θ̂ and δ̂.
#[derive(Debug, Clone)]
pub struct Proposed {
    pub p: ProposedParams,
    pub plant: Plant,
    pub constraint: Constraint,
    pub ts: f64,
    pub constrained: bool,
    pub centers: Vec<Z8>,
    pub theta: Theta,
    pub delta: f64,
}

/// Which smooth piece α is on: z1ᵀz1 ≥ v1 (Remark 3) and whether the barrier gap is floored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaPiece {
    above_v1: bool,
    floored: bool,
}

impl Proposed {
    pub fn new(p: &ProposedParams, ctx: &ControllerContext, constrained: bool) -> Self {
        Proposed {
            p: p.clone(),
            plant: Plant::new(&ctx.plant),
            constraint: ctx.constraint,
            ts: ctx.sample_period,
            constrained,
            centers: centers(&p.centers, p.nodes),
            theta: Theta::zeros(),
            delta: 0.0,
        }
    }

    /// The barrier gap g = c² − z1ᵀz1 with the floor, and whether it was floored.
    fn gap(&self, z1: &V2, c: f64) -> (f64, bool) {
        let g = c * c - z1.dot(z1);
        let floor = G_FLOOR * c * c;
        if g <= floor {
            (floor, true)
        } else {
            (g, false)
        }
    }

    /// α of Eq. 30 with Remark 3's floor (or its Sec. V-B form) and the piece it is on.
    pub fn alpha(&self, z1: &V2, c: f64, qd_dot: &V2) -> (V2, AlphaPiece, f64) {
        let (terms, piece) = self.alpha_terms(z1, c, qd_dot);
        let values = terms.map(|(_, v)| v);
        (values.iter().sum(), piece, magnitude(&values))
    }

    /// The summands of α (Eq. 30, or its Sec. V-B form) by name, and α's piece.
    pub fn alpha_terms(
        &self,
        z1: &V2,
        c: f64,
        qd_dot: &V2,
    ) -> ([(&'static str, V2); 4], AlphaPiece) {
        let p = &self.p;
        let s = z1.dot(z1);
        let n1 = s.max(p.v1);
        let above_v1 = s >= p.v1;
        if self.constrained {
            let (g, floored) = self.gap(z1, c);
            let v1 = 0.5 * (c * c / g).ln();
            (
                [
                    ("-k11 term", -p.k11 * z1 * g / n1 * v1.sqrt()),
                    ("-k12 term", -p.k12 * z1 * g / n1 * v1.powi(2)),
                    ("qd_dot", *qd_dot),
                    ("-(1/2 + rho_c) z1", -(0.5 + p.rho_c) * z1),
                ],
                AlphaPiece { above_v1, floored },
            )
        } else {
            let v1 = 0.5 * s;
            (
                [
                    ("-k11 term", -p.k11 * z1 / n1 * v1.sqrt()),
                    ("-k12 term", -p.k12 * z1 / n1 * v1.powi(2)),
                    ("qd_dot", *qd_dot),
                    ("-z1/2", -0.5 * z1),
                ],
                AlphaPiece {
                    above_v1,
                    floored: false,
                },
            )
        }
    }

    /// α̇ along the measured trajectory: z1 moves with ż1 = q2 − q̇_d, c with c(t), q̇_d with
    /// q̈_d (SPEC §4), differentiated by finite differences.
    pub fn alpha_dot(&self, t: f64, z1: &V2, z1_dot: &V2, r: &RefSample) -> Option<Fd> {
        let at = |tau: f64| {
            self.alpha(
                &(z1 + tau * z1_dot),
                c_of(&self.constraint, t + tau),
                &(v2(&r.qd_dot) + tau * v2(&r.qd_ddot)),
            )
        };
        derivative_on_piece(at, FD_STEP)
    }

    /// One control step at t: u of Eq. 37 from the current Θ̂, δ̂, then one explicit step of
    /// Eq. 38 and 39 (the controller is digital, SPEC §4). A missing α̇ (no stencil on α's
    /// piece) is taken as 0 and reported as `None`.
    pub fn step(&mut self, t: f64, y: &[f64; 4], r: &RefSample) -> RefStep {
        let p = self.p.clone();
        let (q2, z1, z1_dot) = errors(y, r);
        let c = c_of(&self.constraint, t);
        let (alpha_terms, _) = self.alpha_terms(&z1, c, &v2(&r.qd_dot));
        let alpha: V2 = alpha_terms.iter().map(|(_, v)| v).sum();
        let alpha_dot = self.alpha_dot(t, &z1, &z1_dot, r);
        let z2 = q2 - alpha;

        let phi = basis(&self.centers, p.width_sq, &nn_input(y, r));
        let nn: V2 = self.theta.transpose() * phi;
        let s2 = z2.dot(&z2);
        let n2 = s2.max(p.v2);
        let tanh = z2.map(|v| (v / p.tanh_width).tanh());
        let (g_gap, violated) = if self.constrained {
            self.gap(&z1, c)
        } else {
            (1.0, false)
        };

        let h_inv = self.plant.h_mat(y[0]).try_inverse().expect("H invertible");
        let bracket_terms: [(&'static str, V2); 8] = [
            ("-G", -self.plant.g_vec(y)),
            ("-z2/(2g)", -0.5 * z2 / g_gap),
            ("-Theta^T Phi", -nn),
            ("alpha_dot", alpha_dot.map_or_else(V2::zeros, |d| d.value)),
            ("-tanh(z2/rho) delta", -tanh * self.delta),
            ("-z2/2", -0.5 * z2),
            ("-k21 term", -p.k21 * z2 / n2 * (0.5 * s2).sqrt()),
            ("-k22 term", -p.k22 * 0.25 * s2 * z2),
        ];
        let bracket: V2 = bracket_terms.iter().map(|(_, v)| v).sum();
        let u = h_inv * bracket;

        // Eq. 38: Θ̂̇ = Γ(Φ z2ᵀ − Θ̂Θ̂ᵀΘ̂ − σ_Θ Θ̂), Γ = γ I; Eq. 39 for δ̂.
        let theta_dot = p.gamma_theta
            * (phi * z2.transpose()
                - self.theta * self.theta.transpose() * self.theta
                - p.sigma_theta * self.theta);
        let delta_dot =
            p.phi_delta * (z2.dot(&tanh) - self.delta.powi(3) - p.sigma_delta * self.delta);
        self.theta += self.ts * theta_dot;
        self.delta += self.ts * delta_dot;

        RefStep {
            u,
            alpha,
            alpha_terms: alpha_terms.to_vec(),
            alpha_dot,
            z2,
            terms: bracket_terms.iter().map(|(n, v)| (*n, h_inv * v)).collect(),
            violated,
            // a floored gap is a constant, not a difference
            cancellation: if self.constrained && !violated {
                c * c / g_gap
            } else {
                1.0
            },
            h_inv_norm: inf_norm(&h_inv),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Finite-time baseline (SPEC §5)

/// sig^a(x) = |x|^a sign(x), linear `x v^(a−1)` for |x| < v.
pub fn sig(x: f64, a: f64, v: f64) -> f64 {
    if x.abs() < v {
        x * v.powf(a - 1.0)
    } else {
        x.abs().powf(a) * x.signum()
    }
}

/// The adaptive NN finite-time controller of SPEC §5.
#[derive(Debug, Clone)]
pub struct FiniteTime {
    pub p: FiniteTimeParams,
    pub plant: Plant,
    pub ts: f64,
    pub centers: Vec<Z8>,
    pub theta: Theta,
}

impl FiniteTime {
    pub fn new(p: &FiniteTimeParams, ctx: &ControllerContext) -> Self {
        FiniteTime {
            p: p.clone(),
            plant: Plant::new(&ctx.plant),
            ts: ctx.sample_period,
            centers: centers(&p.centers, p.nodes),
            theta: Theta::zeros(),
        }
    }

    /// α = q̇_d − ½ z1 − k1 sig^(2γ−1)(z1).
    pub fn alpha(&self, z1: &V2, qd_dot: &V2) -> V2 {
        self.alpha_terms(z1, qd_dot).iter().sum()
    }

    fn alpha_terms(&self, z1: &V2, qd_dot: &V2) -> [V2; 3] {
        self.named_alpha_terms(z1, qd_dot).map(|(_, v)| v)
    }

    /// The summands of α by name.
    pub fn named_alpha_terms(&self, z1: &V2, qd_dot: &V2) -> [(&'static str, V2); 3] {
        let a = 2.0 * self.p.gamma - 1.0;
        [
            ("qd_dot", *qd_dot),
            ("-z1/2", -0.5 * z1),
            (
                "-k1 sig(z1)",
                -self.p.k1 * z1.map(|v| sig(v, a, self.p.sig_linear)),
            ),
        ]
    }

    pub fn step(&mut self, _t: f64, y: &[f64; 4], r: &RefSample) -> RefStep {
        let p = self.p.clone();
        let (q2, z1, z1_dot) = errors(y, r);
        let qd_dot = v2(&r.qd_dot);
        let qd_ddot = v2(&r.qd_ddot);
        let alpha = self.alpha(&z1, &qd_dot);
        let v = p.sig_linear;
        let alpha_dot = derivative_on_piece(
            |tau| {
                let z = z1 + tau * z1_dot;
                let terms = self.alpha_terms(&z, &(qd_dot + tau * qd_ddot));
                (
                    terms.iter().sum(),
                    z.map(|x| x.abs() < v),
                    magnitude(&terms),
                )
            },
            FD_STEP,
        );
        let z2 = q2 - alpha;
        let a = 2.0 * p.gamma - 1.0;
        let phi = basis(&self.centers, p.width_sq, &nn_input(y, r));
        let nn: V2 = self.theta.transpose() * phi;
        let h_inv = self.plant.h_mat(y[0]).try_inverse().expect("H invertible");
        let bracket_terms: [(&'static str, V2); 6] = [
            ("-G", -self.plant.g_vec(y)),
            ("-z1", -z1),
            ("-Theta^T Phi", -nn),
            ("alpha_dot", alpha_dot.map_or_else(V2::zeros, |d| d.value)),
            ("-z2/2", -0.5 * z2),
            ("-k2 sig(z2)", -p.k2 * z2.map(|x| sig(x, a, v))),
        ];
        let bracket: V2 = bracket_terms.iter().map(|(_, v)| v).sum();
        let u = h_inv * bracket;
        // Θ̂̇ = Γ(Φ z2ᵀ − σ_Θ Θ̂)
        self.theta += self.ts * p.gamma_theta * (phi * z2.transpose() - p.sigma_theta * self.theta);
        RefStep {
            u,
            alpha,
            alpha_terms: self.named_alpha_terms(&z1, &qd_dot).to_vec(),
            alpha_dot,
            z2,
            terms: bracket_terms.iter().map(|(n, v)| (*n, h_inv * v)).collect(),
            violated: false,
            cancellation: 1.0,
            h_inv_norm: inf_norm(&h_inv),
        }
    }
}

// ---------------------------------------------------------------------------------------
// PD (Eq. 62) and open loop

/// u = −K_p z1 − K_d ż1 (Eq. 62), plus K⁻¹[m g l cos θ, 0] for `pd-gravity` (SPEC §5: the
/// nominal hover feed-forward, the voltages whose thrust balances gravity's torque).
pub fn pd(p: &PdParams, plant: &Plant, gravity: bool, y: &[f64; 4], r: &RefSample) -> V2 {
    let z1 = V2::new(y[0] - r.qd[0], y[1] - r.qd[1]);
    let z1_dot = V2::new(y[2] - r.qd_dot[0], y[3] - r.qd_dot[1]);
    let kp = Matrix2::from_diagonal(&V2::new(p.kp[0], p.kp[1]));
    let kd = Matrix2::from_diagonal(&V2::new(p.kd[0], p.kd[1]));
    let mut u = -kp * z1 - kd * z1_dot;
    if gravity {
        let tau = V2::new(plant.m * plant.g * plant.l * y[0].cos(), 0.0);
        u += plant.thrust().try_inverse().expect("K invertible") * tau;
    }
    u
}

/// Any controller of a scenario, in reference form.
#[derive(Debug, Clone)]
pub enum RefController {
    Proposed(Proposed),
    FiniteTime(FiniteTime),
    Pd {
        p: PdParams,
        plant: Plant,
        gravity: bool,
    },
    OpenLoop(helictl_core::controller::OpenLoopParams),
}

impl RefController {
    pub fn new(params: &ControllerParams, ctx: &ControllerContext) -> Self {
        match params {
            ControllerParams::Proposed(p) => RefController::Proposed(Proposed::new(p, ctx, true)),
            ControllerParams::ProposedUnconstrained(p) => {
                RefController::Proposed(Proposed::new(p, ctx, false))
            }
            ControllerParams::FiniteTime(p) => RefController::FiniteTime(FiniteTime::new(p, ctx)),
            ControllerParams::Pd(p) => RefController::Pd {
                p: *p,
                plant: Plant::new(&ctx.plant),
                gravity: false,
            },
            ControllerParams::PdGravity(p) => RefController::Pd {
                p: *p,
                plant: Plant::new(&ctx.plant),
                gravity: true,
            },
            ControllerParams::OpenLoop(p) => RefController::OpenLoop(p.clone()),
        }
    }

    pub fn step(&mut self, t: f64, y: &[f64; 4], r: &RefSample) -> RefStep {
        match self {
            RefController::Proposed(c) => c.step(t, y, r),
            RefController::FiniteTime(c) => c.step(t, y, r),
            RefController::Pd { p, plant, gravity } => {
                let u = pd(p, plant, *gravity, y, r);
                RefStep::direct(u)
            }
            RefController::OpenLoop(p) => {
                // `voltage` until the first step time, then each step's voltages from its time.
                let mut u = V2::new(p.voltage[0], p.voltage[1]);
                for s in p.steps.iter().filter(|s| s[0] <= t) {
                    u = V2::new(s[1], s[2]);
                }
                RefStep::direct(u)
            }
        }
    }

    /// ‖Θ̂‖ (Frobenius) and δ̂, 0 where the controller has none.
    pub fn adaptive_state(&self) -> (f64, f64) {
        match self {
            RefController::Proposed(c) => (c.theta.norm(), c.delta),
            RefController::FiniteTime(c) => (c.theta.norm(), 0.0),
            _ => (0.0, 0.0),
        }
    }
}
