//! A controller step allocates nothing on the heap: a counting global allocator proves it.

use helictl_core::constraint::Constraint;
use helictl_core::controller::{AnyController, Controller, ControllerContext};
use helictl_core::plant::{PlantParams, State};
use helictl_core::quantizer::{ActuatorChain, QuantizerKind, QuantizerParams};
use helictl_core::reference::Reference;

use helictl_testkit::alloc::{Counting, allocations};
use helictl_testkit::controllers::every_default_controller;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn controller_and_actuator_steps_do_not_allocate() {
    let ctx = ControllerContext {
        plant: PlantParams::paper(),
        constraint: Constraint::default(),
        sample_period: 1e-3,
    };
    let all = every_default_controller();
    let reference = Reference::default();
    for params in &all {
        let mut ctrl = Box::new(AnyController::new(params, &ctx).unwrap());
        let mut act = ActuatorChain::new(
            [24.0, 24.0],
            &QuantizerParams {
                kind: QuantizerKind::Hysteresis,
                ..Default::default()
            },
        )
        .unwrap();
        let mut x = State::from_array([0.01, 0.01, 0.01, 0.01]);
        let before = allocations();
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let r = reference.sample(t);
            let u = ctrl.step(t, &x, &r);
            let v = act.apply([u[0], u[1]]);
            // crude Euler so the state moves through many quantizer levels
            let d = ctx
                .plant
                .derivative(&x, &helictl_core::Vec2::new(v[0], v[1]));
            x = State::from_array([0, 1, 2, 3].map(|i| x.to_array()[i] + 1e-3 * d[i]));
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{} allocated {} times",
            params.kind_name(),
            after - before
        );
    }
}

#[test]
fn the_counter_sees_an_allocation_on_this_thread() {
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert!(
        allocations() > before,
        "the counting allocator must notice {v:?}"
    );
}
