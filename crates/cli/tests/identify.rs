//! `helictl identify` end to end: the two-command loop (`run identify-excitation`, then
//! `identify`) recovers scaled Quanser parameters from encoder-quantized angles, the `paper`
//! preset's yaw comes back flagged as not identifiable, a closed-loop run with the
//! identified plant reproduces the record, and bad records fail with a clear error.
//!
//! Records are 20 s (the scenario's 40 s halved): long enough that the weakest parameters'
//! relative standard errors (K_py about 0.3 %, J_d about 1.4 %) stay well inside the 2 % /
//! 5 % tolerances, short enough that three seeds take a few seconds in release.

use std::path::{Path, PathBuf};

use helictl_testkit::read::{assert_files, json};
use helictl_testkit::{assert_names_all, helictl, helictl_exits, path_arg};
use serde_json::Value;

/// True-plant scale factors: every estimated parameter 5–10 % off the Quanser values.
const SCALE: [(&str, f64); 8] = helictl_testkit::identify::TRUE_PLANT_SCALE;

/// Quanser values (SPEC §1) of the parameters of [`SCALE`].
#[allow(clippy::approx_constant)] // D_d = 0.318 is a measured value, not 1/π
const QUANSER: [f64; 8] = [0.0384, 0.800, 0.204, 0.0068, 0.0432, 0.318, 0.0219, 0.072];

/// Records `identify-excitation` with the scaled true plant into `dir` and quantizes the
/// recorded (true) angles to the encoder's counts (4096 and 8192 per revolution), as a rig's
/// trace would hold them.
fn record(dir: &Path, seed: u64, extra: &[&str]) -> PathBuf {
    let mut c = helictl();
    c.args(["run", "identify-excitation", "--out"]).arg(dir);
    for (k, v) in SCALE {
        c.args(["--set", &format!("true_plant.scale.{k}={v}")]);
    }
    c.args([
        "--set",
        &format!("excitation.seed={seed}"),
        "--set",
        "sim.duration=20",
    ]);
    for e in extra {
        c.args(["--set", e]);
    }
    c.arg("--quiet").assert().success();
    let path = dir.join("trace.csv");
    let file = std::fs::File::open(&path).unwrap();
    let mut trace = helictl_tracefile::csvio::read_trace(file).unwrap();
    let res = [
        std::f64::consts::TAU / 4096.0,
        std::f64::consts::TAU / 8192.0,
    ];
    for s in &mut trace.samples {
        for (x, r) in s.x.iter_mut().zip(res) {
            *x = (*x / r).round() * r;
        }
    }
    let out = std::fs::File::create(&path).unwrap();
    helictl_tracefile::csvio::write_trace(out, &trace, true).unwrap();
    path
}

fn identify(data: &Path, out: &Path, extra: &[&str]) -> Value {
    helictl()
        .arg("identify")
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(extra)
        .assert()
        .success();
    let files = [
        "plant.toml",
        "identify.json",
        "identify.png",
        "identify.svg",
    ];
    assert_files(out, &files);
    json(&out.join("identify.json"))
}

#[test]
fn recovers_scaled_quanser_parameters_within_tolerance_and_3_sigma_over_seeds() {
    let tmp = tempfile::tempdir().unwrap();
    for seed in [1, 2, 3] {
        let data = record(&tmp.path().join(format!("rec{seed}")), seed, &[]);
        let j = identify(&data, &tmp.path().join(format!("id{seed}")), &[]);
        assert_eq!(j["identifiability"]["yaw_identifiable"], true, "{j}");
        let est = j["estimates"].as_array().unwrap();
        for (i, ((name, s), q)) in SCALE.iter().zip(QUANSER).enumerate() {
            let truth = q * s;
            let e = &est[i];
            assert_eq!(e["name"], *name);
            let v = e["value"].as_f64().unwrap();
            let se = e["std_error"].as_f64().unwrap();
            let rel = (v - truth).abs() / truth;
            let tol = if i < 4 { 0.02 } else { 0.05 };
            eprintln!(
                "seed {seed} {name}: rel error {rel:.2e}, {:.2} sigma",
                (v - truth).abs() / se
            );
            assert!(rel < tol, "seed {seed} {name}: {v} vs {truth}");
            assert!(
                (v - truth).abs() < 3.0 * se,
                "seed {seed} {name}: {v} vs {truth}, se {se}"
            );
        }
        // the record's scenario.toml was found beside it and the closed loop re-simulated
        let cl = &j["closed_loop_fit"]["nrmse"];
        assert!(
            cl[0].as_f64().unwrap() < 0.05 && cl[1].as_f64().unwrap() < 0.05,
            "{cl}"
        );
    }
}

#[test]
fn a_run_with_the_identified_plant_reproduces_the_record() {
    let tmp = tempfile::tempdir().unwrap();
    let data = record(&tmp.path().join("rec"), 2, &[]);
    let id = tmp.path().join("id");
    identify(&data, &id, &[]);
    // plant.toml's values as the true plant of the record's scenario (its nominal model,
    // the controller's, unchanged): scale = identified / nominal
    let plant: toml::Table = std::fs::read_to_string(id.join("plant.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let p = plant["plant"].as_table().unwrap();
    let mut c = helictl();
    c.args(["run"]).arg(tmp.path().join("rec/scenario.toml"));
    c.args(["--out"])
        .arg(tmp.path().join("again"))
        .arg("--quiet");
    for ((name, _), q) in SCALE.iter().zip(QUANSER) {
        let v = p[*name].as_float().unwrap();
        c.args(["--set", &format!("true_plant.scale.{name}={:?}", v / q)]);
    }
    c.assert().success();
    let read = |path: PathBuf| {
        helictl_tracefile::csvio::read_trace(std::fs::File::open(path).unwrap()).unwrap()
    };
    let rec = read(data);
    let sim = read(tmp.path().join("again/trace.csv"));
    assert_eq!(rec.samples.len(), sim.samples.len());
    for a in 0..2 {
        let n = rec.samples.len() as f64;
        let mean = rec.samples.iter().map(|s| s.x[a]).sum::<f64>() / n;
        let se: f64 = rec
            .samples
            .iter()
            .zip(&sim.samples)
            .map(|(r, s)| (r.x[a] - s.x[a]).powi(2))
            .sum();
        let sv: f64 = rec.samples.iter().map(|r| (r.x[a] - mean).powi(2)).sum();
        let nrmse = (se / sv).sqrt();
        eprintln!("axis {a}: NRMSE {nrmse:.3e}");
        assert!(nrmse < 0.05, "axis {a}: NRMSE {nrmse}");
    }
}

#[test]
fn the_paper_presets_yaw_is_flagged_not_identifiable() {
    let tmp = tempfile::tempdir().unwrap();
    let data = record(&tmp.path().join("rec"), 1, &["plant.preset=paper"]);
    let j = identify(&data, &tmp.path().join("id"), &[]);
    let idf = &j["identifiability"];
    assert_eq!(idf["yaw_identifiable"], false, "{idf}");
    assert!(
        idf["message"]
            .as_str()
            .unwrap()
            .contains("not identifiable"),
        "{idf}"
    );
    let jd = &j["estimates"][4];
    assert_eq!(jd["name"], "J_d");
    assert_eq!(jd["fixed"], true);
    assert_eq!(jd["value"].as_f64().unwrap(), 0.0237);
    assert_eq!(j["ratios"].as_array().unwrap().len(), 3);
    let toml = std::fs::read_to_string(tmp.path().join("id/plant.toml")).unwrap();
    assert!(toml.contains("not identifiable"), "{toml}");
}

/// Writes a record with the trace.csv columns, `n` samples at 1 kHz, through `edit`.
fn bad_record(dir: &Path, name: &str, n: usize, edit: impl Fn(usize, &mut [String; 5])) -> PathBuf {
    let mut s = String::from("t,theta,psi,qu1,qu2\n");
    for k in 0..n {
        let t = k as f64 * 0.001;
        let mut row = [
            format!("{t}"),
            format!("{}", 0.1 * (t * 2.0).sin()),
            format!("{}", 0.2 * (t * 1.3).sin()),
            format!("{}", 12.0 + (t * 7.0).sin()),
            format!("{}", -3.0 + (t * 5.0).cos()),
        ];
        edit(k, &mut row);
        s.push_str(&row.join(","));
        s.push('\n');
    }
    let p = dir.join(name);
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn bad_records_fail_with_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cases: Vec<(PathBuf, &str)> = vec![
        (
            bad_record(d, "nan.csv", 4000, |k, r| {
                if k == 1234 {
                    r[1] = "NaN".into();
                }
            }),
            "non-finite value NaN in column `theta` at t = 1.234 s",
        ),
        (
            bad_record(d, "const.csv", 4000, |_, r| r[3] = "12".into()),
            "the voltage v_f is constant",
        ),
        (
            bad_record(d, "short.csv", 100, |_, _| {}),
            "the record is too short",
        ),
        (
            bad_record(d, "gap.csv", 4000, |k, r| {
                if k >= 2000 {
                    r[0] = format!("{}", (k + 1) as f64 * 0.001);
                }
            }),
            "non-uniform sampling after t = 1.999 s",
        ),
    ];
    let out = d.join("o");
    for (path, want) in cases {
        let e = helictl_exits(2, ["identify", path_arg(&path), "--out", path_arg(&out)]);
        assert!(e.contains(want), "{}: {e}", path.display());
    }
    let missing = d.join("missing.csv");
    std::fs::write(&missing, "t,theta,psi,qu1\n0,0,0,0\n").unwrap();
    let e = helictl_exits(2, ["identify", path_arg(&missing)]);
    assert_names_all(&e, &["no column `qu2`", "--columns"]);
    // and --columns names it
    std::fs::write(&missing, "t,theta,psi,qu1,Vd\n0,0,0,0,0\n").unwrap();
    let o = helictl()
        .arg("identify")
        .arg(&missing)
        .args(["--columns", "v_d=Vd"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("too short"), "{e}");
    assert!(!out.exists(), "nothing is written on bad input");
}

#[test]
fn identify_json_says_which_refinement_was_used() {
    let tmp = tempfile::tempdir().unwrap();
    let data = record(&tmp.path().join("rec"), 1, &[]);
    let j = identify(&data, &tmp.path().join("id"), &[]);
    assert_eq!(
        j["refinement"], "open_loop_segments_bias_corrected",
        "{}",
        j["refinement_note"]
    );
    assert_eq!(j["bias_replicates"], 4);
    let j = identify(&data, &tmp.path().join("id0"), &["--bias-replicates", "0"]);
    assert_eq!(
        j["refinement"], "open_loop_segments",
        "{}",
        j["refinement_note"]
    );
    let j = identify(&data, &tmp.path().join("idcl"), &["--closed-loop"]);
    assert_eq!(j["refinement"], "closed_loop", "{}", j["refinement_note"]);
    assert!(
        j["refinement_note"]
            .as_str()
            .unwrap()
            .contains("pd-gravity")
    );
    // a plain CSV (no scenario.toml beside it) falls back, and says why
    let plain = tmp.path().join("plain");
    std::fs::create_dir_all(&plain).unwrap();
    std::fs::copy(&data, plain.join("data.csv")).unwrap();
    let j = identify(
        &plain.join("data.csv"),
        &tmp.path().join("idp"),
        &["--closed-loop"],
    );
    assert_eq!(j["refinement"], "open_loop_segments");
    assert!(
        j["refinement_note"]
            .as_str()
            .unwrap()
            .contains("no scenario"),
        "{}",
        j["refinement_note"]
    );
}

/// Reads a CSV into its header and rows.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (head, rows)
}

#[test]
fn tune_from_identify_draws_the_plants_from_the_identified_covariance() {
    let tmp = tempfile::tempdir().unwrap();
    let data = record(&tmp.path().join("rec"), 2, &[]);
    let id = tmp.path().join("id");
    let j = identify(&data, &id, &[]);
    let out = tmp.path().join("tune");
    let (draws, holdout) = (3u64, 2u64);
    helictl()
        .arg("tune")
        .arg(tmp.path().join("rec/scenario.toml"))
        .args([
            "--controller",
            "pd-gravity",
            "--param",
            "kp[0]=20..60",
            "--generations",
            "1",
            "--population",
            "2",
            "--draws",
            &draws.to_string(),
            "--holdout",
            &holdout.to_string(),
            "--seed",
            "5",
            "--quiet",
            "--from-identify",
        ])
        .arg(&id)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    // the plants the runs used are the sampler's draws from identify.json
    let sampler = helictl_study::tune::IdentifiedDraws::load(&id).unwrap();
    let free: Vec<String> = j["free"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    assert_eq!(sampler.names, free);
    let (head, rows) = read_csv(&out.join("plants.csv"));
    assert_eq!(head[2..], free[..]);
    assert_eq!(rows.len() as u64, draws + holdout);
    let est = j["estimates"].as_array().unwrap();
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0], k.to_string());
        assert_eq!(
            row[1],
            if (k as u64) < draws {
                "training"
            } else {
                "held-out"
            }
        );
        let x = sampler.sample(5, k as u64);
        for (i, name) in free.iter().enumerate() {
            let v: f64 = row[2 + i].parse().unwrap();
            assert_eq!(v, x[i], "draw {k} {name}");
            // within 6 standard errors of the estimate (a Gaussian draw beyond that: 2e-9)
            let e = est.iter().find(|e| e["name"] == name.as_str()).unwrap();
            let (m, se) = (
                e["value"].as_f64().unwrap(),
                e["std_error"].as_f64().unwrap(),
            );
            assert!(
                (v - m).abs() < 6.0 * se,
                "draw {k} {name}: {v} vs {m} ± {se}"
            );
        }
        // and the draws differ: a real distribution, not the estimate repeated
        if k > 0 {
            assert_ne!(rows[k][2..], rows[k - 1][2..]);
        }
    }
    // tune.json's held-out table ran on those plants
    let t: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tune.json")).unwrap()).unwrap();
    assert_eq!(
        t["holdout_best"]["draws"].as_array().unwrap().len() as u64,
        holdout
    );
}

#[test]
fn tune_from_identify_refuses_a_bad_directory_naming_the_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let tune = |dir: &Path| {
        let o = helictl()
            .args([
                "tune",
                "paper-sim",
                "--controller",
                "pd",
                "--param",
                "kp[0]=5..300",
                "--draws",
                "2",
                "--quiet",
                "--from-identify",
            ])
            .arg(dir)
            .arg("--out")
            .arg(tmp.path().join("never"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", dir.display());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = tune(&empty);
    assert!(
        e.contains("identify.json") && e.contains("cannot read"),
        "{e}"
    );
    let bad = |name: &str, text: &str| {
        let d = tmp.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("identify.json"), text).unwrap();
        d
    };
    let e = tune(&bad("malformed", "{\"free\": [\"J_f\""));
    assert!(e.contains("identify.json is not valid JSON"), "{e}");
    let e = tune(&bad(
        "singular",
        r#"{"free": ["J_f", "D_f"], "estimates": [{"name": "J_f", "value": 0.04}, {"name": "D_f", "value": 0.7}], "covariance": [[1e-8, 1e-8], [1e-8, 1e-8]]}"#,
    ));
    assert!(
        e.contains("identify.json: field `covariance` is not positive definite"),
        "{e}"
    );
    assert!(!tmp.path().join("never").exists());
}
