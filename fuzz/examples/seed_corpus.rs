//! Writes the generated part of the seed corpus: real traces from short simulator runs of
//! the shipped presets (`trace_csv`, `identify_record`) and valid datagrams of every kind,
//! unsigned and signed (`protocol`). Run from `fuzz/`:
//! `cargo +nightly run --example seed_corpus`. The scenario, sweep and `--set` seeds are
//! copies of the shipped files (scripts/fuzz.sh refreshes them).

use helictl_core::quantizer::QuantizerParams;
use helictl_rig::protocol::{
    self, Ack, AckStatus, Body, Command, Datagram, Encoding, Header, Hello, Key, MAX_LEN,
    Measurement,
};
use helictl_tracefile::csvio::write_trace;
use helictl_scenario::Scenario;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    for t in ["trace_csv", "identify_record", "protocol"] {
        std::fs::create_dir_all(root.join(t)).unwrap();
    }
    for preset in ["paper-sim", "paper-exp", "identify-excitation"] {
        let mut s = Scenario::load(preset, &[]).unwrap();
        s.sim.duration = 40.0 * s.sim.sample_period;
        for entry in s.controllers.clone().iter().take(2) {
            let r = helictl_sim::run::run(&s, entry, None).unwrap();
            for diag in [false, true] {
                let mut out = Vec::new();
                write_trace(&mut out, &r.trace, diag).unwrap();
                let name = format!(
                    "{preset}-{}{}.csv",
                    entry.name,
                    if diag { "-diag" } else { "" }
                );
                std::fs::write(root.join("trace_csv").join(&name), &out).unwrap();
                if !diag {
                    std::fs::write(root.join("identify_record").join(&name), &out).unwrap();
                }
            }
        }
    }
    let header = Header {
        session: 7,
        seq: 42,
        answers: 41,
        send_time_ns: 123_456_789,
    };
    let hello = Hello {
        sample_period_ns: 1_000_000,
        encoding: Encoding::Levels,
        quantizer: QuantizerParams::default(),
        v_max: [24.0, 24.0],
        counts_per_rev: [4096, 8192],
        nonce: 99,
    };
    let bodies = [
        ("hello", Body::Hello(hello)),
        (
            "ack",
            Body::Ack(Ack {
                status: AckStatus::Accepted,
                sample_period_ns: hello.sample_period_ns,
                encoding: hello.encoding,
                quantizer: hello.quantizer,
                v_max: hello.v_max,
                counts_per_rev: hello.counts_per_rev,
                nonce: 5,
            }),
        ),
        (
            "measurement",
            Body::Measurement(Measurement {
                sample: 10,
                counts: [100, -200],
                applied: [1.5, -2.25],
                status: protocol::status::ARMED,
                last_rtt_ns: 80_000,
                late: 0,
                rejected: 1,
            }),
        ),
        ("command-float", Body::Command(Command::Float([3.0, -4.5]))),
        ("command-levels", Body::Command(Command::Levels([12, -7]))),
        ("bye", Body::Bye),
    ];
    let key = Key::new([7; 32]);
    for (name, body) in bodies {
        let d = Datagram { header, body };
        let mut buf = [0u8; MAX_LEN];
        let n = protocol::encode(&d, &mut buf);
        std::fs::write(root.join("protocol").join(format!("{name}.bin")), &buf[..n]).unwrap();
        let n = protocol::encode_signed(&d, &key, b"seed", &mut buf);
        std::fs::write(
            root.join("protocol").join(format!("{name}-signed.bin")),
            &buf[..n],
        )
        .unwrap();
    }
}
