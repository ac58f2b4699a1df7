//! MCAP traces from `run`, `compare`, `sweep --keep-traces` and `fly`: the same values as
//! the CSV trace of the same run, bit for bit, on the six channels of
//! `helictl_tracefile::mcapio` (and a flight's own three); the virtual rig's `rig.mcap`
//! against its `rig.csv`.

mod common;

use std::path::Path;

use helictl_control::trace::Trace;
use helictl_testkit::read::trace_csv;
use helictl_testkit::{helictl, helictl_quiet_ok, path_arg, temp_fixture};

fn mcap(path: &Path) -> Trace {
    let bytes = std::fs::read(path).unwrap();
    helictl_tracefile::mcapio::read_trace(&bytes).unwrap()
}

fn assert_same(a: &Trace, b: &Trace, what: &str) {
    assert_eq!(a.samples.len(), b.samples.len(), "{what}");
    for (k, (x, y)) in a.samples.iter().zip(&b.samples).enumerate() {
        for (i, (p, q)) in x.columns().iter().zip(y.columns()).enumerate() {
            assert_eq!(
                p.to_bits(),
                q.to_bits(),
                "{what}: row {k}, column {i}: {p} vs {q}"
            );
        }
    }
}

#[test]
fn run_and_compare_write_the_csv_values_as_mcap() {
    let tmp = tempfile::tempdir().unwrap();
    for format in ["csv", "mcap"] {
        helictl()
            .args([
                "run",
                "paper-exp",
                "--controller",
                "proposed",
                "--set",
                "sim.duration=2",
            ])
            .args(["-q", "--format", format, "--out"])
            .arg(tmp.path().join(format))
            .assert()
            .success();
    }
    let csv = trace_csv(&tmp.path().join("csv/trace.csv"));
    assert_same(&csv, &mcap(&tmp.path().join("mcap/trace.mcap")), "run");
    assert!(!tmp.path().join("mcap/trace.csv").exists());
    // helictl metrics of the MCAP trace is summary.json's
    let o = helictl()
        .args(["metrics"])
        .arg(tmp.path().join("mcap/trace.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let summary = helictl_testkit::read::json(&tmp.path().join("mcap/summary.json"));
    assert_eq!(got, summary["metrics"]);
    // every controller of a comparison
    helictl()
        .args([
            "compare",
            "paper-sim",
            "--set",
            "sim.duration=1",
            "-q",
            "--format",
            "mcap",
        ])
        .arg("--out")
        .arg(tmp.path().join("cmp"))
        .assert()
        .success();
    for c in ["proposed", "pd", "finite-time"] {
        let dir = tmp.path().join(format!("one-{c}"));
        helictl()
            .args([
                "run",
                "paper-sim",
                "--controller",
                c,
                "--set",
                "sim.duration=1",
                "-q",
            ])
            .arg("--out")
            .arg(&dir)
            .assert()
            .success();
        let want = trace_csv(&dir.join("trace.csv"));
        assert_same(
            &want,
            &mcap(&tmp.path().join(format!("cmp/{c}/trace.mcap"))),
            c,
        );
    }
}

#[test]
fn a_sweep_keeps_mcap_traces_and_plot_reads_them() {
    let (tmp, file) = temp_fixture("mass-draws.toml");
    let out = tmp.path().join("sw");
    let sweep = [
        "sweep",
        path_arg(&file),
        "--keep-traces",
        "--format",
        "mcap",
        "-j",
        "1",
    ];
    helictl_quiet_ok(&sweep, &out);
    let t = mcap(&out.join("traces/run-0.mcap"));
    assert_eq!(t.samples.len(), 300);
    assert!(out.join("sweep.csv").exists(), "the table stays CSV");
    helictl()
        .arg("plot")
        .arg(out.join("traces/run-0.mcap"))
        .arg("--out")
        .arg(tmp.path().join("p.png"))
        .assert()
        .success();
}

#[test]
fn a_flight_writes_its_mcap_log_beside_trace_csv_with_the_flights_own_channels() {
    let (_tmp, out) = helictl_testkit::temp_path("fly");
    helictl()
        .args(["fly", "paper-exp", "--rig", "sim", "--duration", "1", "-q"])
        .args(["--format", "mcap", "--out"])
        .arg(&out)
        .assert()
        .success();
    let csv = trace_csv(&out.join("trace.csv"));
    assert_same(&csv, &mcap(&out.join("trace.mcap")), "fly");
    let bytes = std::fs::read(out.join("trace.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let mut topics: Vec<&str> = summary
        .channels
        .values()
        .map(|c| c.topic.as_str())
        .collect();
    topics.sort_unstable();
    assert_eq!(topics.len(), 9, "{topics:?}");
    for t in ["/helictl/supervisor", "/helictl/timing", "/helictl/network"] {
        assert!(topics.contains(&t), "{t}");
    }
    let n = csv.samples.len() as u64;
    assert_eq!(summary.stats.unwrap().message_count, 9 * n);
    // the supervisor's `refused` is trace.csv's, row for row
    let (h, rows) = helictl_testkit::read::csv_numbers(&out.join("trace.csv"));
    let refused = h.iter().position(|c| c == "refused").unwrap();
    let mut k = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/helictl/supervisor" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["refused"].as_f64(), Some(rows[k][refused]), "row {k}");
            assert_eq!(
                v["t"].as_f64().map(f64::to_bits),
                Some(csv.samples[k].t.to_bits())
            );
            k += 1;
        }
    }
    assert_eq!(k as u64, n);
}

#[test]
fn the_virtual_rigs_log_as_mcap_holds_rig_csvs_values_bit_for_bit() {
    let (tmp, log) = helictl_testkit::temp_path("rig");
    let serve = common::Serve::start("paper-sim", &log, &["--format", "mcap", "--sessions", "1"]);
    let out = tmp.path().join("fly");
    let (code, err) = common::fly_paper_sim(&serve.rig(), "1", &out, &[]);
    assert_eq!(code, 0, "{err}");
    let mut serve = serve;
    common::wait_for(&mut serve.child, "the rig did not stop after its session");
    let (h, rows) = common::csv(&log.join("rig.csv"));
    let bytes = std::fs::read(log.join("rig.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    assert_eq!(summary.channels.len(), 3);
    assert_eq!(summary.stats.unwrap().message_count, 3 * rows.len() as u64);
    let fields: [(&str, &[(&str, &str)]); 3] = [
        (
            "/helictl/state",
            &[
                ("theta", "theta"),
                ("psi", "psi"),
                ("theta_dot", "theta_dot"),
                ("psi_dot", "psi_dot"),
            ],
        ),
        ("/helictl/applied", &[("qu1", "v1"), ("qu2", "v2")]),
        (
            "/helictl/rig",
            &[
                ("session", "session"),
                ("sample", "sample"),
                ("armed", "armed"),
                ("watchdog", "watchdog"),
            ],
        ),
    ];
    let mut seen = [0usize; 3];
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let c = fields.iter().position(|f| f.0 == m.channel.topic).unwrap();
        let row = &rows[seen[c]];
        seen[c] += 1;
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let t = row[common::col(&h, "t")];
        assert_eq!(v["t"].as_f64().map(f64::to_bits), Some(t.to_bits()));
        assert_eq!(m.log_time, (t * 1e9).round() as u64);
        for (field, column) in fields[c].1 {
            let want = row[common::col(&h, column)];
            let got = v[field].as_f64().unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "{} {field}", m.channel.topic);
        }
    }
    assert_eq!(seen, [rows.len(); 3]);
}
