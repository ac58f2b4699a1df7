//! The real-time loop allocates nothing per step: a flight five times longer makes exactly
//! as many heap allocations as a short one (the trace, the histograms and the rest are
//! allocated once, before the loop starts). A counting global allocator proves it.

use std::sync::atomic::AtomicBool;

use helictl_control::ending::Termination;
use helictl_rig::protocol::Encoding;
use helictl_rig::runtime::{FlyConfig, fly};
use helictl_rig::sim_rig::SimRig;
use helictl_scenario::Scenario;

use helictl_testkit::alloc::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations of one flight of `duration` seconds (set-up and teardown included).
fn flight_allocations(s: &Scenario, encoding: Encoding, duration: f64) -> usize {
    let entry = s.controllers[0].clone();
    let mut control = s.control_path(&entry).unwrap();
    let mut rig = SimRig::new(s);
    let cfg = FlyConfig {
        duration,
        encoding,
        safety: s.safety,
        spin_ns: 0,
    };
    let stop = AtomicBool::new(false);
    let mut rows = Vec::with_capacity((duration / s.sim.sample_period) as usize + 1000);
    let before = allocations();
    let out = fly(&mut rig, &mut control, &cfg, &stop, None, &mut rows).unwrap();
    let n = allocations() - before;
    assert_eq!(out.reason, Termination::Completed);
    assert!(out.rows as f64 >= 0.5 * duration / s.sim.sample_period);
    n
}

#[test]
fn the_loop_allocates_nothing_per_step() {
    let s = Scenario::load("paper-sim", &[]).unwrap();
    for encoding in [Encoding::Float, Encoding::Levels] {
        let short = flight_allocations(&s, encoding, 0.1);
        let long = flight_allocations(&s, encoding, 0.5);
        assert_eq!(
            short, long,
            "{encoding:?}: {short} allocations for 0.1 s, {long} for 0.5 s"
        );
    }
}
