//! Benchmarks of the core mathematics: one step of every controller along a recorded
//! closed-loop trajectory, the plant derivative, every quantizer on a noisy sine, the
//! 64-node RBF basis and a reference sample.
//!
//! Run with `cargo bench -p helictl-core`; BENCHMARKS.md holds the figures and how they were
//! measured. The plant derivative is the baseline the other figures are compared with.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use helictl_core::constraint::Constraint;
use helictl_core::controller::{
    AnyController, Controller, ControllerContext, ControllerParams, ProposedParams,
};
use helictl_core::plant::{PlantParams, State};
use helictl_core::quantizer::{AnyQuantizer, Quantizer, QuantizerKind, QuantizerParams};
use helictl_core::rbf::{CenterSpec, MAX_NODES, RbfNetwork};
use helictl_core::reference::{RefSample, Reference};
use helictl_core::{Real, Vec2};
use helictl_testkit::controllers::every_default_controller;

/// Sample period of every benchmark trajectory (s).
const TS: Real = 1e-3;
/// Samples in the recorded trajectory (2 s at 1 kHz, the paper-sim start included).
const TRAJECTORY_LEN: usize = 2000;

/// One recorded sample of the closed loop: time, measurement, reference, applied input.
struct Point {
    t: Real,
    y: State,
    r: RefSample,
    u: Vec2,
}

fn context() -> ControllerContext {
    ControllerContext {
        plant: PlantParams::paper(),
        constraint: Constraint::default(),
        sample_period: TS,
    }
}

/// The first 2 s of paper-sim's proposed closed loop (initial state 0.01 on every
/// component, RK4 with 4 substeps, no quantizer): the controllers are stepped along real
/// states, with the saturated start and the settled tracking afterwards.
fn trajectory() -> Vec<Point> {
    let plant = PlantParams::paper();
    let reference = Reference::default();
    let mut ctrl = AnyController::new(
        &ControllerParams::Proposed(ProposedParams::default()),
        &context(),
    )
    .unwrap();
    let mut x = [0.01; 4];
    let mut out = Vec::with_capacity(TRAJECTORY_LEN);
    for k in 0..TRAJECTORY_LEN {
        let t = k as Real * TS;
        let y = State::from_array(x);
        let r = reference.sample(t);
        let u = ctrl.step(t, &y, &r);
        let u = Vec2::new(u[0].clamp(-24.0, 24.0), u[1].clamp(-24.0, 24.0));
        out.push(Point { t, y, r, u });
        let f = |x: &[Real; 4]| plant.derivative(&State::from_array(*x), &u);
        let h = TS / 4.0;
        for _ in 0..4 {
            let add = |a: &[Real; 4], k: &[Real; 4], s: Real| [0, 1, 2, 3].map(|i| a[i] + s * k[i]);
            let k1 = f(&x);
            let k2 = f(&add(&x, &k1, 0.5 * h));
            let k3 = f(&add(&x, &k2, 0.5 * h));
            let k4 = f(&add(&x, &k3, h));
            x = [0, 1, 2, 3].map(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        }
    }
    out
}

fn controllers(c: &mut Criterion) {
    let traj = trajectory();
    let ctx = context();
    let all = every_default_controller();
    let mut g = c.benchmark_group("controller_step");
    for params in &all {
        let mut ctrl = Box::new(AnyController::new(params, &ctx).unwrap());
        let mut k = 0;
        g.bench_function(params.kind_name(), |b| {
            b.iter(|| {
                let p = &traj[k];
                k = if k + 1 == traj.len() { 0 } else { k + 1 };
                black_box(ctrl.step(black_box(p.t), black_box(&p.y), black_box(&p.r)))
            })
        });
    }
    g.finish();
}

fn plant(c: &mut Criterion) {
    let traj = trajectory();
    let p = PlantParams::paper();
    let mut k = 0;
    c.bench_function("plant_derivative", |b| {
        b.iter(|| {
            let pt = &traj[k];
            k = if k + 1 == traj.len() { 0 } else { k + 1 };
            black_box(p.derivative(black_box(&pt.y), black_box(&pt.u)))
        })
    });
}

/// 4096 samples of `3 sin(2π t) + 0.05·noise` at 1 kHz (noise from a fixed LCG): slow
/// crossings of every level plus the jitter that makes a quantizer chatter.
fn noisy_sine() -> Vec<Real> {
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    (0..4096)
        .map(|k| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let noise = (s >> 11) as Real / (1u64 << 53) as Real - 0.5;
            3.0 * (core::f64::consts::TAU * k as Real * TS).sin() + 0.1 * noise
        })
        .collect()
}

fn quantizers(c: &mut Criterion) {
    let input = noisy_sine();
    let mut g = c.benchmark_group("quantizer");
    for kind in QuantizerKind::QUANTIZING {
        let mut q = AnyQuantizer::new(&QuantizerParams::of_kind(kind), 0.0).unwrap();
        let mut k = 0;
        g.bench_function(kind.name(), |b| {
            b.iter(|| {
                let u = input[k];
                k = (k + 1) % input.len();
                black_box(q.quantize(black_box(u)))
            })
        });
    }
    g.finish();
}

fn rbf(c: &mut Criterion) {
    let traj = trajectory();
    let net = RbfNetwork::new(64, &CenterSpec::default(), 16.0).unwrap();
    let inputs: Vec<[Real; 8]> = traj
        .iter()
        .map(|p| {
            [
                p.y.q1[0],
                p.y.q1[1],
                p.y.q2[0],
                p.y.q2[1],
                p.r.qd_dot[0],
                p.r.qd_dot[1],
                p.r.qd_ddot[0],
                p.r.qd_ddot[1],
            ]
        })
        .collect();
    let mut out = [0.0; MAX_NODES];
    let mut k = 0;
    c.bench_function("rbf_basis_64", |b| {
        b.iter(|| {
            let z = &inputs[k];
            k = if k + 1 == inputs.len() { 0 } else { k + 1 };
            black_box(net.basis(black_box(z), &mut out)[63])
        })
    });
}

fn reference(c: &mut Criterion) {
    let r = Reference::default();
    let mut k = 0u32;
    c.bench_function("reference_sample", |b| {
        b.iter(|| {
            k = (k + 1) % 20_000;
            black_box(r.sample(black_box(Real::from(k) * TS)))
        })
    });
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! {
    name = benches;
    config = config();
    targets = plant, controllers, quantizers, rbf, reference
}
criterion_main!(benches);
