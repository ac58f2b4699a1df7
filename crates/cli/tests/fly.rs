//! `helictl fly` against `helictl rig serve` and the in-process rig, on loopback only.
//! Every flight lasts a few seconds and every process is stopped by the test (or by itself);
//! the bounds are loose enough to hold on a loaded two-core machine.

mod common;

use std::net::UdpSocket;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use common::*;
use helictl_testkit::temp_fixture;

fn rms_after(p: &Path, t0: f64) -> f64 {
    let (h, rows) = csv(p);
    let (t, a, b) = (col(&h, "t"), col(&h, "z11"), col(&h, "z12"));
    let sel: Vec<&Vec<f64>> = rows.iter().filter(|r| r[t] >= t0).collect();
    (sel.iter().map(|r| r[a] * r[a] + r[b] * r[b]).sum::<f64>() / sel.len() as f64).sqrt()
}

#[test]
fn a_flight_against_the_virtual_rig_tracks_like_the_offline_run() {
    let dir = tempfile::tempdir().unwrap();
    let (rig_log, out, off) = (
        dir.path().join("rig"),
        dir.path().join("fly"),
        dir.path().join("off"),
    );
    let serve = Serve::start("paper-sim", &rig_log, &[]);
    let (code, err) = fly_paper_sim(&serve.rig(), "3", &out, &[]);
    assert_eq!(code, 0, "{err}");
    serve.stop();

    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "completed");
    let (h, rows) = csv(&out.join("trace.csv"));
    assert_eq!(rows.len() as u64, s["rows"].as_u64().unwrap());
    // One row per sample flown: the times are whole sample periods, increasing; the
    // periods the loop never saw (superseded or lost measurements) are the gaps, and the
    // timing section counts them (plus any between arming and the first controlled row).
    // Most periods are flown; on a loaded two-core machine (this test's neighbours build and
    // fly too) a quarter can be superseded, and every one of them is a counted gap below.
    let controlled = s["controlled_rows"].as_u64().unwrap() as usize;
    assert!(controlled >= 2000, "{controlled} rows of 3000");
    let t = col(&h, "t");
    let k: Vec<i64> = rows.iter().map(|r| (r[t] / 1e-3).round() as i64).collect();
    assert!(
        rows.iter()
            .zip(&k)
            .all(|(r, k)| (r[t] - *k as f64 * 1e-3).abs() < 1e-9)
    );
    assert!(k.windows(2).all(|w| w[1] > w[0]), "time increases");
    let gaps: i64 = k.windows(2).map(|w| w[1] - w[0] - 1).sum();
    let missed = s["timing"]["missed_periods"].as_i64().unwrap();
    // Periods lost while arming (a round trip and the supervisor's checks before the first
    // row) are counted apart: they leave no gap in the trace. The rest are the gaps.
    let arming = s["timing"]["arming_missed_periods"].as_i64().unwrap();
    assert_eq!(missed, gaps + arming, "{gaps} gaps, {arming} while arming");
    // The controlled part is the scenario's 3 s: its last row before 3 s, the ramp from 3 s.
    assert!(
        k[controlled - 1] < 3000 && k[controlled] >= 3000,
        "{} {}",
        k[controlled - 1],
        k[controlled]
    );

    // The offline run of the same controller through the same encoder model.
    let st = helictl_testkit::helictl_process()
        .args([
            "run",
            "paper-sim",
            "-q",
            "--set",
            "sensor.kind=encoder",
            "--set",
            "sim.duration=3",
            "--out",
        ])
        .arg(&off)
        .status()
        .unwrap();
    assert!(st.success());
    let (e_fly, e_off) = (
        rms_after(&out.join("trace.csv"), 1.0),
        rms_after(&off.join("trace.csv"), 1.0),
    );
    assert!(
        e_fly < 3.0 * e_off + 2e-3,
        "flight RMS {e_fly} vs offline {e_off}"
    );

    // Timing and network sections, consistent with each other and with the rig's log.
    let timing = &s["timing"];
    assert_eq!(timing["pacing"], "rig");
    assert_eq!(timing["steps"].as_u64().unwrap(), rows.len() as u64);
    let lat = &timing["lateness_ns"];
    assert!(lat["p50"].as_u64().unwrap() <= lat["p99"].as_u64().unwrap());
    assert!(lat["p99"].as_u64().unwrap() <= lat["max"].as_u64().unwrap());
    let net = &s["network"];
    let received = net["received"].as_u64().unwrap();
    assert!(received >= rows.len() as u64, "every row had a measurement");
    assert!(
        net["sent"].as_u64().unwrap() >= rows.len() as u64,
        "every row sent a command"
    );
    assert_eq!(net["malformed"], 0);
    let rig = json(&rig_log.join("rig-summary.json"));
    let rig_sent = rig["measurements_sent"].as_u64().unwrap();
    assert!(received + net["lost"].as_u64().unwrap() <= rig_sent);
    assert!(net["rtt_ns"]["count"].as_u64().unwrap() > 0);
    assert_eq!(rig["watchdog_expiries"], 0);
}

#[test]
fn loss_is_counted_near_its_injected_rate_and_delay_makes_commands_late() {
    let (dir, rig_log, out) = rig_and_flight();
    let (code, err) = fly_served(&rig_log, &["--loss", "0.15", "--seed", "3"], "3", &out);
    assert_eq!(code, 0, "{err}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "completed");
    let rate = s["network"]["loss_rate"].as_f64().unwrap();
    assert!((rate - 0.15).abs() < 0.05, "loss rate {rate}");
    assert!(s["metrics"]["theta"]["rms"].as_f64().unwrap() < 0.05);
    assert!(s["metrics"]["psi"]["rms"].as_f64().unwrap() < 0.05);

    // 3 ms each way at a 1 ms period: every command answers a measurement that is no
    // longer the newest when it arrives.
    let (rig_log, out) = (dir.path().join("rig-d"), dir.path().join("fly-d"));
    let s = fly_served_summary(&rig_log, &["--delay-ms", "3"], "1", &out);
    let late = s["network"]["late"].as_u64().unwrap();
    let rig = json(&rig_log.join("rig-summary.json"));
    let applied = rig["commands_applied"].as_u64().unwrap();
    assert!(
        late as f64 >= 0.9 * (applied - 1) as f64,
        "{late} late of {applied}"
    );
    assert!(s["network"]["rtt_ns"]["p50"].as_u64().unwrap() >= 6_000_000);
}

#[test]
fn a_killed_controller_leaves_the_rig_at_zero_volts_within_the_watchdog_time() {
    let (_dir, rig_log, out) = rig_and_flight();
    let serve = Serve::start("paper-sim", &rig_log, &["--watchdog-ms", "50"]);
    let mut child = spawn_fly(
        &[
            "paper-sim",
            "--controller",
            "finite-time",
            "--rig",
            &serve.rig(),
        ],
        &out,
        Stdio::null(),
    );
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap();
    child.wait().unwrap();
    std::thread::sleep(Duration::from_millis(400));
    serve.stop();

    let (_, cmds) = csv(&rig_log.join("commands.csv"));
    assert!(
        cmds.len() > 500,
        "the controller drove the rig before it died"
    );
    let last_cmd_t = cmds.last().unwrap()[3];
    let (h, rows) = csv(&rig_log.join("rig.csv"));
    let (t, v1, v2) = (col(&h, "t"), col(&h, "v1"), col(&h, "v2"));
    let after: Vec<&Vec<f64>> = rows.iter().filter(|r| r[t] > last_cmd_t).collect();
    assert!(!after.is_empty());
    // The first sample after 50 ms without a command is at 0 V, and every later one.
    let by = last_cmd_t + 0.050 + 0.0015;
    let zero_from = after
        .iter()
        .find(|r| r[v1] == 0.0 && r[v2] == 0.0)
        .map(|r| r[t])
        .expect("the outputs went to 0 V");
    assert!(
        zero_from <= by,
        "0 V at {zero_from}, last command at {last_cmd_t}"
    );
    assert!(
        after
            .iter()
            .filter(|r| r[t] >= zero_from)
            .all(|r| r[v1] == 0.0 && r[v2] == 0.0)
    );
    let events = std::fs::read_to_string(rig_log.join("events.jsonl")).unwrap();
    assert!(events.contains("\"watchdog\""), "{events}");
}

/// Under a decaying funnel the flight records c(t) as the offline run does, to the bit:
/// the command's own value while the controller runs (`Command::c`), the constraint's in the
/// ramp after it, where no command is computed.
#[test]
fn a_flights_funnel_column_is_the_offline_runs_at_every_row() {
    let dir = tempfile::tempdir().unwrap();
    let (out, off) = (dir.path().join("fly"), dir.path().join("off"));
    let funnel = ["--set", "constraint.k=0.5", "--set", "constraint.rho=1.0"];
    let mut args = vec!["paper-sim", "--rig", "sim", "--duration", "1", "--out"];
    args.push(out.to_str().unwrap());
    args.extend(funnel);
    let (code, err) = fly(&args);
    assert_eq!(code, 0, "{err}");
    let st = helictl_testkit::helictl_process()
        .args(["run", "paper-sim", "-q", "--set", "sim.duration=2"])
        .args(funnel)
        .arg("--out")
        .arg(&off)
        .status()
        .unwrap();
    assert!(st.success());
    // t and c as written (shortest round-trip): equal text is equal bits
    let t_and_c = |p: &Path| -> Vec<(String, String)> {
        let text = std::fs::read_to_string(p.join("trace.csv")).unwrap();
        let mut lines = text.lines();
        let h: Vec<&str> = lines.next().unwrap().split(',').collect();
        let (t, c) = (
            h.iter().position(|n| *n == "t").unwrap(),
            h.iter().position(|n| *n == "c").unwrap(),
        );
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[t].to_string(), f[c].to_string())
            })
            .collect()
    };
    let offline: std::collections::HashMap<String, String> = t_and_c(&off).into_iter().collect();
    let flown = t_and_c(&out);
    let controlled = json(&out.join("summary.json"))["controlled_rows"]
        .as_u64()
        .unwrap() as usize;
    assert!(
        controlled >= 500 && flown.len() > controlled,
        "{controlled}"
    );
    for (k, (t, c)) in flown.iter().enumerate() {
        assert_eq!(
            offline.get(t),
            Some(c),
            "row {k} (controlled: {})",
            k < controlled
        );
    }
    // the funnel did narrow over the flight
    let c0: f64 = flown[0].1.parse().unwrap();
    let c1: f64 = flown.last().unwrap().1.parse().unwrap();
    assert!(c0 == 0.52 && c1 < 0.35, "{c0} {c1}");
}

#[test]
fn sigint_ramps_the_voltages_to_zero_and_exits_3_with_every_row_complete() {
    let (_dir, out, mut child) = spawn_sim_flight("20", Stdio::piped());
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, libc::SIGINT);
    assert_eq!(wait_for(&mut child, "fly did not stop on SIGINT"), Some(3));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "interrupted");
    assert_eq!(s["complete"], false);
    let (h, rows) = csv(&out.join("trace.csv"));
    let (q1, q2) = (col(&h, "qu1"), col(&h, "qu2"));
    let controlled = s["controlled_rows"].as_u64().unwrap() as usize;
    assert!(controlled < 19_000 && controlled > 100, "{controlled}");
    let ramp = &rows[controlled..];
    // 200 ms at 1 kHz, every step no larger in magnitude than the one before, ending at 0 V.
    assert_eq!(ramp.len(), 200);
    for w in ramp.windows(2) {
        assert!(
            w[1][q1].abs() <= w[0][q1].abs() && w[1][q2].abs() <= w[0][q2].abs(),
            "{w:?}"
        );
    }
    let last = ramp.last().unwrap();
    assert_eq!((last[q1], last[q2]), (0.0, 0.0));
}

#[test]
fn an_open_loop_climb_trips_the_pitch_limit() {
    let (dir, scenario) = temp_fixture("climb.toml");
    let out = dir.path().join("fly");
    let (code, err) = fly(&[
        scenario.to_str().unwrap(),
        "--rig",
        "sim",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{err}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "safety:pitch");
    let (h, rows) = csv(&out.join("trace.csv"));
    let (th, q1) = (col(&h, "theta"), col(&h, "qu1"));
    let controlled = s["controlled_rows"].as_u64().unwrap() as usize;
    // The row that tripped is the first measured above the 0.6 rad limit.
    assert!(rows[controlled][th] > 0.6);
    assert!(rows[..controlled].iter().all(|r| r[th] <= 0.6));
    assert_eq!(rows.last().unwrap()[q1], 0.0);
}

#[test]
fn a_rig_flooded_with_garbage_keeps_serving_the_controller() {
    let (_dir, rig_log, out) = rig_and_flight();
    let serve = Serve::start("paper-sim", &rig_log, &[]);
    let addr = serve.addr.clone();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut x: u64 = 0x9e3779b97f4a7c15;
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                // Random lengths and bytes, and the magic with garbage after it.
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let n = (x % 100) as usize;
                let mut buf: Vec<u8> = (0..n).map(|i| (x >> (i % 8 * 8)) as u8).collect();
                if sent.is_multiple_of(3) && n > 6 {
                    buf[..6].copy_from_slice(b"HLCT\x01\x04");
                }
                let _ = sock.send_to(&buf, &addr);
                sent += 1;
                if sent.is_multiple_of(20) {
                    std::thread::sleep(Duration::from_micros(500));
                }
            }
            sent
        })
    };
    let (code, err) = fly_finite_time(&serve.rig(), "2", &out, &[]);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = flood.join().unwrap();
    serve.stop();
    assert_eq!(code, 0, "{err}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "completed");
    assert!(s["metrics"]["theta"]["rms"].as_f64().unwrap() < 0.05);
    let rig = json(&rig_log.join("rig-summary.json"));
    let dropped = rig["malformed"].as_u64().unwrap() + rig["foreign"].as_u64().unwrap();
    assert!(
        sent > 1000 && dropped > 1000,
        "{sent} sent, {dropped} dropped"
    );
    assert_eq!(rig["watchdog_expiries"], 0);
}

#[test]
fn the_level_channel_moves_fewer_bytes_and_the_rig_applies_the_quantized_voltages_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let mut payload = Vec::new();
    for channel in ["levels", "float"] {
        let (rig_log, out) = (
            dir.path().join(format!("rig-{channel}")),
            dir.path().join(channel),
        );
        let serve = Serve::start("paper-sim", &rig_log, &[]);
        let (code, err) = fly_paper_sim(&serve.rig(), "2", &out, &["--channel", channel]);
        serve.stop();
        assert_eq!(code, 0, "{err}");
        let s = json(&out.join("summary.json"));
        assert_eq!(s["channel"], channel);
        payload.push(s["network"]["payload_bytes_per_s"]["tx"].as_f64().unwrap());
        // The rig applied, command by command, the controller's quantized voltages
        // (loopback without faults keeps their order).
        assert_applied_equals_controller(&rig_log, &out);
    }
    assert!(
        payload[0] < payload[1] / 3.0,
        "levels {} B/s vs float {} B/s",
        payload[0],
        payload[1]
    );
}

#[test]
fn bad_flags_exit_2_before_touching_a_rig() {
    let (_dir, out) = helictl_testkit::temp_path("x");
    for args in [
        vec!["paper-sim", "--rig", "tcp://nowhere"],
        vec!["paper-sim", "--rig", "udp://not an address"],
        vec!["paper-sim", "--rig", "sim", "--duration", "-1"],
        vec![
            "paper-sim",
            "--rig",
            "sim",
            "--channel",
            "levels",
            "--set",
            "quantizer.kind=none",
        ],
        vec![
            "paper-sim",
            "--rig",
            "sim",
            "--set",
            "safety.pitch_limit=[1.0, -1.0]",
        ],
    ] {
        let mut a = args.clone();
        a.extend(["--out", out.to_str().unwrap()]);
        let (code, err) = fly(&a);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("error:"), "{err}");
    }
    let open = ["rig", "serve", "paper-sim", "--listen", "0.0.0.0:0", "-q"];
    let err = helictl_testkit::helictl_exits(2, open);
    assert!(err.contains("--insecure"), "{err}");
}

#[test]
fn reordered_datagrams_are_dropped_as_stale_and_never_applied() {
    // ±1.5 ms of jitter at a 1 ms period reorders datagrams in both directions.
    let jitter = ["--delay-ms", "1.5", "--jitter-ms", "1.5", "--seed", "5"];
    let (_dir, rig_log, out, s) = fly_served_temp(&jitter, "1.5");
    let rig = json(&rig_log.join("rig-summary.json"));
    // A measurement older than the newest taken is dropped here as `reordered` (it was
    // counted lost when the newer one came, and is not any more) or, if it was not, as
    // `stale`; a command older than the newest applied is `stale` at the rig. (`stale` alone
    // here was 0 in one flight of six: its reordered measurements were all `reordered`.)
    let net = &s["network"];
    let fly_dropped = net["reordered"].as_u64().unwrap() + net["stale"].as_u64().unwrap();
    let rig_stale = rig["stale"].as_u64().unwrap();
    assert!(
        fly_dropped > 0 && rig_stale > 0,
        "dropped as out of order: {fly_dropped} here, {rig_stale} at the rig"
    );
    // The rig applied commands in strictly increasing sequence order only.
    let (h, cmds) = csv(&rig_log.join("commands.csv"));
    let seq = col(&h, "seq");
    assert!(cmds.windows(2).all(|w| w[1][seq] > w[0][seq]));
    // And the controller used measurements in strictly increasing sample order.
    let (h, rows) = csv(&out.join("trace.csv"));
    let t = col(&h, "t");
    assert!(rows.windows(2).all(|w| w[1][t] > w[0][t]));
}
