//! The optimized controllers, plant and integrator against the plain reference of
//! `tests/reference` (written from SPEC.md and the paper), step by step along whole
//! paper-sim, paper-ic and paper-exp runs and at states chosen so that every term of Eq. 30
//! and Eq. 37 matters.
//!
//! The loop of `Simulation::run` is replayed here with the library's own sensor, reference,
//! actuator chain and integrator, and checked to reproduce the library's trace bit for bit;
//! at every sample the reference controller gets the same measurement as the optimized one
//! (it keeps its own Θ̂ and δ̂), and the reference RK4 of the reference plant advances the
//! same state with the same applied voltage.

mod reference;

use helictl_core::controller::{ControllerContext, ControllerParams};
use helictl_scenario::{ControllerEntry, IntegratorKind, Scenario};
use helictl_sim::run::{build, run};
use reference::{RefController, TruePlant, V2};

/// Rounding allowance, in units of 2⁻⁵²: the two implementations evaluate the same formulas
/// in a different order (reciprocals instead of divisions, ln_1p instead of ln, partial sums
/// over the nodes, dual numbers instead of differences), each result within a few ulp of
/// the other per operation; 64 ulp of the largest summand covers a chain of them with room.
const ULPS: f64 = 64.0 * f64::EPSILON;

/// The tolerances, each derived from the finite difference's own error bound and the
/// rounding of the sums involved.
///
/// - α̇: twice the reference's bound on its finite difference (`Fd::err`: the step-halving
///   estimate of the truncation error plus the quotient's rounding; twice, because where α is
///   only C¹ the estimate equals the error to leading order) plus the rounding of the dual
///   evaluation, magnified by the barrier's cancellation c²/g.
/// - u: H⁻¹ carries the α̇ error into u (‖H⁻¹‖∞ times it); the summands of Eq. 37 round
///   (ULPS of their magnitudes), the barrier term −½z2/g with the cancellation in g.
/// - z2, Θ̂, δ̂ and the state involve no difference quotient: rounding only.
///
/// Along paper-sim and paper-ic the α̇ bound is 1e-10 to 1e-9 rad/s² and u agrees to
/// ~1e-9 V. The bound is loose only where the difference cannot be accurate: z1 = 0 exactly
/// at t = 0 in paper-exp (α is only C¹ there: O(h) error, ~1e-5 V in u) and next to the
/// barrier, where c²/g grows large; `compare_run` counts the samples with a loose bound.
fn tolerances(want: &reference::RefStep) -> (f64, f64) {
    let ad = want.alpha_dot.expect("a stencil on α's piece");
    let alpha_dot_tol = 2.0 * ad.err + ULPS * want.cancellation * (1.0 + ad.value.abs().max());
    let summands: f64 = want.terms.iter().map(|(_, v)| v.abs().max()).sum();
    let barrier = want
        .terms
        .iter()
        .find(|(n, _)| *n == "-z2/(2g)")
        .map_or(0.0, |(_, v)| v.abs().max());
    let u_tol = want.h_inv_norm * alpha_dot_tol
        + ULPS * (summands + want.u.abs().max())
        + ULPS * want.cancellation * barrier;
    (alpha_dot_tol, u_tol)
}

/// A u tolerance above this fraction of 1 V + |u| makes a sample "loosely checked".
const LOOSE_U: f64 = 1e-7;
/// Loosely checked samples allowed per run: a handful (the C¹ start of paper-exp), so that
/// the step-by-step comparison stays a comparison to ~1e-8 V almost everywhere.
const MAX_LOOSE: usize = 20;

/// What one run's comparison found: the largest error/tolerance ratios (≤ 1 to pass) and
/// the largest tolerances used, for the report.
#[derive(Debug, Default)]
struct Worst {
    u_ratio: f64,
    alpha_dot_ratio: f64,
    u_tol_max: f64,
    u_err_max: f64,
    /// Samples whose u tolerance exceeds [`LOOSE_U`]·(1 V + |u|).
    loose: usize,
    z2: f64,
    theta_norm: f64,
    delta: f64,
    state: f64,
    steps: usize,
}

fn max_abs(a: V2) -> f64 {
    a.abs().max()
}

/// Replays `entry` of `scenario` step by step against the reference; panics at the first
/// sample where they disagree beyond the tolerances.
fn compare_run(scenario: &Scenario, entry: &ControllerEntry) -> Worst {
    assert_eq!(
        scenario.sim.integrator,
        IntegratorKind::Rk4,
        "the reference integrates with RK4"
    );
    let library = run(scenario, entry, None).unwrap();
    assert!(library.summary.complete, "{}", library.summary.termination);
    let ctx: ControllerContext = scenario.controller_context();
    let mut reference = RefController::new(entry.params().expect("a built-in"), &ctx);
    let plant = TruePlant::new(
        &ctx.plant,
        &scenario.true_plant.scale,
        &scenario.true_plant.disturbance,
    );
    let mut sim = build(scenario, entry).unwrap();
    let ts = sim.sample_period;
    let substeps = scenario.sim.substeps;
    // The sensor's own copy measures what the loop's controller sees, for the reference.
    let mut sensor = sim.control.sensor.clone();
    let mut x = sim.x0;
    let mut w = Worst::default();
    let name = format!("{}/{}", scenario.name, entry.name);
    for (k, recorded) in library.trace.samples.iter().enumerate() {
        let t = k as f64 * ts;
        // the replay is the library's loop
        assert_eq!(
            x, recorded.x,
            "{name}: replay left the library's run at t = {t}"
        );
        let y = sensor.measure(&x);
        let sample = sim.step().expect("a sample at every recorded t");
        assert_eq!(
            sample, *recorded,
            "{name}: the stepped run is the library's run"
        );
        let r = sim.control.reference.sample(t);
        let d = sim.control.diagnostics();
        let u = V2::new(sample.u_cmd[0], sample.u_cmd[1]);
        let want = reference.step(t, &y.to_array(), &r);
        let (alpha_dot_tol, u_tol) = tolerances(&want);
        if u_tol > LOOSE_U * (1.0 + want.u.abs().max()) {
            w.loose += 1;
        }
        let at = || {
            format!(
                "{name} at t = {t}: y = {:?}, reference {want:?}",
                y.to_array()
            )
        };

        let u_err = max_abs(u - want.u);
        assert!(
            u_err <= u_tol,
            "u = {u:?} vs {:?}, tolerance {u_tol:e}; {}",
            want.u,
            at()
        );
        w.u_ratio = w.u_ratio.max(u_err / u_tol.max(f64::MIN_POSITIVE));
        w.u_tol_max = w.u_tol_max.max(u_tol);
        w.u_err_max = w.u_err_max.max(u_err);
        if !matches!(
            reference,
            RefController::Pd { .. } | RefController::OpenLoop(_)
        ) {
            let ad = want.alpha_dot.unwrap().value;
            let got = V2::new(d.alpha_dot[0], d.alpha_dot[1]);
            let e = max_abs(got - ad);
            assert!(
                e <= alpha_dot_tol,
                "α̇ = {got:?}, tolerance {alpha_dot_tol:e}; {}",
                at()
            );
            w.alpha_dot_ratio = w.alpha_dot_ratio.max(e / alpha_dot_tol);
            let z2 = V2::new(d.z2[0], d.z2[1]);
            let e = max_abs(z2 - want.z2);
            assert!(
                e <= ULPS * (1.0 + want.alpha.abs().max()),
                "z2 = {z2:?}; {}",
                at()
            );
            w.z2 = w.z2.max(e);
        }
        // Θ̂ and δ̂ after this step's update: the adaptive laws of Eq. 38-39 (or SPEC §5's)
        let (theta_norm, delta) = reference.adaptive_state();
        let e = (d.theta_hat_norm - theta_norm).abs();
        assert!(
            e <= ULPS * (1.0 + theta_norm),
            "‖Θ̂‖ = {} vs {theta_norm}; {}",
            d.theta_hat_norm,
            at()
        );
        w.theta_norm = w.theta_norm.max(e);
        let e = (d.delta_hat - delta).abs();
        assert!(
            e <= ULPS * (1.0 + delta.abs()),
            "δ̂ = {} vs {delta}; {}",
            d.delta_hat,
            at()
        );
        w.delta = w.delta.max(e);

        let v = sample.v_app;
        let t1 = (k + 1) as f64 * ts;
        let want_x = reference::rk4(
            |t, x| plant.derivative(t, x, &V2::new(v[0], v[1])),
            t,
            t1,
            substeps,
            x,
        );
        x = sim.state();
        // one RK4 period of the same ODE from the same state: rounding of the stages only
        for i in 0..4 {
            let e = (x[i] - want_x[i]).abs();
            assert!(
                e <= ULPS * (1.0 + want_x[i].abs()),
                "{name}: x[{i}] after [{t}, {t1}] = {} vs the reference's {}",
                x[i],
                want_x[i]
            );
            w.state = w.state.max(e);
        }
        w.steps += 1;
    }
    assert!(
        w.loose <= MAX_LOOSE,
        "{name}: {} samples with a tolerance above {LOOSE_U:e}·(1 V + |u|): {w:?}",
        w.loose
    );
    w
}

fn load(name: &str) -> Scenario {
    let s = Scenario::load(name, &[]).unwrap();
    s.validate().unwrap();
    s
}

fn report(name: &str, w: &Worst) {
    eprintln!("{name}: {w:?}");
}

/// Every run of the preset `name` (each of its cases, each controller) step by step against
/// the reference.
fn every_run_matches_the_reference(name: &str) {
    let s = load(name);
    for (case, sc) in s.expand_cases().unwrap() {
        let run = match case {
            Some(case) => format!("{name}/{case}"),
            None => name.to_string(),
        };
        for e in &sc.controllers {
            let w = compare_run(&sc, e);
            report(&format!("{run}/{}", e.name), &w);
        }
    }
}

#[test]
fn paper_sim_matches_the_reference_step_by_step() {
    every_run_matches_the_reference("paper-sim");
}

#[test]
fn paper_ic_matches_the_reference_step_by_step() {
    every_run_matches_the_reference("paper-ic");
}

#[test]
fn paper_exp_matches_the_reference_step_by_step() {
    every_run_matches_the_reference("paper-exp");
}

// ---------------------------------------------------------------------------------------
// Chosen states

/// A state built from the reference sample at `t`: `q1 = q_d + z1`, `q2 = q̇_d + ż1`.
struct Chosen {
    label: &'static str,
    t: f64,
    z1: [f64; 2],
    z1_dot: [f64; 2],
}

const fn chosen(label: &'static str, t: f64, z1: [f64; 2], z1_dot: [f64; 2]) -> Chosen {
    Chosen {
        label,
        t,
        z1,
        z1_dot,
    }
}

/// Feeds the same states to the optimized controller and the reference (which adapt alike),
/// checks u, α̇, z2, ‖Θ̂‖ and δ̂ at every one, and that every summand of α and of the bracket
/// of u moved u (or z2) by far more than the tolerance at some state, so that deleting or
/// changing any term fails this test.
fn check_chosen_states(
    mut optimized: impl helictl_core::controller::Controller,
    mut reference: RefController,
    states: &[Chosen],
) {
    use helictl_core::plant::State;
    let signal = helictl_core::reference::Reference::default();
    let v_max = 24.0;
    // (name, largest |contribution|, tolerance at that state)
    let mut seen: Vec<(&'static str, f64, f64)> = Vec::new();
    let mut note = |name: &'static str, size: f64, tol: f64| match seen
        .iter_mut()
        .find(|(n, _, _)| *n == name)
    {
        Some(e) if size / tol > e.1 / e.2 => *e = (name, size, tol),
        Some(_) => {}
        None => seen.push((name, size, tol)),
    };
    let mut beyond_limit = false;
    // Three passes: Θ̂ and δ̂ start at 0 and grow from the first pass on, so that the NN and
    // tanh·δ̂ terms are exercised in the later ones.
    for pass in 0..3 {
        for (k, s) in states.iter().enumerate() {
            let t = s.t + (pass * states.len() + k) as f64 * 1e-3;
            let r = signal.sample(t);
            let y = [
                r.qd[0] + s.z1[0],
                r.qd[1] + s.z1[1],
                r.qd_dot[0] + s.z1_dot[0],
                r.qd_dot[1] + s.z1_dot[1],
            ];
            let u = optimized.step(t, &State::from_array(y), &r);
            let d = optimized.diagnostics();
            let want = reference.step(t, &y, &r);
            let (alpha_dot_tol, u_tol) = tolerances(&want);
            let u = V2::new(u[0], u[1]);
            let at = format!("{} (pass {pass}, t = {t}): reference {want:?}", s.label);
            assert!(
                max_abs(u - want.u) <= u_tol,
                "u = {u:?}, tolerance {u_tol:e}; {at}"
            );
            let ad = V2::new(d.alpha_dot[0], d.alpha_dot[1]);
            assert!(
                max_abs(ad - want.alpha_dot.unwrap().value) <= alpha_dot_tol,
                "α̇ = {ad:?}; {at}"
            );
            let z2_tol = ULPS * (1.0 + want.alpha.abs().max());
            let z2 = V2::new(d.z2[0], d.z2[1]);
            assert!(max_abs(z2 - want.z2) <= z2_tol, "z2 = {z2:?}; {at}");
            let (theta_norm, delta) = reference.adaptive_state();
            assert!(
                (d.theta_hat_norm - theta_norm).abs() <= ULPS * (1.0 + theta_norm),
                "‖Θ̂‖ {} vs {theta_norm}; {at}",
                d.theta_hat_norm
            );
            assert!(
                (d.delta_hat - delta).abs() <= ULPS * (1.0 + delta.abs()),
                "δ̂ {} vs {delta}; {at}",
                d.delta_hat
            );
            for (name, v) in &want.terms {
                note(name, v.abs().max(), u_tol);
            }
            for (name, v) in &want.alpha_terms {
                note(name, v.abs().max(), z2_tol);
            }
            beyond_limit |= want.u.abs().max() > v_max;
        }
    }
    for (name, size, tol) in &seen {
        assert!(
            size / tol > 1e4,
            "the chosen states do not exercise the term {name}: at most {size:e} against a tolerance of {tol:e}"
        );
    }
    assert!(
        beyond_limit,
        "no chosen state commands more than the motor limit"
    );
}

fn paper_context(constraint: helictl_core::constraint::Constraint) -> ControllerContext {
    ControllerContext {
        plant: helictl_core::plant::PlantParams::paper(),
        constraint,
        sample_period: 1e-3,
    }
}

/// The funnel of paper-ic, c(t) = 0.5 e^(−t) + 0.02: wide enough early on for
/// z1ᵀz1 ≥ v1 = 0.05 (which c = 0.02 never allows).
const FUNNEL: helictl_core::constraint::Constraint = helictl_core::constraint::Constraint {
    k: 0.5,
    rho: 1.0,
    h: 0.02,
};

/// States for Eq. 30 and 37 with c = 0.02: small errors (z2ᵀz2 < v2), large z2 (the k22
/// term dominates: ¼k22‖z2‖³ ≈ 15 against k21‖z2‖/√2 ≈ 14), ‖z1‖ at 0.995 c (the barrier
/// gain ½/g ≈ 2.5e5), ‖z1‖ ≥ c (the floored gap), z2ᵀz2 just above v2.
const CONSTANT_C: [Chosen; 6] = [
    chosen("small errors", 1.0, [1e-3, -2e-3], [0.01, -0.02]),
    chosen("large z2", 2.0, [2e-3, 1e-3], [1.5, -2.0]),
    chosen("‖z1‖ near c", 3.0, [0.0119, 0.01592], [0.05, -0.03]),
    chosen("‖z1‖ beyond c", 4.0, [0.02, 0.015], [0.3, 0.2]),
    chosen("z2ᵀz2 just above v2", 5.0, [-4e-3, 5e-3], [0.25, 0.22]),
    chosen("z1 = 0", 6.0, [0.0, 0.0], [0.4, -0.1]),
];

/// States in the funnel at early t: z1ᵀz1 on both sides of v1 = 0.05.
const IN_FUNNEL: [Chosen; 4] = [
    chosen("z1ᵀz1 > v1", 0.05, [0.25, -0.2], [0.5, 0.3]),
    chosen("z1ᵀz1 < v1", 0.1, [0.1, 0.12], [-0.4, 0.6]),
    chosen("z1ᵀz1 > v1, large z2", 0.2, [-0.3, 0.1], [2.5, 1.0]),
    chosen("z1ᵀz1 > v1, near c", 0.3, [0.26, 0.25], [0.0, 0.1]),
];

#[test]
fn every_term_of_eq30_and_eq37_is_checked_at_chosen_states() {
    use helictl_core::controller::{Proposed, ProposedParams};
    let p = ProposedParams::default();
    for (constraint, states) in [
        (
            helictl_core::constraint::Constraint::default(),
            &CONSTANT_C[..],
        ),
        (FUNNEL, &IN_FUNNEL[..]),
    ] {
        let ctx = paper_context(constraint);
        check_chosen_states(
            Proposed::new(&p, &ctx, true).unwrap(),
            RefController::new(&ControllerParams::Proposed(p.clone()), &ctx),
            states,
        );
    }
    // Sec. V-B's law: every state is admissible, α's terms are those of V1 = ½z1ᵀz1
    let ctx = paper_context(helictl_core::constraint::Constraint::default());
    let all: Vec<Chosen> = CONSTANT_C.into_iter().chain(IN_FUNNEL).collect();
    check_chosen_states(
        Proposed::new(&p, &ctx, false).unwrap(),
        RefController::new(&ControllerParams::ProposedUnconstrained(p.clone()), &ctx),
        &all,
    );
}

#[test]
fn every_term_of_the_finite_time_law_is_checked_at_chosen_states() {
    use helictl_core::controller::{FiniteTime, FiniteTimeParams};
    let p = FiniteTimeParams::default();
    let ctx = paper_context(helictl_core::constraint::Constraint::default());
    // both sides of sig's linear core |x| < 0.01, for z1 and for z2
    let states = [
        chosen("inside the core", 1.0, [2e-3, -4e-3], [-1e-3, 2e-3]),
        chosen("outside the core", 2.0, [0.05, -0.2], [0.3, -0.6]),
        chosen("mixed", 3.0, [0.005, 0.3], [0.8, -0.001]),
        chosen("large z2", 4.0, [0.01, 0.02], [3.0, -2.0]),
    ];
    check_chosen_states(
        FiniteTime::new(&p, &ctx).unwrap(),
        RefController::new(&ControllerParams::FiniteTime(p.clone()), &ctx),
        &states,
    );
}
