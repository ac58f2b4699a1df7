//! Controller robustness: whatever finite state, reference and time a controller is fed, and
//! for any valid parameters (extreme gains, a tiny c(t), states far outside the constraint),
//! its command is finite, the actuator chain's voltage is inside ±V_max and a level of the
//! quantizer's output set, and the adaptive states stay finite over long random sequences.

use helictl_core::constraint::Constraint;
use helictl_core::controller::{
    AnyController, Controller, ControllerContext, ControllerParams, FiniteTimeParams, PdParams,
    Proposed, ProposedParams,
};
use helictl_core::plant::{PlantParams, State};
use helictl_core::quantizer::{
    ActuatorChain, EPSILON_MIN, LevelCodec, QuantizerKind, QuantizerParams, STEP_MAX,
};
use helictl_core::reference::RefSample;
use helictl_core::{Real, Vec2};
use proptest::prelude::*;

/// A magnitude spread over the whole f64 range: ordinary values, zero, and ±10^(−300…300).
fn wide() -> impl Strategy<Value = Real> + Clone {
    prop_oneof![
        3 => -10.0f64..10.0,
        1 => Just(0.0),
        2 => (any::<bool>(), -300.0f64..300.0).prop_map(|(neg, e)| {
            let a = libm::pow(10.0, e);
            if neg { -a } else { a }
        }),
    ]
}

/// A positive value from 10^lo to 10^hi, log-uniform.
fn pos(lo: Real, hi: Real) -> impl Strategy<Value = Real> + Clone {
    (lo..hi).prop_map(|e| libm::pow(10.0, e))
}

/// A positive gain anywhere in its valid range (> 0, finite), extremes included.
fn gain() -> impl Strategy<Value = Real> + Clone {
    prop_oneof![2 => pos(-2.0, 2.0), 1 => pos(-300.0, 300.0)]
}

fn vec2(s: impl Strategy<Value = Real> + Clone) -> impl Strategy<Value = Vec2> {
    (s.clone(), s).prop_map(|(a, b)| Vec2::new(a, b))
}

fn state() -> impl Strategy<Value = State> {
    (vec2(wide()), vec2(wide())).prop_map(|(q1, q2)| State { q1, q2 })
}

fn reference() -> impl Strategy<Value = RefSample> {
    (vec2(wide()), vec2(wide()), vec2(wide()), vec2(wide())).prop_map(|(a, b, c, d)| RefSample {
        qd: a,
        qd_dot: b,
        qd_ddot: c,
        qd_dddot: d,
    })
}

fn constraint() -> impl Strategy<Value = Constraint> {
    let nonneg = prop_oneof![Just(0.0), pos(-300.0, 300.0), pos(-2.0, 2.0)];
    (
        nonneg.clone(),
        nonneg,
        prop_oneof![pos(-300.0, 1.0), pos(-3.0, -1.0)],
    )
        .prop_map(|(k, rho, h)| Constraint { k, rho, h })
}

fn proposed_params() -> impl Strategy<Value = ProposedParams> {
    (
        [gain(), gain(), gain(), gain(), gain(), gain()],
        [gain(), gain(), gain()],
        prop_oneof![Just(0.0), gain()],
        prop_oneof![Just(0.0), gain()],
        1usize..=64,
        pos(-3.0, 3.0),
    )
        .prop_map(|(k, r, st, sd, nodes, width_sq)| ProposedParams {
            k11: k[0],
            k12: k[1],
            k21: k[2],
            k22: k[3],
            v1: k[4],
            v2: k[5],
            rho_c: 0.0, // set to at least constraint.rho below
            tanh_width: r[0],
            gamma_theta: r[1],
            phi_delta: r[2],
            sigma_theta: st,
            sigma_delta: sd,
            nodes,
            width_sq,
            ..ProposedParams::default()
        })
}

fn controller_params() -> impl Strategy<Value = ControllerParams> {
    prop_oneof![
        proposed_params().prop_map(ControllerParams::Proposed),
        proposed_params().prop_map(ControllerParams::ProposedUnconstrained),
        (vec2(wide()), vec2(wide())).prop_map(|(kp, kd)| ControllerParams::Pd(PdParams {
            kp: [kp[0], kp[1]],
            kd: [kd[0], kd[1]],
        })),
        (vec2(wide()), vec2(wide())).prop_map(|(kp, kd)| ControllerParams::PdGravity(PdParams {
            kp: [kp[0], kp[1]],
            kd: [kd[0], kd[1]],
        })),
        (gain(), gain(), 0.5f64..1.0, gain(), gain(), 1usize..=64).prop_map(
            |(k1, k2, gamma, sig_linear, gamma_theta, nodes)| {
                ControllerParams::FiniteTime(FiniteTimeParams {
                    k1,
                    k2,
                    gamma: gamma.max(0.5 + 1e-9),
                    sig_linear,
                    gamma_theta,
                    nodes,
                    ..FiniteTimeParams::default()
                })
            }
        ),
    ]
}

fn quantizer() -> impl Strategy<Value = QuantizerParams> {
    (
        prop_oneof![
            Just(QuantizerKind::Hysteresis),
            Just(QuantizerKind::HysteresisLiteral),
            Just(QuantizerKind::Logarithmic),
            Just(QuantizerKind::Uniform),
            Just(QuantizerKind::None),
        ],
        pos(-307.0, 307.0),
        prop_oneof![
            (-9.0f64..-1e-9).prop_map(|e| libm::pow(10.0, e).max(EPSILON_MIN)),
            (-9.0f64..-0.5).prop_map(|e| 1.0 - libm::pow(10.0, e)),
        ],
        pos(-300.0, 290.0).prop_map(|s| s.min(STEP_MAX)),
    )
        .prop_map(|(kind, u_min, epsilon, step)| QuantizerParams {
            kind,
            u_min,
            epsilon,
            step,
        })
}

/// Builds the controller, with ρ_c raised to the constraint's ρ where the law needs it.
fn build(mut params: ControllerParams, ctx: &ControllerContext) -> AnyController {
    if let ControllerParams::Proposed(p) | ControllerParams::ProposedUnconstrained(p) = &mut params
    {
        p.rho_c = p.rho_c.max(ctx.constraint.rho);
    }
    AnyController::new(&params, ctx).expect("valid parameters build")
}

/// The applied voltage is within ±v_max and the clamp of a quantizer level.
fn check_voltage(
    chain: &ActuatorChain,
    codec: &LevelCodec,
    q: &QuantizerParams,
    u: Vec2,
    v: [Real; 2],
) -> Result<(), TestCaseError> {
    let v_max = chain.v_max();
    let levels = chain.quantizer_outputs();
    for i in 0..2 {
        prop_assert!(v[i].is_finite() && v[i].abs() <= v_max[i], "v = {:?}", v);
        if q.kind == QuantizerKind::None {
            let want = if u[i].is_finite() {
                u[i].clamp(-v_max[i], v_max[i])
            } else {
                v[i]
            };
            prop_assert_eq!(v[i], want);
        } else {
            let n = codec.index_of(levels[i]);
            prop_assert!(
                n.is_some(),
                "output {} is not a level of {:?}",
                levels[i],
                q
            );
            let back = codec.value(n.unwrap()).unwrap().clamp(-v_max[i], v_max[i]);
            prop_assert!(back == v[i], "level {} applied as {}", back, v[i]);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// Random finite inputs and any valid parameters: finite command, voltage in its limits
    /// and in the quantizer's output set, finite internal state.
    #[test]
    fn every_controller_command_is_finite_and_the_voltage_a_level_within_limits(
        params in controller_params(),
        constraint in constraint(),
        plant in prop_oneof![Just(PlantParams::paper()), Just(PlantParams::quanser())],
        ts in pos(-9.0, 1.0),
        q in quantizer(),
        v_max in (pos(-300.0, 300.0), pos(-1.0, 2.0)),
        inputs in proptest::collection::vec((state(), reference(), pos(-300.0, 300.0)), 1..40),
    ) {
        let ctx = ControllerContext { plant, constraint, sample_period: ts };
        let mut c = build(params, &ctx);
        let mut chain = ActuatorChain::new([v_max.0, v_max.1], &q).unwrap();
        let codec = LevelCodec::new(&q);
        for (y, r, t) in &inputs {
            let u = c.step(*t, y, r);
            prop_assert!(u.iter().all(|x| x.is_finite()), "u = {:?} for y = {:?}", u, y);
            let v = chain.apply([u[0], u[1]]);
            check_voltage(&chain, &codec, &q, u, v)?;
            let d = c.diagnostics();
            prop_assert!(d.theta_hat_norm.is_finite() && d.delta_hat.is_finite(), "{:?}", d);
        }
    }
}

/// splitmix64: a deterministic stream for the long sequences.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> Real {
        (self.next() >> 11) as Real / (1u64 << 53) as Real
    }
    /// Mostly values of the rig's scale, one in 64 anywhere from 10^-300 to 10^300.
    fn value(&mut self) -> Real {
        let s = if self.next() & 1 == 0 { 1.0 } else { -1.0 };
        if self.next().is_multiple_of(64) {
            s * libm::pow(10.0, 600.0 * self.unit() - 300.0)
        } else {
            s * 2.0 * self.unit()
        }
    }
}

/// Steps per long sequence: 10⁶ in release (about a second for an NN controller), 2·10⁴ in
/// a debug build.
const LONG: usize = if cfg!(debug_assertions) {
    20_000
} else {
    1_000_000
};

/// One controller over LONG random samples through the paper's actuator chain.
fn long_sequence(params: ControllerParams, seed: u64) {
    let ctx = ControllerContext {
        plant: PlantParams::paper(),
        constraint: Constraint::default(),
        sample_period: 1e-3,
    };
    let mut c = build(params, &ctx);
    let q = QuantizerParams::default();
    let mut chain = ActuatorChain::new([24.0, 24.0], &q).unwrap();
    let codec = LevelCodec::new(&q);
    let mut rng = Rng(seed);
    for k in 0..LONG {
        let y = State {
            q1: Vec2::new(rng.value(), rng.value()),
            q2: Vec2::new(rng.value(), rng.value()),
        };
        let r = RefSample {
            qd: Vec2::new(rng.value(), rng.value()),
            qd_dot: Vec2::new(rng.value(), rng.value()),
            qd_ddot: Vec2::new(rng.value(), rng.value()),
            qd_dddot: Vec2::zeros(),
        };
        let u = c.step(k as Real * 1e-3, &y, &r);
        assert!(u.iter().all(|x| x.is_finite()), "step {k}: u = {u:?}");
        let v = chain.apply([u[0], u[1]]);
        for (i, vi) in v.iter().enumerate() {
            assert!(vi.abs() <= 24.0, "step {k}: v = {v:?}");
            let n = codec
                .index_of(chain.quantizer_outputs()[i])
                .expect("a level");
            assert_eq!(codec.value(n).unwrap().clamp(-24.0, 24.0), *vi);
        }
        let d = c.diagnostics();
        assert!(
            d.theta_hat_norm.is_finite() && d.delta_hat.is_finite(),
            "step {k}: {d:?}"
        );
    }
    if let AnyController::Proposed(p) = &c {
        assert_finite_weights(p);
    }
}

fn assert_finite_weights(p: &Proposed) {
    for j in 0..64 {
        assert!(p.theta_hat(j).iter().all(|w| w.is_finite()), "row {j}");
    }
    assert!(p.delta_hat().is_finite());
}

#[test]
fn proposed_stays_finite_over_a_long_random_sequence() {
    long_sequence(ControllerParams::Proposed(ProposedParams::default()), 1);
}

#[test]
fn proposed_unconstrained_stays_finite_over_a_long_random_sequence() {
    long_sequence(
        ControllerParams::ProposedUnconstrained(ProposedParams::default()),
        2,
    );
}

#[test]
fn finite_time_stays_finite_over_a_long_random_sequence() {
    long_sequence(ControllerParams::FiniteTime(FiniteTimeParams::default()), 3);
}

#[test]
fn pd_stays_finite_over_a_long_random_sequence() {
    long_sequence(ControllerParams::PdGravity(PdParams::default()), 4);
}

/// Regression: gains and states whose products overflow made the proposed law's command
/// NaN (∞ − ∞) and its weights ∞ for every later step.
#[test]
fn overflowing_gains_give_a_finite_command_and_weights() {
    let ctx = ControllerContext {
        plant: PlantParams::paper(),
        constraint: Constraint::default(),
        sample_period: 1e-3,
    };
    let p = ProposedParams {
        k21: 1e300,
        k22: 1e300,
        gamma_theta: 1e300,
        ..ProposedParams::default()
    };
    let mut c = Proposed::new(&p, &ctx, true).unwrap();
    let y = State {
        q1: Vec2::new(1e200, -1e200),
        q2: Vec2::new(1e250, 1e-300),
    };
    let r = RefSample {
        qd: Vec2::zeros(),
        qd_dot: Vec2::zeros(),
        qd_ddot: Vec2::zeros(),
        qd_dddot: Vec2::zeros(),
    };
    for _ in 0..10 {
        let u = c.step(0.0, &y, &r);
        assert!(u.iter().all(|x| x.is_finite()), "{u:?}");
    }
    assert_finite_weights(&c);
}
