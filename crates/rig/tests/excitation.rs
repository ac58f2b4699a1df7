//! `fly` applies the scenario's `[excitation]` dither exactly as the offline loop does
//! (between the controller and the actuator chain), so a record made on a rig is the record
//! `helictl identify` expects.

use std::sync::atomic::AtomicBool;

use helictl_rig::protocol::Encoding;
use helictl_rig::runtime::{FlyConfig, fly};
use helictl_rig::sim_rig::SimRig;
use helictl_sim::control::ControlPath;
use helictl_sim::scenario::Scenario;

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
    let mut control = ControlPath::new(&s, &entry).unwrap();
    let cfg = FlyConfig {
        duration: 0.5,
        encoding: Encoding::Float,
        safety: s.safety,
        spin_ns: 0,
    };
    let out = fly(
        &mut SimRig::new(&s),
        &mut control,
        &cfg,
        &AtomicBool::new(false),
        None,
    )
    .unwrap();
    let rows = &out.trace.samples[..out.controlled_rows];
    assert!(rows.len() > 250);

    // Replay the recorded commands through a fresh control path: with the dither every
    // applied voltage is reproduced, without it some are not.
    let replay = |dither: bool| {
        let mut p = ControlPath::new(&s, &entry).unwrap();
        // The arming command of 0 V went through the chain first.
        p.actuate([0.0; 2]);
        rows.iter()
            .filter(|r| {
                let u = if dither {
                    p.excite(r.t, r.u_cmd)
                } else {
                    r.u_cmd
                };
                p.actuate(u) != r.v_app
            })
            .count()
    };
    assert_eq!(replay(true), 0);
    assert!(
        replay(false) > 10,
        "the dither changes the applied voltages"
    );
}
