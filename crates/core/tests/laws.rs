//! The laws a researcher changes, each pinned by numbers computed by hand from the paper:
//! PD (Eq. 62) and its gravity variant, the open-loop schedule, the model's G and H against
//! its acceleration (Eq. 4–7), and one explicit step of the adaptive laws (Eq. 38–39 and
//! SPEC §5's).

use helictl_core::constraint::Constraint;
use helictl_core::controller::{
    Controller, ControllerContext, FiniteTime, FiniteTimeParams, OpenLoop, OpenLoopParams, Pd,
    PdParams, Proposed, ProposedParams,
};
use helictl_core::plant::{PlantParams, PlantScale, State};
use helictl_core::rbf::CenterSpec;
use helictl_core::reference::RefSample;
use helictl_core::{Mat2, Real, Vec2};
use proptest::prelude::*;

fn ctx(ts: Real) -> ControllerContext {
    ControllerContext {
        plant: PlantParams::paper(),
        constraint: Constraint::default(),
        sample_period: ts,
    }
}

fn sample(qd: [Real; 2], qd_dot: [Real; 2]) -> RefSample {
    RefSample {
        qd: Vec2::new(qd[0], qd[1]),
        qd_dot: Vec2::new(qd_dot[0], qd_dot[1]),
        qd_ddot: Vec2::zeros(),
        qd_dddot: Vec2::zeros(),
    }
}

fn close(a: Real, b: Real, tol: Real) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

// ---------------------------------------------------------------------------------------
// PD, Eq. 62

#[test]
fn pd_is_eq62_with_the_papers_gains() {
    let mut pd = Pd::new(&PdParams::default(), &ctx(1e-3), false).unwrap();
    // z1 = [0.2, −0.25], ż1 = q2 − q̇_d = [0.3, −0.9]
    let y = State::from_array([0.3, -0.2, 0.5, -1.2]);
    let r = sample([0.1, 0.05], [0.2, -0.3]);
    let u = pd.step(0.0, &y, &r);
    // −36·0.2 − 40·0.3 = −19.2;  −36·(−0.25) − 40·(−0.9) = 45
    assert!(
        close(u[0], -19.2, 1e-14) && close(u[1], 45.0, 1e-14),
        "{u:?}"
    );
    let d = pd.diagnostics();
    // V1 = ½‖z1‖² = ½(0.04 + 0.0625); the gap c − ‖z1‖ with c = 0.02
    assert!(close(d.v1, 0.05125, 1e-14), "{}", d.v1);
    assert!(close(d.barrier_gap, 0.02 - 0.1025_f64.sqrt(), 1e-14));
    assert_eq!((d.theta_hat_norm, d.delta_hat, d.violations), (0.0, 0.0, 0));
}

#[test]
fn pd_gains_act_per_axis() {
    // K_p = diag(1, 2), K_d = diag(3, 4): each gain reaches only its own axis
    let p = PdParams {
        kp: [1.0, 2.0],
        kd: [3.0, 4.0],
    };
    let mut pd = Pd::new(&p, &ctx(1e-3), false).unwrap();
    let r = sample([0.0, 0.0], [0.0, 0.0]);
    for (x, want) in [
        ([1.0, 0.0, 0.0, 0.0], [-1.0, 0.0]),
        ([0.0, 1.0, 0.0, 0.0], [0.0, -2.0]),
        ([0.0, 0.0, 1.0, 0.0], [-3.0, 0.0]),
        ([0.0, 0.0, 0.0, 1.0], [0.0, -4.0]),
    ] {
        let u = pd.step(0.0, &State::from_array(x), &r);
        assert_eq!([u[0], u[1]], want, "x = {x:?}");
    }
}

#[test]
fn pd_gravity_adds_the_voltages_that_hold_the_pitch() {
    let plant = PlantParams::paper();
    let mut plain = Pd::new(&PdParams::default(), &ctx(1e-3), false).unwrap();
    let mut grav = Pd::new(&PdParams::default(), &ctx(1e-3), true).unwrap();
    for theta in [-0.6, 0.0, 0.3, 1.1] {
        // at zero error (q = q_d, q̇ = q̇_d = 0) plain PD commands nothing and the gravity
        // variant exactly the feed-forward
        let y = State::from_array([theta, 0.4, 0.0, 0.0]);
        let r = sample([theta, 0.4], [0.0, 0.0]);
        assert_eq!(plain.step(0.0, &y, &r), Vec2::zeros());
        let u = grav.step(0.0, &y, &r);
        // K u = [m g l cos θ, 0] solved by hand: u = [K_yy τ, −K_yp τ] / det K
        let tau = 1.075 * 9.81 * 0.0025 * Real::cos(theta);
        let det = 0.0011 * 0.0022 - 0.0021 * -0.0027;
        assert!(close(u[0], 0.0022 * tau / det, 1e-13), "{u:?}");
        assert!(close(u[1], 0.0027 * tau / det, 1e-13), "{u:?}");
        // and that is what holds the helicopter still: no acceleration at rest
        let a = plant.accel(&y, &u);
        assert!(a.norm() < 1e-12, "θ = {theta}: accel {a:?}");
    }
}

#[test]
fn pd_rejects_non_finite_gains_naming_them() {
    for (p, field) in [
        (
            PdParams {
                kp: [Real::NAN, 1.0],
                ..Default::default()
            },
            "kp",
        ),
        (
            PdParams {
                kd: [1.0, Real::INFINITY],
                ..Default::default()
            },
            "kd",
        ),
    ] {
        assert_eq!(Pd::new(&p, &ctx(1e-3), false).unwrap_err().field(), field);
    }
}

// ---------------------------------------------------------------------------------------
// Open loop

#[test]
fn open_loop_applies_each_step_from_its_time_on() {
    let mut steps = heapless::Vec::new();
    steps.push([1.0, 5.0, -5.0]).unwrap();
    steps.push([2.5, -1.0, 2.0]).unwrap();
    let p = OpenLoopParams {
        voltage: [3.0, 4.0],
        steps,
    };
    let mut c = OpenLoop::new(&p).unwrap();
    let y = State::from_array([0.3, 0.1, -2.0, 7.0]);
    let r = sample([1.0, 1.0], [1.0, 1.0]);
    for (t, want) in [
        (0.0, [3.0, 4.0]),
        (0.999, [3.0, 4.0]),
        (1.0, [5.0, -5.0]), // a step holds from its own time
        (2.4, [5.0, -5.0]),
        (2.5, [-1.0, 2.0]),
        (100.0, [-1.0, 2.0]),
        (0.5, [3.0, 4.0]), // a function of t only: no memory
    ] {
        let u = c.step(t, &y, &r);
        assert_eq!([u[0], u[1]], want, "t = {t}");
    }
    assert_eq!(c.diagnostics(), Default::default());
}

#[test]
fn open_loop_ignores_the_measurement_and_rejects_bad_schedules() {
    let p = OpenLoopParams {
        voltage: [1.5, -2.5],
        steps: heapless::Vec::new(),
    };
    let mut c = OpenLoop::new(&p).unwrap();
    for x in [[0.0; 4], [1.0, -1.0, 3.0, 9.0]] {
        let u = c.step(0.3, &State::from_array(x), &sample([0.2, 0.0], [0.0, 1.0]));
        assert_eq!([u[0], u[1]], [1.5, -2.5]);
    }
    let mut steps = heapless::Vec::new();
    steps.push([2.0, 1.0, 1.0]).unwrap();
    steps.push([2.0, 0.0, 0.0]).unwrap();
    let e = OpenLoop::new(&OpenLoopParams {
        voltage: [0.0; 2],
        steps,
    })
    .unwrap_err();
    assert_eq!(e.field(), "steps", "equal step times are refused: {e}");
    let e = OpenLoop::new(&OpenLoopParams {
        voltage: [Real::NAN, 0.0],
        steps: heapless::Vec::new(),
    })
    .unwrap_err();
    assert_eq!(e.field(), "voltage");
}

// ---------------------------------------------------------------------------------------
// The model: G and H against the acceleration

/// A plant with every parameter scaled, so that no coincidence of the presets hides an error.
fn plants() -> [PlantParams; 3] {
    let odd = PlantParams::paper().scaled(&PlantScale {
        j_f: 1.3,
        j_d: 0.7,
        l: 40.0,
        m: 1.7,
        d_f: 2.0,
        d_d: 0.5,
        k_pp: 1.1,
        k_py: 0.9,
        k_yp: 1.2,
        k_yy: 0.8,
    });
    [PlantParams::paper(), PlantParams::quanser(), odd]
}

proptest! {
    /// The controllers invert G and H, the simulator integrates `accel`: they must describe
    /// the same plant, q̇2 = G(q) + H(θ)u (Eq. 4), at any state and input.
    #[test]
    fn g_and_h_give_the_plants_acceleration(
        x in proptest::array::uniform4(-3.0f64..3.0),
        u in proptest::array::uniform2(-30.0f64..30.0),
        k in 0usize..3,
    ) {
        let p = plants()[k];
        let s = State::from_array(x);
        let u = Vec2::new(u[0], u[1]);
        let a = p.accel(&s, &u);
        let g = p.g_vec(&s);
        let h = p.h_mat(x[0]);
        let want = g + h * u;
        let scale = g.abs().max() + (h.abs() * u.abs()).max();
        prop_assert!((a - want).abs().max() <= 1e-13 * scale, "{a:?} vs {want:?}");
        let d = p.derivative(&s, &u);
        prop_assert_eq!([d[0], d[1]], [x[2], x[3]]);
        prop_assert_eq!([d[2], d[3]], [a[0], a[1]]);
        // what the controllers use: G and H⁻¹ in one call, the same values
        let (g2, hi) = p.g_vec_and_h_inv(&s);
        prop_assert_eq!(g2, g);
        let hi = hi.unwrap();
        prop_assert!((h * hi - Mat2::identity()).abs().max() < 1e-12);
        prop_assert_eq!(Some(hi), p.h_inv(x[0]));
    }
}

#[test]
fn g_and_h_are_eq6_and_eq7_by_hand() {
    // paper preset at θ = 0.3, θ̇ = 0.5, ψ̇ = −1.2 (SPEC §1, cos θ in G's first row)
    let p = PlantParams::paper();
    let s = State::from_array([0.3, -0.2, 0.5, -1.2]);
    let ml2 = 1.075 * 0.0025 * 0.0025;
    let (sn, cs) = (Real::sin(0.3), Real::cos(0.3));
    let jp = 0.0215 + ml2;
    let jy = 0.0237 + ml2 * cs * cs;
    let g = p.g_vec(&s);
    let g1 = (-1.075 * 9.81 * 0.0025 * cs - 0.0071 * 0.5 - ml2 * 1.44 * sn * cs) / jp;
    let g2 = (-0.0220 * -1.2 + 2.0 * ml2 * -1.2 * 0.5 * sn * cs) / jy;
    assert!(close(g[0], g1, 1e-14) && close(g[1], g2, 1e-14), "{g:?}");
    // gravity pulls the nose down: G's pitch component is negative at rest for |θ| < π/2
    assert!(p.g_vec(&State::from_array([0.3, 0.0, 0.0, 0.0]))[0] < -1.0);
    let h = p.h_mat(0.3);
    let want = [0.0011 / jp, 0.0021 / jp, -0.0027 / jy, 0.0022 / jy];
    for (i, w) in want.iter().enumerate() {
        assert!(
            close(h[(i / 2, i % 2)], *w, 1e-14),
            "H[{i}] = {}",
            h[(i / 2, i % 2)]
        );
    }
}

// ---------------------------------------------------------------------------------------
// The adaptive laws, one explicit step each (the controller is digital, SPEC §4)

/// Two nodes at Z = 0 and Z = ½·1₈ with b² = 4, rates large enough that every term of the
/// laws moves the weights far above rounding.
fn small_network() -> (CenterSpec, Real) {
    let mut list = heapless::Vec::new();
    list.push([0.0; 8]).unwrap();
    list.push([0.5; 8]).unwrap();
    (CenterSpec::Explicit(list), 4.0)
}

/// `$ty` (the proposed or the finite-time parameters) with the two nodes of
/// [`small_network`], the rates Γ = 50 and σ_Θ = 0.5 of the hand computations, and the
/// fields given.
macro_rules! small_network_params {
    ($ty:ident { $($field:ident: $value:expr),* $(,)? }) => {{
        let (centers, width_sq) = small_network();
        $ty {
            nodes: 2,
            centers,
            width_sq,
            gamma_theta: 50.0,
            sigma_theta: 0.5,
            $($field: $value,)*
            ..Default::default()
        }
    }};
}

/// The command moved from `u1` to `u2` by `du`, to 1e-12 relative.
fn assert_command_moved_by(u1: Vec2, u2: Vec2, du: Vec2) {
    assert!(
        ((u2 - u1) - du).abs().max() <= 1e-12 * (1.0 + du.abs().max()),
        "u2 − u1 = {:?}, want {du:?}",
        u2 - u1
    );
}

/// The measurement and reference of the hand computation: constant reference, so z2 and α̇
/// are the same at both steps.
fn hand_state() -> (State, RefSample, [Real; 2]) {
    let y = State::from_array([0.005, -0.004, 0.8, -0.6]);
    let r = sample([0.0, 0.0], [0.0, 0.0]);
    // Φ_j = exp(−‖Z − c_j‖²/b²), Z = [q1, q2, q̇_d, q̈_d] = [0.005, −0.004, 0.8, −0.6, 0, 0, 0, 0]
    let z = [0.005, -0.004, 0.8, -0.6, 0.0, 0.0, 0.0, 0.0];
    let d0: Real = z.iter().map(|v| v * v).sum();
    let d1: Real = z.iter().map(|v| (v - 0.5) * (v - 0.5)).sum();
    (y, r, [(-d0 / 4.0).exp(), (-d1 / 4.0).exp()])
}

#[test]
fn eq38_and_eq39_advance_by_one_explicit_step_per_sample() {
    let p = small_network_params!(ProposedParams {
        phi_delta: 20.0,
        sigma_delta: 0.5,
    });
    let ts = 0.01;
    let mut c = Proposed::new(&p, &ctx(ts), true).unwrap();
    let (y, r, phi) = hand_state();
    let u1 = c.step(0.0, &y, &r);
    let z2 = c.diagnostics().z2;
    let th = [(z2[0] / 0.45).tanh(), (z2[1] / 0.45).tanh()];
    let (kg, kd) = (ts * 50.0, ts * 20.0);

    // step 1 from Θ̂ = 0, δ̂ = 0: only the driving terms, Θ̂ = TsΓ Φ z2ᵀ, δ̂ = Ts φ z2ᵀtanh(z2/ϱ)
    let theta1 = [0, 1].map(|j| [0, 1].map(|i| kg * phi[j] * z2[i]));
    let drive_delta = z2[0] * th[0] + z2[1] * th[1];
    let delta1 = kd * drive_delta;
    for (j, row) in theta1.iter().enumerate() {
        for (i, want) in row.iter().enumerate() {
            assert!(close(c.theta_hat(j)[i], *want, 1e-14), "Θ̂1[{j}][{i}]");
        }
    }
    assert!(close(c.delta_hat(), delta1, 1e-14), "δ̂1 {}", c.delta_hat());

    // step 2 at the same state: u used the weights of step 1 (computed before they move)
    let u2 = c.step(0.0, &y, &r);
    assert_eq!(c.diagnostics().z2, z2);
    let nn = [0, 1].map(|i| phi[0] * theta1[0][i] + phi[1] * theta1[1][i]);
    let hi = PlantParams::paper().h_inv(y.q1[0]).unwrap();
    let du = hi * Vec2::new(-nn[0] - th[0] * delta1, -nn[1] - th[1] * delta1);
    assert_command_moved_by(u1, u2, du);

    // Eq. 38: Θ̂2 = Θ̂1 + TsΓ(Φ z2ᵀ − Θ̂1 Θ̂1ᵀ Θ̂1 − σ_Θ Θ̂1), by hand with the Gram matrix Θ̂1ᵀΘ̂1
    let gram =
        [0, 1].map(|a| [0, 1].map(|b| theta1[0][a] * theta1[0][b] + theta1[1][a] * theta1[1][b]));
    let mut moved = [0.0 as Real; 3];
    for j in 0..2 {
        for i in 0..2 {
            let drive = phi[j] * z2[i];
            let cubic = theta1[j][0] * gram[0][i] + theta1[j][1] * gram[1][i];
            let leak = 0.5 * theta1[j][i];
            let want = theta1[j][i] + kg * (drive - cubic - leak);
            assert!(
                close(c.theta_hat(j)[i], want, 1e-14),
                "Θ̂2[{j}][{i}] {} vs {want}",
                c.theta_hat(j)[i]
            );
            for (m, term) in moved.iter_mut().zip([drive, cubic, leak]) {
                *m = m.max((kg * term).abs());
            }
        }
    }
    // Eq. 39: δ̂2 = δ̂1 + Ts φ(z2ᵀtanh(z2/ϱ) − δ̂1³ − σ_δ δ̂1)
    let want = delta1 + kd * (drive_delta - delta1.powi(3) - 0.5 * delta1);
    assert!(
        close(c.delta_hat(), want, 1e-14),
        "δ̂2 {} vs {want}",
        c.delta_hat()
    );
    // every term of both laws moved the state by far more than the tolerance
    assert!(moved.iter().all(|m| *m > 1e-3), "Θ̂ terms {moved:?}");
    assert!((kd * delta1.powi(3)).abs() > 1e-4 && (kd * 0.5 * delta1).abs() > 1e-3);
}

#[test]
fn finite_time_weights_follow_their_sigma_modification_law() {
    let p = small_network_params!(FiniteTimeParams {});
    let ts = 0.01;
    let mut c = FiniteTime::new(&p, &ctx(ts)).unwrap();
    let (y, r, phi) = hand_state();
    let kg = ts * 50.0;
    let u1 = c.step(0.0, &y, &r);
    let z2 = c.diagnostics().z2;
    // Θ̂1 = TsΓ Φ z2ᵀ: ‖Θ̂1‖ = TsΓ ‖Φ‖ ‖z2‖
    let n1 = kg * (phi[0].powi(2) + phi[1].powi(2)).sqrt() * z2.norm();
    assert!(close(c.diagnostics().theta_hat_norm, n1, 1e-14));
    let u2 = c.step(0.0, &y, &r);
    // Θ̂2 = Θ̂1 + TsΓ(Φz2ᵀ − σΘ̂1) = (2 − TsΓσ) Θ̂1
    let n2 = (2.0 - kg * 0.5) * n1;
    assert!(
        close(c.diagnostics().theta_hat_norm, n2, 1e-14),
        "{} vs {n2}",
        c.diagnostics().theta_hat_norm
    );
    // and u2 − u1 = −H⁻¹ Θ̂1ᵀΦ = −H⁻¹ TsΓ (ΦᵀΦ) z2: the sign of the driving term
    let hi = PlantParams::paper().h_inv(y.q1[0]).unwrap();
    let du = -(hi * z2) * (kg * (phi[0].powi(2) + phi[1].powi(2)));
    assert_command_moved_by(u1, u2, du);
}

// ---------------------------------------------------------------------------------------
// reset

/// `reset` returns every controller to the state it was built in: after some steps and a
/// reset its diagnostics are a fresh controller's, and from there it gives bit for bit the
/// commands and diagnostics of a fresh one (a sweep or a binding reuses controllers).
#[test]
fn reset_returns_every_controller_to_its_initial_state() {
    use helictl_core::controller::{AnyController, ControllerParams};
    let mut steps = heapless::Vec::new();
    steps.push([0.002, 2.0, 3.0]).unwrap();
    let kinds = [
        ControllerParams::Proposed(ProposedParams::default()),
        ControllerParams::ProposedUnconstrained(ProposedParams::default()),
        ControllerParams::Pd(PdParams::default()),
        ControllerParams::PdGravity(PdParams::default()),
        ControllerParams::FiniteTime(FiniteTimeParams::default()),
        ControllerParams::OpenLoop(OpenLoopParams {
            voltage: [1.0, -1.0],
            steps,
        }),
    ];
    let c = ctx(1e-3);
    // states near the reference, inside the constraint c = 0.02
    let path = |k: usize| {
        let s = k as Real * 1e-3;
        (
            s,
            State::from_array([0.01 * (3.0 * s).cos(), -0.008, 0.2 * s, -0.1]),
            sample([0.0, 0.0], [0.0, 0.0]),
        )
    };
    for params in &kinds {
        let name = params.kind_name();
        let mut used = AnyController::new(params, &c).unwrap();
        for k in 0..50 {
            let (t, y, r) = path(k);
            used.step(t, &y, &r);
        }
        used.reset();
        let mut fresh = AnyController::new(params, &c).unwrap();
        assert_eq!(
            used.diagnostics(),
            fresh.diagnostics(),
            "{name}: after reset"
        );
        for k in 0..50 {
            let (t, y, r) = path(k);
            let (a, b) = (used.step(t, &y, &r), fresh.step(t, &y, &r));
            assert_eq!(
                (a[0].to_bits(), a[1].to_bits()),
                (b[0].to_bits(), b[1].to_bits())
            );
            assert_eq!(used.diagnostics(), fresh.diagnostics(), "{name}: step {k}");
        }
    }
}

/// A non-finite command becomes a finite one with the sign it had: NaN → 0 V, ±∞ → ±f64::MAX
/// (which the actuator chain saturates to ±V_max); a finite command passes bit for bit.
#[test]
fn non_finite_commands_become_finite_with_their_sign() {
    use helictl_core::controller::finite_command;
    let u = finite_command(Vec2::new(Real::INFINITY, Real::NEG_INFINITY));
    assert_eq!((u[0], u[1]), (Real::MAX, -Real::MAX));
    let u = finite_command(Vec2::new(Real::NAN, -Real::NAN));
    assert_eq!((u[0].to_bits(), u[1].to_bits()), (0, 0));
    for x in [0.0, -0.0, 5e-324, -1.5, 1e300, -Real::MAX] {
        let u = finite_command(Vec2::new(x, -x));
        assert_eq!(
            (u[0].to_bits(), u[1].to_bits()),
            (x.to_bits(), (-x).to_bits())
        );
    }
}

/// Eq. 57: T_max = 2/μ1 + 4/((1−ε')μ2), μ1 = min(k11, k21), μ2 = min(k12, k22), at gains
/// where no factor is 1 (the paper's gains make (1−ε')μ2 = 1 at ε' = ½).
#[test]
fn the_fixed_time_bound_is_eq57() {
    let p = ProposedParams {
        k11: 1.5,
        k12: 3.0,
        k21: 2.5,
        k22: 8.0,
        ..ProposedParams::default()
    };
    // μ1 = 1.5, μ2 = 3: 2/1.5 + 4/(0.75·3) = 4/3 + 16/9 = 28/9
    assert!(close(p.fixed_time_bound(0.25), 28.0 / 9.0, 1e-15));
    // the minima are taken across the two stages: swap which gain is smaller
    let q = ProposedParams {
        k11: 2.5,
        k21: 1.5,
        k12: 8.0,
        k22: 3.0,
        ..p.clone()
    };
    assert_eq!(q.fixed_time_bound(0.25), p.fixed_time_bound(0.25));
    // and ε' enters only the second term: 2/1.5 + 4/(0.5·3)
    assert!(close(p.fixed_time_bound(0.5), 4.0 / 3.0 + 8.0 / 3.0, 1e-15));
}

/// The finite-time controller's diagnostics: V1 = ½‖z1‖² and the gap c − ‖z1‖ of the state
/// it was given (what the bindings report after each step).
#[test]
fn finite_time_diagnostics_are_v1_and_the_gap() {
    let mut c = FiniteTime::new(&FiniteTimeParams::default(), &ctx(1e-3)).unwrap();
    // z1 = [0.2, −0.25]
    let y = State::from_array([0.3, -0.2, 0.5, -1.2]);
    c.step(0.0, &y, &sample([0.1, 0.05], [0.2, -0.3]));
    let d = c.diagnostics();
    assert!(close(d.v1, 0.05125, 1e-14), "{}", d.v1);
    assert!(close(d.barrier_gap, 0.02 - 0.1025_f64.sqrt(), 1e-14));
}
