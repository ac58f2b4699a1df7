//! The real-time loop allocates nothing per step: a flight five times longer makes exactly
//! as many heap allocations as a short one (the trace, the histograms and the rest are
//! allocated once, before the loop starts), and encoding a command for the level channel
//! allocates nothing. A counting global allocator proves it.

use std::sync::atomic::AtomicBool;

use helictl_control::ending::Termination;
use helictl_rig::protocol::{Command, Encoding};
use helictl_rig::rig::Actuation;
use helictl_rig::runtime::{FlyConfig, fly};
use helictl_rig::sim_rig::SimRig;
use helictl_rig::udp::encode;
use helictl_scenario::Scenario;

use helictl_testkit::alloc::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations of one flight of `duration` seconds (set-up and teardown included).
fn flight_allocations(s: &Scenario, duration: f64) -> usize {
    let entry = s.controllers[0].clone();
    let mut control = s.control_path(&entry).unwrap();
    let mut rig = SimRig::new(s);
    let cfg = FlyConfig {
        duration,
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
    let short = flight_allocations(&s, 0.1);
    let long = flight_allocations(&s, 0.5);
    assert_eq!(
        short, long,
        "{short} allocations for 0.1 s, {long} for 0.5 s"
    );
}

#[test]
fn a_command_is_encoded_for_either_channel_without_allocating() {
    let out = Actuation {
        volts: [1.5, -2.0],
        levels: [Some(3), Some(-4)],
    };
    let before = allocations();
    let float = encode(Encoding::Float, &out);
    let levels = encode(Encoding::Levels, &out);
    assert_eq!(allocations(), before);
    assert_eq!(float, Ok(Command::Float([1.5, -2.0])));
    assert_eq!(levels, Ok(Command::Levels([3, -4])));
    let off = Actuation {
        levels: [Some(3), None],
        ..out
    };
    let e = encode(Encoding::Levels, &off).unwrap_err();
    assert!(e.contains("channel 1") && e.contains("-2 V"), "{e}");
}
