//! `helictl fly --live`: its flags refused as bad input before anything flies (no folder
//! left), and a flight's stream read during the flight by tungstenite's client, every value
//! equal to trace.csv. Loopback only; every wait bounded; the flight stops by itself.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::Stdio;
use std::time::Duration;

use helictl_testkit::cmd::helictl_process;
use helictl_testkit::read::{json, trace_csv};
use helictl_testkit::{helictl_exits, path_arg};
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

fn refused(args: &[&str], names: &str) {
    let (_tmp, out) = helictl_testkit::temp_path("fly");
    let flight = [
        "fly",
        "paper-exp",
        "--rig",
        "sim",
        "--duration",
        "0.5",
        "-q",
    ];
    let err = helictl_exits(2, [&flight[..], args, &["--out", path_arg(&out)]].concat());
    assert!(err.contains(names), "{args:?}: {err}");
    assert!(!out.exists(), "{args:?} left {}", out.display());
}

#[test]
fn bad_live_flags_are_bad_input_named_before_anything_flies() {
    for rate in ["0", "-5", "nan", "inf"] {
        refused(
            &["--live", "127.0.0.1:0", "--live-rate", rate],
            "--live-rate",
        );
    }
    refused(&["--live", "192.0.2.1:8765"], "--live 192.0.2.1:8765");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    refused(&["--live", &addr], &format!("--live {addr}"));
}

/// Spawns a flight with `--live` on a free port; returns it and the stream's address.
fn fly_live(out: &std::path::Path) -> (std::process::Child, String) {
    let mut child = helictl_process()
        .args([
            "fly",
            "paper-exp",
            "--controller",
            "proposed",
            "--rig",
            "sim",
        ])
        .args([
            "--duration",
            "3",
            "--live",
            "127.0.0.1:0",
            "--live-rate",
            "1000",
            "-q",
        ])
        .arg("--out")
        .arg(out)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(i) = line.find("ws://") {
                let addr: String = line[i + 5..].split_whitespace().next().unwrap().into();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the flight prints the stream's address");
    (child, addr)
}

#[test]
fn a_viewer_subscribed_during_a_flight_gets_the_traces_values_bit_for_bit() {
    let (_tmp, out) = helictl_testkit::temp_path("fly");
    let (mut child, addr) = fly_live(&out);
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let stream = TcpStream::connect(&addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let (mut ws, _) = tungstenite::client(req, stream).unwrap();
    let mut channels = Vec::new();
    let mut frames = Vec::new();
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == "advertise" {
                    channels = v["channels"].as_array().unwrap().clone();
                    let subs: Vec<_> = channels
                        .iter()
                        .enumerate()
                        .map(|(i, c)| serde_json::json!({"id": i, "channelId": c["id"]}))
                        .collect();
                    let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(Message::text(m.to_string())).unwrap();
                }
            }
            Ok(Message::Binary(b)) => frames.push(b),
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    assert!(child.wait().unwrap().success());
    let trace = trace_csv(&out.join("trace.csv"));
    let by_ns: std::collections::HashMap<u64, usize> = trace
        .samples
        .iter()
        .enumerate()
        .map(|(k, s)| ((s.t * 1e9).round() as u64, k))
        .collect();
    let names: Vec<&str> = helictl_control::trace::TRACE_HEADER
        .iter()
        .chain(helictl_control::trace::DIAGNOSTIC_HEADER.iter())
        .copied()
        .collect();
    assert_eq!(channels.len(), 9);
    assert!(frames.len() >= 9 * 500, "{} frames", frames.len());
    let info_names = helictl_rig::runtime::INFO_HEADER;
    for b in &frames {
        assert_eq!(b[0], 1);
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as usize;
        let ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let k = by_ns[&ns];
        let cols = trace.samples[k].columns();
        let msg: serde_json::Map<String, serde_json::Value> =
            serde_json::from_slice(&b[13..]).unwrap();
        assert!(msg.len() >= 2, "{} {msg:?}", channels[sub]["topic"]);
        assert_eq!(msg["t"].as_f64().map(f64::to_bits), Some(cols[0].to_bits()));
        if sub >= 6 {
            // the supervisor, timing and network: whole numbers the trace does not hold
            for (name, v) in msg.iter().filter(|(n, _)| *n != "t") {
                assert!(info_names.contains(&name.as_str()), "{name}");
                assert!(
                    v.as_f64().is_some_and(|x| x >= 0.0 && x.fract() == 0.0),
                    "{name}: {v}"
                );
            }
            continue;
        }
        for (name, v) in &msg {
            let i = names.iter().position(|n| n == name).unwrap();
            let x = v.as_f64().unwrap_or(f64::NAN);
            assert!(
                x.to_bits() == cols[i].to_bits() || (x.is_nan() && cols[i].is_nan()),
                "{}: row {k}, {name}: {x} vs {}",
                channels[sub]["topic"],
                cols[i]
            );
        }
    }
    let live = &json(&out.join("summary.json"))["live"];
    assert_eq!(live["every"], 1);
    assert_eq!(live["clients_connected"], 1);
    assert_eq!(live["messages_sent"].as_u64(), Some(frames.len() as u64));
    assert_eq!(live["messages_dropped"], 0);
}
