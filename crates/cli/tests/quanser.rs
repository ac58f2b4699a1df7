//! `helictl fly --rig quanser://…` against the fake HIL library of
//! `crates/rig/tests/fake_hil/fake_hil.c`, compiled here with `cc` (required: the tests
//! fail, not skip, without it). The fake logs every call, enforces the call order, runs a
//! watchdog on the monotonic clock and simulates the helicopter through its encoder
//! counts. Flights last a second or two; the bounds are loose for a loaded machine.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use common::*;
use helictl_testkit::files::TempDir;
use helictl_testkit::{assert_names_all, temp_dir};

/// The fake `libhil.so`, built once per test process.
fn fake_hil() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("helictl-fake-hil-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        helictl_testkit::hil::build_fake_hil(&dir)
    })
}

/// `command` with the fake card as the HIL library, logging its calls to `log`, the
/// pendulum starting at 0.01 rad on both axes.
fn fake_card(mut command: Command, log: &Path) -> Command {
    command
        .env("HELICTL_HIL_LIBRARY", fake_hil())
        .env("FAKE_HIL_LOG", log)
        .env("FAKE_HIL_Q0", "0.01,0.01");
    command
}

/// The fake card's call log, a call a line; with `must_exist`, a missing log fails the
/// test, else it reads as no calls.
fn read_log(log: &Path, must_exist: bool) -> Vec<String> {
    let text = match std::fs::read_to_string(log) {
        Ok(t) => t,
        Err(e) if must_exist => panic!("{}: {e}", log.display()),
        Err(_) => String::new(),
    };
    text.lines().map(String::from).collect()
}

/// `helictl fly paper-sim --rig RIG … -q` with the fake card: exit code, stderr, call log.
fn fly_fake(
    dir: &Path,
    rig: &str,
    duration: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (i32, String, Vec<String>) {
    let log = dir.join("hil.log");
    let mut args = vec!["paper-sim", "--rig", rig, "--duration", duration];
    args.extend_from_slice(extra);
    let out = fake_card(fly_command(&args, &dir.join("fly")), &log)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let calls = read_log(&log, false);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        calls,
    )
}

/// [`fly_fake`] in a fresh temporary folder: the folder (removed when dropped), exit code,
/// stderr, call log.
fn fly_fake_temp(
    rig: &str,
    duration: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (TempDir, i32, String, Vec<String>) {
    let dir = temp_dir();
    let (code, err, calls) = fly_fake(dir.path(), rig, duration, extra, env);
    (dir, code, err, calls)
}

fn name(line: &str) -> &str {
    line.split_whitespace().next().unwrap_or("")
}

/// Index of the first call named `call` (and that there is one).
fn first(calls: &[String], call: &str) -> usize {
    calls
        .iter()
        .position(|l| name(l) == call)
        .unwrap_or_else(|| panic!("no {call} in the call log"))
}

/// The log shows the order the backend promises (docs/quanser.md): set-up before any read
/// or write, and the end: 0 V, task stopped and deleted, watchdog stopped, card closed,
/// nothing after; the fake saw no violation.
fn assert_call_order(calls: &[String], task: bool) {
    let violations: Vec<&String> = calls
        .iter()
        .filter(|l| l.starts_with("VIOLATION"))
        .collect();
    assert!(violations.is_empty(), "{violations:?}");
    let mut setup = vec![
        "hil_open",
        "hil_set_encoder_counts",
        "hil_watchdog_set_analog_expiration_state",
        "hil_watchdog_start",
    ];
    if task {
        setup.extend(["hil_task_create_encoder_reader", "hil_task_start"]);
    }
    let at: Vec<usize> = setup.iter().map(|c| first(calls, c)).collect();
    assert!(
        at.windows(2).all(|w| w[0] < w[1]),
        "set-up out of order: {setup:?} at {at:?}"
    );
    let read = if task {
        "hil_task_read_encoder"
    } else {
        "hil_read_encoder"
    };
    let last_setup = *at.last().unwrap();
    assert!(first(calls, read) > last_setup);
    assert!(first(calls, "hil_watchdog_reload") > last_setup);
    assert!(first(calls, "hil_write_analog") > last_setup);
    // the end
    let n = calls.len();
    let tail: Vec<&str> = calls[n - if task { 5 } else { 3 }..]
        .iter()
        .map(|l| name(l))
        .collect();
    let want: &[&str] = if task {
        &[
            "hil_write_analog",
            "hil_task_stop",
            "hil_task_delete",
            "hil_watchdog_stop",
            "hil_close",
        ]
    } else {
        &["hil_write_analog", "hil_watchdog_stop", "hil_close"]
    };
    // between the last write and the stop only the watchdog's state may be asked
    let last_write = calls
        .iter()
        .rposition(|l| name(l) == "hil_write_analog")
        .unwrap();
    assert!(
        calls[last_write].ends_with(" 0.000000,0.000000"),
        "the last write is not 0 V: {}",
        calls[last_write]
    );
    let rest: Vec<&str> = calls[last_write + 1..]
        .iter()
        .map(|l| name(l))
        .filter(|c| *c != "hil_watchdog_is_expired")
        .collect();
    assert_eq!(rest, want[1..], "the end of the log: {tail:?}");
    assert_eq!(calls.iter().filter(|l| name(l) == "hil_open").count(), 1);
}

#[test]
fn a_flight_on_the_fake_card_completes_in_the_promised_call_order() {
    let (dir, code, err, calls) = fly_fake_temp(
        "quanser://q2_usb/0",
        "1.5",
        // a generous watchdog: a loaded machine must not stop this flight
        &["--set", "rig.quanser.watchdog_s=0.25"],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_call_order(&calls, true);
    assert!(calls[0] == "hil_open q2_usb 0", "{}", calls[0]);
    assert!(calls.iter().any(|l| l == "hil_watchdog_start 0.250000"));
    assert!(
        calls
            .iter()
            .any(|l| l.starts_with("hil_task_start 0 1000.000 "))
    );
    let s = json(&dir.path().join("fly/summary.json"));
    assert_eq!(s["complete"], true);
    assert_eq!(s["stop_reason"], "completed");
    assert_eq!(s["rig"], "quanser://q2_usb/0");
    assert_eq!(s["timing"]["pacing"], "rig");
    // every row answered one task sample, and every sample was reloaded
    let rows = s["rows"].as_u64().unwrap();
    let reads = calls
        .iter()
        .filter(|l| name(l) == "hil_task_read_encoder")
        .count() as u64;
    let reloads = calls
        .iter()
        .filter(|l| name(l) == "hil_watchdog_reload")
        .count() as u64;
    assert!(
        rows >= 1500 && reads >= rows && reloads == reads,
        "{rows} {reads} {reloads}"
    );
    // the simulated helicopter was flown, and tracked: angles from counts, mounted at
    // initial.q1
    let rms = s["metrics"]["theta"]["rms"].as_f64().unwrap();
    assert!(rms < 0.1, "pitch rms {rms}");
    let (h, trace) = csv(&dir.path().join("fly/trace.csv"));
    let theta0 = trace[0][col(&h, "theta")];
    assert!((theta0 - 0.01).abs() < 2e-3, "first pitch {theta0}");
    let vmax = trace
        .iter()
        .map(|r| r[col(&h, "qu1")].abs())
        .fold(0.0, f64::max);
    assert!(vmax > 0.1, "the motors were never driven");
    // the channel map in the resolved scenario, angle_at_zero written out
    let toml = std::fs::read_to_string(dir.path().join("fly/scenario.toml")).unwrap();
    assert_names_all(&toml, &["[rig.quanser]", "angle_at_zero = [0.01, 0.01]"]);
}

#[test]
fn a_withheld_reload_expires_the_fake_watchdog_and_stops_the_flight_with_it() {
    let (dir, code, err, calls) = fly_fake_temp(
        "quanser://q2_usb/0",
        "3",
        &[],
        &[("FAKE_HIL_WITHHOLD_RELOAD_AFTER", "300")],
    );
    assert_eq!(code, 3, "{err}");
    let s = json(&dir.path().join("fly/summary.json"));
    assert_eq!(s["stop_reason"], "watchdog", "{s}");
    assert_eq!(s["stop_ramp"], "none");
    assert!(s["refused_rows"].as_u64().unwrap() >= 1);
    // stopped about 50 ms after the 300th sample, not at the end of the 3 s
    let t = s["stopped_at"].as_f64().unwrap();
    assert!((0.3..1.5).contains(&t), "stopped at {t}");
    let expired = first(&calls, "EXPIRED");
    // the backend learned it from the card: a late reload, or a refused write and then
    // hil_watchdog_is_expired
    assert!(
        calls[expired + 1..].iter().any(|l| {
            l.starts_with("hil_watchdog_reload -> 0")
                || l.starts_with("hil_watchdog_is_expired -> 1")
        }),
        "{:?}",
        &calls[expired..]
    );
    assert_call_order(&calls, true);
}

#[test]
fn a_host_paced_flight_reads_on_demand_without_a_task() {
    let (dir, code, err, calls) = fly_fake_temp(
        "quanser://q8_usb/0",
        "1",
        &[
            "--set",
            "rig.quanser.pacing=\"host\"",
            "--set",
            "rig.quanser.watchdog_s=0.25",
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_call_order(&calls, false);
    assert!(!calls.iter().any(|l| l.starts_with("hil_task")));
    let s = json(&dir.path().join("fly/summary.json"));
    assert_eq!(s["stop_reason"], "completed");
    assert_eq!(s["timing"]["pacing"], "host");
}

#[test]
fn a_missing_library_is_bad_input_naming_the_path_and_the_variable() {
    let (dir, missing) = helictl_testkit::temp_path("no-sdk/libhil.so");
    let out = dir.path().join("fly");
    let o = helictl_testkit::helictl_process()
        .args([
            "fly",
            "paper-sim",
            "--rig",
            "quanser://q2_usb/0",
            "--duration",
            "1",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        .env("HELICTL_HIL_LIBRARY", &missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(missing.to_str().unwrap()), "{err}");
    assert!(err.contains("HELICTL_HIL_LIBRARY"), "{err}");
    assert!(!out.exists(), "an output folder was left behind");
}

#[test]
fn a_card_that_does_not_open_fails_with_the_sdks_message_and_leaves_nothing() {
    let (dir, code, err, calls) = fly_fake_temp("quanser://q2_usb/3", "1", &[], &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("fake HIL: the fake card was not found"),
        "{err}"
    );
    assert!(err.contains("quanser://q2_usb/3"), "{err}");
    assert_eq!(calls, ["hil_open q2_usb 3"]);
    assert!(!dir.path().join("fly").exists());
    // a malformed address is bad input
    let (code, err, _) = fly_fake(dir.path(), "quanser://q2_usb", "1", &[], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("CARD_TYPE/ID"), "{err}");
    // the default watchdog (50 ms) is checked against a scenario sampled slower
    let (code, err, _) = fly_fake(
        dir.path(),
        "quanser://q2_usb/0",
        "1",
        &["--set", "sim.sample_period=0.1"],
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("rig.quanser.watchdog_s"), "{err}");
}

#[test]
fn the_sign_and_the_amplifier_gain_of_the_channel_map_are_applied() {
    let fake = [("FAKE_HIL_SIGN", "-1,1"), ("FAKE_HIL_GAIN", "3,3")];
    let (dir, code, err, calls) = fly_fake_temp(
        "quanser://q2_usb/0",
        "1.5",
        &[
            "--controller",
            "pd",
            "--set",
            "rig.quanser.encoder_sign=[-1, 1]",
            "--set",
            "rig.quanser.volts_per_output=[3.0, 3.0]",
            "--set",
            "rig.quanser.watchdog_s=0.25",
        ],
        &fake,
    );
    assert_eq!(code, 0, "{err}");
    assert_call_order(&calls, true);
    let s = json(&dir.path().join("fly/summary.json"));
    let rms = s["metrics"]["theta"]["rms"].as_f64().unwrap();
    assert!(rms < 0.1, "pitch rms {rms}");
    // the card writes V / 3: at most the 24 V limit / 3
    let card: Vec<f64> = calls
        .iter()
        .filter(|l| name(l) == "hil_write_analog")
        .flat_map(|l| {
            let v = l.rsplit(' ').next().unwrap().to_string();
            v.split(',')
                .map(|x| x.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    let max = card.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(
        max > 1.0 && max <= 8.0 + 1e-6,
        "largest card output {max} V"
    );

    // the same card without the sign: pitch feedback has the wrong sign and the
    // supervisor stops the flight
    let (dir, code, err, calls) = fly_fake_temp(
        "quanser://q2_usb/0",
        "3",
        &[
            "--controller",
            "pd",
            "--set",
            "rig.quanser.volts_per_output=[3.0, 3.0]",
        ],
        &fake,
    );
    assert_eq!(code, 3, "{err}");
    let s = json(&dir.path().join("fly/summary.json"));
    let reason = s["stop_reason"].as_str().unwrap();
    assert!(reason.starts_with("safety:"), "{reason}");
    assert_call_order(&calls, true);
}

#[test]
fn a_stalled_process_is_stopped_by_the_cards_watchdog() {
    let (dir, log) = helictl_testkit::temp_path("hil.log");
    let out = dir.path().join("fly");
    let mut child = fake_card(
        fly_command(
            &[
                "paper-sim",
                "--rig",
                "quanser://q2_usb/0",
                "--duration",
                "5",
            ],
            &out,
        ),
        &log,
    )
    .stderr(std::process::Stdio::null())
    .spawn()
    .unwrap();
    // flying (the recorder's first summary is there), then frozen for 4 watchdog timeouts
    let t0 = std::time::Instant::now();
    while !out.join("trace.csv").exists() {
        assert!(t0.elapsed().as_secs() < 10, "the flight never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    signal(&child, libc::SIGSTOP);
    std::thread::sleep(std::time::Duration::from_millis(200));
    signal(&child, libc::SIGCONT);
    let code = wait_for(&mut child, "the stalled flight did not end");
    assert_eq!(code, Some(3));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "watchdog", "{s}");
    let calls = read_log(&log, true);
    first(&calls, "EXPIRED");
    assert_call_order(&calls, true);
}
