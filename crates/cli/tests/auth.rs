//! Signed datagrams, peer pinning and replay protection between `helictl fly` and `helictl
//! rig serve`, on loopback only, each flight a couple of seconds.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Stdio;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use common::*;
use helictl_testkit::path_arg;

fn start(out: &Path, extra: &[&str]) -> Serve {
    Serve::start("paper-sim", out, extra)
}

fn flight(rig: &str, out: &Path, extra: &[&str]) -> (i32, String) {
    fly_finite_time(rig, "1.5", out, extra)
}

/// A flight signed with `key` against `rig` into `out` beside `adversary`, a thread that
/// sends datagrams of its own until `stop` is set: set and joined when the flight ends.
/// The flight's exit code and stderr.
fn fly_beside(
    rig: &str,
    out: &Path,
    key: &Path,
    stop: &AtomicBool,
    adversary: std::thread::JoinHandle<()>,
) -> (i32, String) {
    let flown = flight(rig, out, &["--key", path_arg(key)]);
    stop.store(true, Ordering::Relaxed);
    adversary.join().unwrap();
    flown
}

fn keygen(path: &Path) {
    let st = helictl_testkit::helictl_process()
        .args(["rig", "keygen", "-q"])
        .arg(path)
        .status()
        .unwrap();
    assert!(st.success());
    let mode = std::fs::metadata(path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
}

/// A fresh temporary folder (removed when dropped) with a key made by `helictl rig keygen`
/// in it, `rig.key`: the folder and the key's path.
fn temp_key() -> (helictl_testkit::files::TempDir, std::path::PathBuf) {
    let dir = helictl_testkit::temp_dir();
    let key = dir.path().join("rig.key");
    keygen(&key);
    (dir, key)
}

#[test]
fn a_signed_flight_completes_and_a_second_sender_is_never_applied() {
    let (dir, key) = temp_key();
    let (rig_log, out) = (dir.path().join("rig"), dir.path().join("fly"));
    let serve = start(&rig_log, &["--key", key.to_str().unwrap()]);
    // A second socket sends well-formed commands: unsigned and signed with the shared key,
    // with plausible session ids and rising sequence numbers.
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let intruder = {
        let (stop, sent, addr) = (stop.clone(), sent.clone(), serve.addr.clone());
        let key_hex = std::fs::read_to_string(&key).unwrap();
        std::thread::spawn(move || {
            let mut k = [0u8; 32];
            for (i, b) in k.iter_mut().enumerate() {
                *b = u8::from_str_radix(&key_hex.trim()[2 * i..2 * i + 2], 16).unwrap();
            }
            let key = helictl_rig::protocol::Key::new(k);
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut seq = 1_000_000;
            while !stop.load(Ordering::Relaxed) {
                for session in 1..4 {
                    seq += 1;
                    let d = helictl_rig::protocol::Datagram {
                        header: helictl_rig::protocol::Header {
                            session,
                            seq,
                            answers: 0,
                            send_time_ns: 0,
                        },
                        body: helictl_rig::protocol::Body::Command(
                            helictl_rig::protocol::Command::Float([24.0, -24.0]),
                        ),
                    };
                    let mut buf = [0u8; helictl_rig::protocol::MAX_LEN];
                    let n = if seq.is_multiple_of(2) {
                        helictl_rig::protocol::encode(&d, &mut buf)
                    } else {
                        helictl_rig::protocol::encode_signed(&d, &key, &[], &mut buf)
                    };
                    let _ = sock.send_to(&buf[..n], &addr);
                    sent.fetch_add(1, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_micros(700));
            }
        })
    };
    let (code, err) = fly_beside(
        &format!("udp://{}", serve.addr),
        &out,
        &key,
        &stop,
        intruder,
    );
    serve.stop();
    assert_eq!(code, 0, "{err}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "completed");
    assert_eq!(s["network"]["bad_tag"], 0);
    let rig = json(&rig_log.join("rig-summary.json"));
    let intruded = sent.load(Ordering::Relaxed);
    assert!(intruded > 500);
    assert!(
        rig["foreign"].as_u64().unwrap() >= intruded,
        "{rig} vs {intruded} sent"
    );
    assert_applied_equals_controller(&rig_log, &out);
    // The key never appears in anything written.
    let key_text = std::fs::read_to_string(&key).unwrap();
    for f in ["summary.json", "trace.csv", "scenario.toml"] {
        assert!(
            !std::fs::read_to_string(out.join(f))
                .unwrap()
                .contains(key_text.trim())
        );
    }
    for f in ["events.jsonl", "rig-summary.json"] {
        assert!(
            !std::fs::read_to_string(rig_log.join(f))
                .unwrap()
                .contains(key_text.trim())
        );
    }
}

#[test]
fn replayed_datagrams_are_dropped_and_counted() {
    let (dir, key) = temp_key();
    let (rig_log, out) = (dir.path().join("rig"), dir.path().join("fly"));
    let serve = start(&rig_log, &["--key", key.to_str().unwrap()]);
    let rig_addr: SocketAddr = serve.addr.parse().unwrap();
    // A relay between the controller and the rig records the controller's datagrams and
    // sends old ones again from the same address: only sequence numbers can catch them.
    let proxy = UdpSocket::bind("127.0.0.1:0").unwrap();
    proxy
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let proxy_addr = proxy.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let replayed = Arc::new(AtomicU64::new(0));
    let relay = {
        let (stop, replayed) = (stop.clone(), replayed.clone());
        std::thread::spawn(move || {
            let mut controller: Option<SocketAddr> = None;
            let mut recorded: Vec<Vec<u8>> = Vec::new();
            let mut forwarded = 0u64;
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                let Ok((n, from)) = proxy.recv_from(&mut buf) else {
                    continue;
                };
                if from == rig_addr {
                    if let Some(c) = controller {
                        let _ = proxy.send_to(&buf[..n], c);
                    }
                    continue;
                }
                controller = Some(from);
                let _ = proxy.send_to(&buf[..n], rig_addr);
                forwarded += 1;
                if forwarded.is_multiple_of(7) && recorded.len() < 64 {
                    recorded.push(buf[..n].to_vec());
                }
                if forwarded.is_multiple_of(50) {
                    for old in recorded.iter().take(8) {
                        let _ = proxy.send_to(old, rig_addr);
                        replayed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        })
    };
    let (code, err) = fly_beside(&format!("udp://{proxy_addr}"), &out, &key, &stop, relay);
    serve.stop();
    assert_eq!(code, 0, "{err}");
    let replays = replayed.load(Ordering::Relaxed);
    assert!(replays > 100, "{replays}");
    let rig = json(&rig_log.join("rig-summary.json"));
    // Every replay is dropped: as stale (at or below the last sequence number) or, for a
    // replayed hello of this session, answered again without effect.
    let stale = rig["stale"].as_u64().unwrap();
    assert!(stale + 8 >= replays, "{stale} stale of {replays} replayed");
    assert_applied_equals_controller(&rig_log, &out);
}

#[test]
fn a_wrong_key_fails_the_handshake_and_applies_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (ka, kb) = (dir.path().join("a.key"), dir.path().join("b.key"));
    keygen(&ka);
    keygen(&kb);
    let rig_log = dir.path().join("rig");
    let serve = start(&rig_log, &["--key", ka.to_str().unwrap()]);
    let rig = format!("udp://{}", serve.addr);
    let (code, err) = flight(
        &rig,
        &dir.path().join("f1"),
        &["--key", kb.to_str().unwrap()],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("keys differ"), "{err}");
    let (code, err) = flight(&rig, &dir.path().join("f2"), &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("signed datagrams only") && err.contains("--key"),
        "{err}"
    );
    serve.stop();
    let (_, cmds) = csv(&rig_log.join("commands.csv"));
    assert!(cmds.is_empty(), "no voltage was ever applied");
    let s = json(&rig_log.join("rig-summary.json"));
    assert!(s["bad_tag"].as_u64().unwrap() > 0);
    assert_eq!(s["sessions"], 0);

    // A keyed controller against a rig without a key is told so.
    let rig_log = dir.path().join("rig-nokey");
    let serve = start(&rig_log, &[]);
    let (code, err) = flight(
        &format!("udp://{}", serve.addr),
        &dir.path().join("f3"),
        &["--key", ka.to_str().unwrap()],
    );
    serve.stop();
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("has no key"), "{err}");
}

#[test]
fn a_key_readable_by_others_is_refused_and_so_is_an_open_address_without_one() {
    let (_dir, key) = temp_key();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    for args in [
        vec![
            "rig",
            "serve",
            "paper-sim",
            "--listen",
            "127.0.0.1:0",
            "--key",
            key.to_str().unwrap(),
        ],
        vec![
            "fly",
            "paper-sim",
            "--rig",
            "udp://127.0.0.1:9",
            "--key",
            key.to_str().unwrap(),
        ],
    ] {
        let err = helictl_testkit::helictl_exits(2, &args);
        helictl_testkit::assert_names_all(&err, &["too open", "chmod 600"]);
    }
    let err =
        helictl_testkit::helictl_exits(2, ["rig", "serve", "paper-sim", "--listen", "0.0.0.0:0"]);
    helictl_testkit::assert_names_all(&err, &["--key", "--insecure"]);
    // keygen never overwrites.
    helictl_testkit::helictl_exits(2, ["rig", "keygen", key.to_str().unwrap()]);
}

#[test]
fn a_second_controller_is_told_the_rig_is_busy() {
    let (dir, rig_log) = helictl_testkit::temp_path("rig");
    let serve = start(&rig_log, &[]);
    let rig = format!("udp://{}", serve.addr);
    let mut first = spawn_fly(
        &finite_time_args(&rig, "4"),
        &dir.path().join("first"),
        Stdio::null(),
    );
    std::thread::sleep(Duration::from_millis(700));
    let (code, err) = flight(&rig, &dir.path().join("second"), &[]);
    assert_eq!(code, 1, "{err}");
    // it kept asking for 2 s, and says when to retry
    assert!(err.contains("busy") && err.contains("retry"), "{err}");
    assert_eq!(
        first.wait().unwrap().code(),
        Some(0),
        "the first flight is undisturbed"
    );
    serve.stop();
    let s = json(&dir.path().join("first").join("summary.json"));
    assert_eq!(s["stop_reason"], "completed");
}
