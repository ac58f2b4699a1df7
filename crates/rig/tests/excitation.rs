//! `fly` applies the scenario's `[excitation]` dither exactly as the offline loop does
//! (between the controller and the actuator chain), so a record made on a rig is the record
//! `helictl identify` expects.

use helictl_control::path::Unchanged;
use std::sync::atomic::AtomicBool;

use helictl_rig::runtime::{FlyConfig, fly};
use helictl_rig::sim_rig::SimRig;
use helictl_scenario::Scenario;

#[test]
fn the_flight_applies_the_excitation_dither_as_offline() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/identify-excitation.toml"
    );
    // Limits out of the way, so that the supervisor passes every command unchanged and the
    // only stages between controller and rig are the dither and the actuator chain.
    let sets = [
        "safety.slew_rate=1e12",
        "safety.pitch_limit=[-3.0, 3.0]",
        "safety.yaw_limit=[-6.0, 6.0]",
        "safety.rate_limit=[100.0, 100.0]",
    ]
    .map(String::from);
    let s = Scenario::load(path, &sets).unwrap();
    s.validate().unwrap();
    let entry = s.controllers[0].clone();
    let mut control = s.control_path(&entry).unwrap();
    let cfg = FlyConfig {
        duration: 0.5,
        safety: s.safety,
        spin_ns: 0,
    };
    let mut rows = Vec::new();
    let out = fly(
        &mut SimRig::new(&s),
        &mut control,
        &cfg,
        &AtomicBool::new(false),
        None,
        &mut rows,
    )
    .unwrap();
    let rows: Vec<_> = rows[..out.controlled_rows]
        .iter()
        .map(|r| r.sample)
        .collect();
    assert!(rows.len() > 250);

    // Replay the recorded measurements through a fresh control path: the controller's
    // output plus the dither is the recorded command, and the actuator chain turns it into
    // the applied voltage, row by row, bit for bit.
    let mut p = s.control_path(&entry).unwrap();
    // the same controller without the dither, for the controller's own output
    let mut plain = s.clone();
    plain.excitation = Default::default();
    let mut q = plain.control_path(&entry).unwrap();
    // The arming command of 0 V went through the chain first.
    p.hold(0.0, [0.0; 2]);
    q.hold(0.0, [0.0; 2]);
    let mut dithered = 0;
    for r in &rows {
        let y = helictl_core::plant::State::from_array(r.x);
        let step = p.step(r.t, &y, None, &mut Unchanged).unwrap();
        let own = q.step(r.t, &y, None, &mut Unchanged).unwrap();
        assert_eq!(step.u_cmd(), r.u_cmd, "t = {}", r.t);
        assert_eq!(step.v_app(), r.v_app, "t = {}", r.t);
        if step.u_cmd() != own.u_cmd() {
            dithered += 1;
        }
    }
    assert_eq!(dithered, rows.len(), "the dither is on every sample");
}
