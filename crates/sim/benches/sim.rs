//! Benchmarks of the simulation: one whole paper-sim run per controller (20 s at 1 kHz,
//! RK4 with 4 substeps, the trace recorded in memory and the metrics computed, as
//! `helictl run` does), and the pieces of one sample period: the true plant's derivative
//! and one RK4 advance over Ts.
//!
//! Run with `cargo bench -p helictl-sim`; BENCHMARKS.md holds the figures.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use helictl_control::integrate::Rk4;
use helictl_control::uncertainty::{Disturbance, TruePlant};
use helictl_core::controller::{ControllerParams, OpenLoopParams, PdParams, ProposedParams};
use helictl_core::plant::PlantScale;
use helictl_core::{Real, Vec2};
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run::run;

/// paper-sim with only controller `name`; the kinds paper-sim does not hold are added with
/// their default gains (open loop at the hover voltages).
fn paper_sim_with(kind: &str) -> Scenario {
    let mut s = Scenario::load("paper-sim", &[]).unwrap();
    let extra = |params: ControllerParams| ControllerEntry::built_in(kind, params);
    let hover = s.controller_context().plant.hover_voltages();
    match kind {
        "proposed-unconstrained" => {
            s.controllers
                .push(extra(ControllerParams::ProposedUnconstrained(
                    ProposedParams::default(),
                )))
        }
        "pd-gravity" => s
            .controllers
            .push(extra(ControllerParams::PdGravity(PdParams::default()))),
        "open-loop" => s
            .controllers
            .push(extra(ControllerParams::OpenLoop(OpenLoopParams {
                voltage: [hover[0], hover[1]],
                ..Default::default()
            }))),
        _ => {}
    }
    s.select_controller(kind).unwrap();
    s
}

fn whole_runs(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_sim_run");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(3));
    for kind in ControllerParams::KINDS {
        let s = paper_sim_with(kind);
        assert_eq!(s.sim.samples(), 20_000);
        g.bench_function(kind, |b| {
            b.iter(|| {
                let r = run(black_box(&s), &s.controllers[0], None).unwrap();
                assert!(r.summary.complete);
                black_box(r.trace.samples.len())
            })
        });
    }
    g.finish();
}

fn period_pieces(c: &mut Criterion) {
    let s = Scenario::load("paper-sim", &[]).unwrap();
    let plant = TruePlant::new(
        &s.controller_context().plant,
        &PlantScale::default(),
        &Disturbance::None,
    );
    let v = Vec2::new(3.0, -1.5);
    let mut x = [0.01, 0.01, 0.01, 0.01];
    c.bench_function("true_plant_derivative", |b| {
        b.iter(|| black_box(plant.derivative(black_box(0.1), black_box(&x), black_box(&v))))
    });
    let rk4 = Rk4 { substeps: 4 };
    let mut k = 0u32;
    c.bench_function("rk4_period_x4", |b| {
        b.iter(|| {
            let t0 = Real::from(k) * 1e-3;
            k = (k + 1) % 1000;
            if k == 0 {
                x = [0.01; 4];
            }
            let mut rhs = |t: Real, xx: &[Real; 4]| plant.derivative(t, xx, &v);
            black_box(rk4.advance(&mut rhs, t0, t0 + 1e-3, &mut x).unwrap())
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
    targets = period_pieces, whole_runs
}
criterion_main!(benches);
