//! A flight's record tells the truth however the flight ends: written as it flies, the true
//! stop reason, what the rig applied, loss counted as loss, one writer per folder, and a rig
//! that a restarted controller can arm at once. On loopback only; bounds loose enough for a
//! loaded two-core machine.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::*;

#[test]
fn a_stalled_controller_stops_on_the_rigs_watchdog_and_claims_no_refused_voltage() {
    let (_dir, rig_log, out) = rig_and_flight();
    let serve = Serve::start("paper-sim", &rig_log, &["--watchdog-ms", "50"]);
    let mut child = spawn_finite_time(&serve.rig(), "6", &out);
    wait_rows(&out, 1000);
    signal(&child, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(200));
    signal(&child, libc::SIGCONT);
    let code = wait_for(&mut child, "fly did not end after the stall");
    serve.stop();
    assert_eq!(code, Some(3));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "watchdog", "{s}");
    assert_eq!(s["stop_ramp"], "none", "{s}");
    // every row after the watchdog is marked refused, and claims the 0 V the rig held
    let (h, rows) = csv(&out.join("trace.csv"));
    let (refused, v1, v2) = (col(&h, "refused"), col(&h, "qu1"), col(&h, "qu2"));
    let marked: Vec<&Vec<f64>> = rows.iter().filter(|r| r[refused] == 1.0).collect();
    assert!(!marked.is_empty());
    assert!(marked.iter().all(|r| r[v1] == 0.0 && r[v2] == 0.0));
    assert_eq!(s["refused_rows"].as_u64().unwrap() as usize, marked.len());
    // no ramp of refused commands: a handful of rows after the stop at most
    let rig = json(&rig_log.join("rig-summary.json"));
    assert!(rig["unarmed"].as_u64().unwrap() < 20, "{rig}");
}

#[test]
fn a_flight_killed_mid_air_leaves_a_trace_to_within_0_2_s_and_says_it_did_not_finish() {
    let (dir, rig_log, out) = rig_and_flight();
    let serve = Serve::start("paper-sim", &rig_log, &[]);
    let mut child = spawn_finite_time(&serve.rig(), "10", &out);
    wait_rows(&out, 1500);
    child.kill().unwrap();
    child.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    serve.stop();
    // the rig's last applied command was the controller's last act
    let (h, cmds) = csv(&rig_log.join("commands.csv"));
    let (hr, rig_rows) = csv(&rig_log.join("rig.csv"));
    let last_cmd = cmds.last().unwrap()[col(&h, "t")];
    let (h, rows) = csv(&out.join("trace.csv"));
    // the trace's time starts at its first row, a few samples into the session
    let first_rig_t = rig_rows
        .iter()
        .find(|r| r[col(&hr, "armed")] == 1.0)
        .map_or(0.0, |r| r[col(&hr, "t")]);
    let last = rows.last().unwrap()[col(&h, "t")] + first_rig_t;
    assert!(
        last >= last_cmd - 0.2,
        "trace ends at {last} s, the last command at {last_cmd} s"
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false);
    assert_eq!(s["stop_reason"], "unknown");
    // readable by plot and metrics-like readers
    let png = dir.path().join("p.png");
    let st = helictl_testkit::helictl()
        .arg("plot")
        .arg(out.join("trace.csv"))
        .arg("--out")
        .arg(&png)
        .arg("-q")
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(0), "{st:?}");
}

#[test]
fn delay_and_jitter_without_loss_lose_nothing() {
    let faults = ["--delay-ms", "2", "--jitter-ms", "1", "--seed", "4"];
    let (_dir, rig_log, _out, s) = fly_served_temp(&faults, "2");
    let n = &s["network"];
    assert_eq!(n["lost"], 0, "{n}");
    assert_eq!(n["loss_rate"], 0.0, "{n}");
    assert!(n["reordered"].as_u64().unwrap() > 0, "{n}");
    // the rig applied the flight's commands: it armed though jitter may let the next
    // command overtake the arming 0 V (a flight that sent its 0 V once then had every
    // command refused as unarmed)
    let rig = json(&rig_log.join("rig-summary.json"));
    let (applied, sent) = (
        rig["commands_applied"].as_u64().unwrap(),
        n["sent"].as_u64().unwrap(),
    );
    assert!(
        applied * 10 > sent * 8,
        "{applied} of {sent} commands applied: {rig}"
    );
    assert_eq!(rig["unarmed"], 0, "{rig}");
}

#[test]
fn a_controller_restarted_right_after_a_crash_takes_the_rig_over() {
    let (dir, rig_log) = helictl_testkit::temp_path("rig");
    let serve = Serve::start("paper-sim", &rig_log, &["--watchdog-ms", "50"]);
    let first = dir.path().join("first");
    let mut child = spawn_finite_time(&serve.rig(), "10", &first);
    wait_rows(&first, 500);
    child.kill().unwrap();
    child.wait().unwrap();
    let (code, err) = fly_finite_time(&serve.rig(), "0.5", &dir.path().join("second"), &[]);
    serve.stop();
    assert_eq!(code, 0, "{err}");
    // taken over once the watchdog expired, not after the second a silent session lasts
    let events = std::fs::read_to_string(rig_log.join("events.jsonl")).unwrap();
    assert!(events.contains("\"taken-over\""), "{events}");
}

#[test]
fn a_clean_flight_shows_nothing_foreign_on_the_rig() {
    let (_dir, rig_log, out) = rig_and_flight();
    let (code, err) = fly_served(&rig_log, &[], "0.5", &out);
    assert_eq!(code, 0, "{err}");
    let rig = json(&rig_log.join("rig-summary.json"));
    assert_eq!(rig["foreign"], 0, "{rig}");
    assert_eq!(rig["bye_repeats"], 2, "{rig}");
}

#[test]
fn two_writers_into_one_folder_the_second_exits_2_naming_the_first() {
    let (_dir, out, mut first) = spawn_sim_flight("3", Stdio::null());
    wait_rows(&out, 10);
    let second = helictl_testkit::helictl()
        .args([
            "run",
            "paper-sim",
            "--set",
            "sim.duration=0.1",
            "-q",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("pid {}", first.id())), "{err}");
    assert_eq!(
        wait_for(&mut first, "the first flight did not end"),
        Some(0)
    );
    // the folder holds a flight now: another is refused unless --force
    let short = |force: &'static [&'static str]| {
        let mut args = vec!["paper-sim", "--rig", "sim", "--duration", "0.1"];
        args.extend_from_slice(force);
        args.extend(["--out", out.to_str().unwrap()]);
        fly(&args)
    };
    let (code, err) = short(&[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--force"), "{err}");
    let (code, err) = short(&["--force"]);
    assert_eq!(code, 0, "{err}");
    // a lock left by a dead process is taken over
    std::fs::write(out.join(".helictl.lock"), "4000000000\n").unwrap();
    let (code, err) = short(&["--force"]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.join(".helictl.lock").exists());
}

#[test]
fn bad_rig_addresses_and_durations_exit_2_and_a_failed_start_leaves_no_folder() {
    let (_dir, out) = helictl_testkit::temp_path("never");
    let o = out.to_str().unwrap();
    let (code, err) = fly(&["paper-sim", "--rig", "udp://nohost.invalid:1", "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("does not resolve"), "{err}");
    let (code, err) = fly(&["paper-sim", "--rig", "udp://127.0.0.1:0", "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("port 0"), "{err}");
    let (code, err) = fly(&["paper-sim", "--rig", "sim", "--duration", "-1", "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("out of range"), "{err}");
    // nobody listens there: no answer, exit 1, and no folder
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = format!("udp://{}", sock.local_addr().unwrap());
    drop(sock);
    let (code, err) = fly(&["paper-sim", "--rig", &addr, "--out", o]);
    assert_eq!(code, 1, "{err}");
    assert!(!out.exists(), "{err}");
}

/// With the supervisor offline (`run --supervisor`), a flight without faults or missed
/// samples (`--rig sim:lockstep`: the same plant, integrator and encoder, one period per
/// sample) is the offline run: every command, reference and diagnostic column equal to the
/// bit, and the supervisor's counts of what it changed the same. (The state columns differ by
/// design: a flight records what it measured, an offline run the true state.)
#[test]
fn a_lockstep_flight_equals_the_offline_run_through_the_same_supervisor() {
    let dir = tempfile::tempdir().unwrap();
    let (flight, offline) = (dir.path().join("fly"), dir.path().join("run"));
    let (code, err) = fly(&[
        "paper-exp",
        "--controller",
        "proposed",
        "--rig",
        "sim:lockstep",
        "--duration",
        "2",
        "--out",
        flight.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let o = helictl_testkit::helictl()
        .args([
            "run",
            "paper-exp",
            "--controller",
            "proposed",
            "--supervisor",
            "-q",
        ])
        .args([
            "--set",
            "sensor.kind=encoder",
            "--set",
            "sim.duration=2",
            "--out",
        ])
        .arg(&offline)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (fs, os) = (
        json(&flight.join("summary.json")),
        json(&offline.join("summary.json")),
    );
    assert_eq!(fs["stop_reason"], "completed", "{fs}");
    assert_eq!(fs["timing"]["missed_periods"], 0, "{fs}");
    let n = fs["controlled_rows"].as_u64().unwrap() as usize;
    let (fh, frows) = csv(&flight.join("trace.csv"));
    let (oh, orows) = csv(&offline.join("trace.csv"));
    assert_eq!(n, orows.len(), "controlled rows against offline samples");
    let same = [
        "t",
        "theta_d",
        "psi_d",
        "c",
        "u1",
        "u2",
        "qu1",
        "qu2",
        "theta_hat_norm",
        "delta_hat",
    ];
    for name in same {
        let (fc, oc) = (col(&fh, name), col(&oh, name));
        for (k, (f, o)) in frows[..n].iter().zip(&orows).enumerate() {
            assert!(
                f[fc].to_bits() == o[oc].to_bits() || (f[fc].is_nan() && o[oc].is_nan()),
                "{name} at row {k}: flight {} offline {}",
                f[fc],
                o[oc]
            );
        }
    }
    // the supervisor shaped the commands, the same way in both
    assert!(os["supervisor"]["samples"].as_u64().unwrap() > 0, "{os}");
    assert_eq!(fs["supervisor"], os["supervisor"]);
}
