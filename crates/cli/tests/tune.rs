//! `helictl tune` end to end: tuning PD on paper-sim lowers the objective below the default
//! gains on held-out Monte Carlo plants, the same seed gives the same gains (whatever the
//! thread count), and a tuned constrained controller has no violation on any held-out draw.
//!
//! Sizes: 3 s runs (PD's objective on paper-sim is set by its start-up transient and its
//! steady pitch offset, both visible within 3 s) and 6 generations with 2 training and 3
//! held-out draws: enough for CMA-ES to move far from the default gains, a few seconds in
//! release.

use std::path::Path;

use helictl_testkit::read::{assert_files, json};
use helictl_testkit::{fixture_text, helictl, helictl_exits, path_arg, write_file};
use serde_json::Value;

/// `helictl tune` of the sweep `tune-mc.toml` (Monte Carlo plants around paper-sim: mass
/// ±20 %, pitch friction ±30 %), written to `dir/mc.toml`, with `args`, into `dir/out`
/// (which must exit 0 and write every file of a tuning): its tune.json.
fn tune(dir: &Path, out: &str, args: &[&str]) -> Value {
    let sweep = write_file(dir, "mc.toml", fixture_text("tune-mc.toml"));
    let o = dir.join(out);
    helictl()
        .arg("tune")
        .arg(&sweep)
        .args(args)
        .arg("--out")
        .arg(&o)
        .assert()
        .success();
    let files = [
        "best.toml",
        "tune.csv",
        "tune.json",
        "tune_convergence.png",
        "tune_convergence.svg",
        "tune_tradeoff.png",
        "tune_tradeoff.svg",
    ];
    assert_files(&o, &files);
    json(&o.join("tune.json"))
}

const PD: [&str; 16] = [
    "--controller",
    "pd",
    "--param",
    "kp[0]=5..300",
    "--param",
    "kp[1]=5..300",
    "--param",
    "kd[0]=5..300",
    "--param",
    "kd[1]=5..300",
    "--generations",
    "6",
    "--draws",
    "2",
    "--holdout",
    "3",
];

#[test]
fn tuned_pd_beats_the_default_gains_on_held_out_draws_and_is_reproducible() {
    let tmp = tempfile::tempdir().unwrap();
    let mut a: Vec<&str> = PD.to_vec();
    a.extend(["--seed", "7", "--jobs", "2"]);
    let j = tune(tmp.path(), "a", &a);
    let start = j["holdout_start"]["mean"].as_f64().unwrap();
    let best = j["holdout_best"]["mean"].as_f64().unwrap();
    eprintln!("held-out mean objective: start {start:.4e}, tuned {best:.4e}");
    assert!(best < start, "tuned {best} vs start {start}");
    // the start is the scenario's gains, K_p = 36 I, K_d = 40 I
    assert_eq!(
        j["start"]["values"],
        serde_json::json!([36.0, 36.0, 40.0, 40.0])
    );
    // every evaluation is a row: 1 start + 6 generations × λ (= 4 + ⌊3 ln 4⌋ = 8)
    let csv = std::fs::read_to_string(tmp.path().join("a/tune.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1 + 6 * 8);
    // the same seed on one thread: the same gains, bit for bit
    a.pop();
    a.pop();
    a.extend(["--jobs", "1"]);
    tune(tmp.path(), "b", &a);
    let best_a = std::fs::read_to_string(tmp.path().join("a/best.toml")).unwrap();
    let best_b = std::fs::read_to_string(tmp.path().join("b/best.toml")).unwrap();
    assert_eq!(best_a, best_b);
    assert!(best_a.contains("\"controller.pd.kp\" = ["), "{best_a}");
    // the printed --set line runs
    let overlay: toml::Table = best_a.parse().unwrap();
    let mut run = helictl();
    run.args(["run", "paper-sim", "--controller", "pd", "--quiet", "--out"])
        .arg(tmp.path().join("run"));
    for (k, v) in overlay["set"].as_table().unwrap() {
        run.args(["--set", &format!("{k}={v}")]);
    }
    run.assert().success();
}

#[test]
fn a_tuned_constrained_controller_has_no_violation_on_any_held_out_draw() {
    let tmp = tempfile::tempdir().unwrap();
    let j = tune(
        tmp.path(),
        "p",
        &[
            "--controller",
            "proposed",
            "--param",
            "k21=1..40",
            "--param",
            "k22=1..40",
            "--generations",
            "3",
            "--draws",
            "2",
            "--holdout",
            "3",
            "--seed",
            "2",
        ],
    );
    let h = &j["holdout_best"];
    assert_eq!(h["infeasible"], 0, "{h}");
    assert_eq!(h["max_violations"], 0, "{h}");
    for d in h["draws"].as_array().unwrap() {
        assert_eq!(d["violations"], 0, "{d}");
        assert_eq!(d["complete"], true, "{d}");
    }
    assert_eq!(j["best"]["feasible"], true);
}

#[test]
fn bad_requests_are_rejected_before_anything_runs() {
    let (_tmp, out) = helictl_testkit::temp_path("o");
    let o = path_arg(&out);
    let pd = "pd";
    for (controller, param, extra, want) in [
        (pd, "kq=1..2", &[][..], "has no field `kq`"),
        (pd, "kp=5..1", &[], "must be below"),
        (pd, "kp=1..5", &["--draws", "3"], "[[random]]"),
        (
            pd,
            "kp=1..5",
            &["--objective", "theta.rmse=1"],
            "is not a metric",
        ),
        ("nope", "kp=1..5", &[], "nope"),
    ] {
        let mut args = vec!["paper-sim", "--controller", controller, "--param", param];
        args.extend_from_slice(extra);
        args.extend(["--out", o]);
        let e = helictl_exits(2, [&["tune"], &args[..]].concat());
        assert!(e.contains(want), "{args:?}: {e}");
    }
    assert!(!out.exists());
}
