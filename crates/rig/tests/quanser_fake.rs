//! The Quanser backend against the fake HIL library (`tests/fake_hil/fake_hil.c`, compiled
//! here with `cc`; the test fails without it): the shutdown on every exit path. The fake
//! keeps one card per process, so the phases run in one test, in order.

use std::path::Path;

use helictl_rig::quanser::QuanserRig;
use helictl_rig::quanser::hil::HilLibrary;
use helictl_rig::rig::{Actuation, Pacing, Rig};
use helictl_scenario::QuanserConfig;

/// The log's lines from `from` on, by call name.
fn calls(log: &Path, from: usize) -> Vec<String> {
    let text = std::fs::read_to_string(log).unwrap();
    text.lines()
        .skip(from)
        .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
        .collect()
}

fn rig(lib: &Path, cfg: &QuanserConfig) -> QuanserRig {
    QuanserRig::with_library(
        HilLibrary::load_from(lib).unwrap(),
        "q2_usb",
        "0",
        cfg,
        0.001,
    )
}

const END: [&str; 5] = [
    "hil_write_analog",
    "hil_task_stop",
    "hil_task_delete",
    "hil_watchdog_stop",
    "hil_close",
];

#[test]
fn every_exit_path_writes_0v_and_releases_the_card_once() {
    let dir = tempfile::tempdir().unwrap();
    let lib = helictl_testkit::hil::build_fake_hil(dir.path());
    let log = dir.path().join("hil.log");
    // SAFETY: set before any thread of this test process reads the environment (one test)
    unsafe { std::env::set_var("FAKE_HIL_LOG", &log) };
    let cfg = QuanserConfig {
        angle_at_zero: Some([-0.5, 0.0]),
        volts_per_output: [2.0, -4.0],
        watchdog_s: 0.5,
        ..Default::default()
    };

    // dropped while driven: the last resort shuts it down
    {
        let mut r = rig(&lib, &cfg);
        let info = r.open().unwrap();
        assert_eq!(info.pacing, Pacing::Rig);
        assert_eq!(info.name, "quanser://q2_usb/0");
        let m = r.encoder_mount().unwrap();
        assert_eq!(
            (m.counts_per_rev, m.sign, m.angle_at_zero),
            ([4096, 8192], [1, 1], [-0.5, 0.0])
        );
        let first = r.read(0).unwrap();
        assert_eq!((first.sample, first.watchdog), (0, false));
        r.write(0, &volts([3.0, 2.0])).unwrap();
        assert_eq!(r.read(0).unwrap().sample, 1);
    }
    let text = std::fs::read_to_string(&log).unwrap();
    // the amplifier gain divides: 3 V / 2 and 2 V / −4
    assert!(
        text.contains("hil_write_analog 0,1 1.500000,-0.500000"),
        "{text}"
    );
    assert!(!text.contains("VIOLATION"), "{text}");
    let c = calls(&log, 0);
    assert_eq!(c[c.len() - 5..], END, "{c:?}");
    let n = text.lines().count();

    // stopped twice, then dropped: one shutdown
    let mut r = rig(&lib, &cfg);
    r.open().unwrap();
    r.read(0).unwrap();
    r.stop().unwrap();
    r.stop().unwrap();
    drop(r);
    let c = calls(&log, n);
    assert_eq!(c.iter().filter(|x| *x == "hil_close").count(), 1, "{c:?}");
    assert_eq!(c[c.len() - 5..], END);
    let n = n + c.len();

    // a non-finite voltage is refused and the card released at once
    let mut r = rig(&lib, &cfg);
    r.open().unwrap();
    r.read(0).unwrap();
    let e = r.write(0, &volts([f64::NAN, 0.0]));
    assert!(e.is_err());
    let c = calls(&log, n);
    assert_eq!(c[c.len() - 5..], END, "{c:?}");
    assert!(r.read(1).is_err(), "a released card still reads");
    drop(r);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains("VIOLATION"), "{text}");
    assert_eq!(text.lines().count(), n + c.len(), "calls after the release");
}

/// The actuation of `v` volts (no quantizer levels: a card writes voltages).
fn volts(v: [f64; 2]) -> Actuation {
    Actuation {
        volts: v,
        levels: [None; 2],
    }
}
