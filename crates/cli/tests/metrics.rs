//! `helictl metrics`: on the trace of every shipped scenario's run it prints the `metrics`
//! of the `summary.json` beside it, exactly; other traces (fewer columns, no scenario) work;
//! bad input is exit 2 naming the column or line.

use std::path::{Path, PathBuf};

use helictl_scenario::PRESETS;
use helictl_testkit::{assert_names_all, helictl, helictl_quiet_ok, pd_run};
use serde_json::Value;

/// Every `summary.json` under `dir`.
fn summaries(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            summaries(&p, out);
        } else if p.file_name().is_some_and(|n| n == "summary.json") {
            out.push(p);
        }
    }
}

fn metrics_of(args: &[&str]) -> Value {
    let out = helictl().arg("metrics").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn summary_metrics(path: &Path) -> Value {
    let s: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    s["metrics"].clone()
}

#[test]
fn every_shipped_scenarios_trace_gives_its_summary_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for (preset, _) in PRESETS {
        let dir = tmp.path().join(preset);
        helictl()
            .args(["-q", "run", preset, "--out"])
            .arg(&dir)
            .assert()
            .success();
        let mut found = Vec::new();
        summaries(&dir, &mut found);
        assert!(!found.is_empty(), "{preset}");
        for summary in found {
            let trace = summary.with_file_name("trace.csv");
            let got = metrics_of(&[trace.to_str().unwrap()]);
            assert_eq!(got, summary_metrics(&summary), "{}", trace.display());
            checked += 1;
        }
    }
    assert!(checked >= PRESETS.len(), "{checked}");
}

#[test]
fn parquet_folders_and_out_files_give_the_same() {
    let (tmp, dir) = helictl_testkit::temp_path("run");
    helictl_quiet_ok(
        &[
            "run",
            "paper-exp",
            "--format",
            "parquet",
            "--set",
            "sim.duration=3",
        ],
        &dir,
    );
    let want = summary_metrics(&dir.join("summary.json"));
    assert_eq!(metrics_of(&[dir.to_str().unwrap()]), want);
    let out = tmp.path().join("m.json");
    helictl()
        .args(["-q", "metrics"])
        .arg(dir.join("trace.parquet"))
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout("");
    let written: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(written, want);
}

/// A log with only the columns the metrics need, as a rig or a Python loop may write it:
/// angles and references instead of z1, no c, an extra text column; the scenario gives c(t)
/// and the sample period.
#[test]
fn a_log_with_fewer_columns_and_a_given_scenario() {
    let (tmp, dir) = helictl_testkit::temp_path("run");
    helictl_quiet_ok(&pd_run(&["sim.duration=2.5"]), &dir);
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep = [
        "t", "theta", "theta_d", "psi", "psi_d", "u1", "u2", "qu1", "qu2",
    ];
    let idx: Vec<usize> = keep
        .iter()
        .map(|k| header.iter().position(|h| h == k).unwrap())
        .collect();
    let mut log = format!("{},note\n", keep.join(","));
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        let row: Vec<&str> = idx.iter().map(|&i| cells[i]).collect();
        log.push_str(&format!("{},ok\n", row.join(",")));
    }
    let path = tmp.path().join("log.csv");
    std::fs::write(&path, &log).unwrap();
    let got = metrics_of(&[
        path.to_str().unwrap(),
        "--scenario",
        dir.join("scenario.toml").to_str().unwrap(),
    ]);
    let want = summary_metrics(&dir.join("summary.json"));
    // z1 recomputed from the angles is the trace's z1 bit for bit (the same subtraction).
    assert_eq!(got, want);
    // Without a scenario there is no c(t): the message says what would do.
    let e = helictl().arg("metrics").arg(&path).assert().code(2);
    let err = String::from_utf8_lossy(&e.get_output().stderr).into_owned();
    assert_names_all(&err, &["no column `c`", "--scenario"]);
}

#[test]
fn bad_input_names_the_column_or_the_line() {
    let (_tmp, p) = helictl_testkit::temp_path("t.csv");
    let cases = [
        ("t,z11,z12,c,u1,u2,qu1\n0,0,0,1,0,0,0\n", "no column `qu2`"),
        (
            "t,z11,z12,c,u1,u2,qu1,qu2\n0,0,0,1,0,0,0,0\n0.1,0,zz,1,0,0,0,0\n",
            "line 3, column `z12`: `zz` is not a number",
        ),
        (
            "t,z11,z12,c,u1,u2,qu1,qu2\n0,0,0,1,0,0,0,0\n0,0,0,1,0,0,0,0\n",
            "line 3, column `t`",
        ),
    ];
    for (text, want) in cases {
        std::fs::write(&p, text).unwrap();
        let a = helictl().arg("metrics").arg(&p).assert().code(2);
        let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
        assert!(err.contains(want), "{want}: {err}");
    }
    let a = helictl()
        .args(["metrics", "no/such/trace.csv"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
    assert!(err.contains("no/such/trace.csv"), "{err}");
}
