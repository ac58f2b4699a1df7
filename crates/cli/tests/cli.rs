//! The `helictl` command end to end: exit codes, outputs, overrides, and one test per class
//! of bad input (each checks that the message names the field and that nothing is written).

use helictl_testkit::read::json;
use helictl_testkit::{helictl, helictl_quiet_ok, pd_run};
use std::path::Path;

const HEADER: &str = "t,theta,psi,theta_dot,psi_dot,theta_d,psi_d,z11,z12,c,u1,u2,qu1,qu2";

/// Runs `helictl args` expecting exit code 2; returns stderr.
fn rejected(args: &[&str], out: &Path) -> String {
    let o = helictl().args(args).arg("--out").arg(out).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!out.exists(), "{args:?} created {}", out.display());
    String::from_utf8(o.stderr).unwrap()
}

#[test]
fn run_writes_trace_summary_and_resolved_scenario() {
    let (_tmp, out) = helictl_testkit::temp_path("r");
    helictl_quiet_ok(&["run", "paper-sim", "--set", "sim.duration=0.5"], &out);
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let first = trace.lines().next().unwrap();
    assert!(
        first == HEADER || first.starts_with(&format!("{HEADER},")),
        "{first}"
    );
    assert_eq!(trace.lines().count(), 1 + 500);
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["controller"], "proposed");
    assert_eq!(summary["metrics"]["violations"], 0);
    // no temporary files left behind
    for e in std::fs::read_dir(&out).unwrap() {
        let n = e.unwrap().file_name().into_string().unwrap();
        assert!(
            ["trace.csv", "summary.json", "scenario.toml"].contains(&n.as_str()),
            "{n}"
        );
    }
}

#[test]
fn resolved_scenario_reruns_to_an_identical_trace() {
    let (tmp, a) = helictl_testkit::temp_path("a");
    let b = tmp.path().join("b");
    helictl_quiet_ok(
        &[
            "run",
            "paper-exp",
            "--controller",
            "finite-time",
            "--set",
            "sim.duration=0.4",
            "--set",
            "quantizer.kind=logarithmic",
        ],
        &a,
    );
    helictl_quiet_ok(&["run", a.join("scenario.toml").to_str().unwrap()], &b);
    let ta = std::fs::read(a.join("trace.csv")).unwrap();
    let tb = std::fs::read(b.join("trace.csv")).unwrap();
    assert_eq!(ta, tb);
    let resolved = std::fs::read_to_string(a.join("scenario.toml")).unwrap();
    assert!(resolved.contains("logarithmic") && resolved.contains("finite-time"));
    assert!(resolved.contains("J_f"), "plant fields are written out");
}

#[test]
fn set_changes_the_run() {
    let (_tmp, out) = helictl_testkit::temp_path("s");
    let sets = [
        "sim.duration=0.25",
        "sim.sample_period=0.005",
        "controller.pd.kp=[10, 10]",
    ];
    helictl_quiet_ok(&pd_run(&sets), &out);
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 1 + 50);
    let resolved = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(resolved.contains("kp = [10.0, 10.0]"), "{resolved}");
}

#[test]
fn compare_writes_one_folder_per_controller_and_a_table() {
    let (_tmp, out) = helictl_testkit::temp_path("c");
    let table = helictl_quiet_ok(&["compare", "paper-sim", "--set", "sim.duration=0.3"], &out);
    for c in ["proposed", "pd", "finite-time"] {
        assert!(out.join(c).join("trace.csv").is_file());
        assert!(table.contains(c));
    }
    assert_eq!(json(&out.join("compare.json")).as_array().unwrap().len(), 3);
}

#[test]
fn scenarios_lists_every_preset_and_check_validates() {
    let o = helictl().arg("scenarios").output().unwrap();
    let s = String::from_utf8(o.stdout).unwrap();
    for p in [
        "paper-sim",
        "paper-ic",
        "paper-exp",
        "paper-exp-relaxed",
        "quanser",
    ] {
        assert!(s.contains(p), "{s}");
        helictl().args(["check", p]).assert().success();
    }
}

/// Runs `helictl args` into a fresh folder, expecting exit code 2 and nothing written;
/// asserts that stderr contains every one of `needles`.
fn assert_rejected_naming(args: &[&str], needles: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let e = rejected(args, &tmp.path().join("o"));
    for n in needles {
        assert!(e.contains(n), "{args:?}: {n:?} not in {e}");
    }
}

#[test]
fn unknown_key_is_named_with_the_nearest_valid_key() {
    assert_rejected_naming(
        &["run", "paper-sim", "--set", "sim.dration=3"],
        &["dration", "did you mean `duration`"],
    );
    assert_rejected_naming(
        &["run", "paper-sim", "--set", "controller.proposed.k13=3"],
        &["k13", "k11"],
    );
}

#[test]
fn wrong_type_names_the_field() {
    assert_rejected_naming(
        &["run", "paper-sim", "--set", "sim.duration=abc"],
        &["sim.duration", "expected f64"],
    );
}

#[test]
fn out_of_range_and_non_finite_values_name_field_value_and_range() {
    for (set, needles) in [
        (
            "quantizer.epsilon=1.5",
            &["quantizer.epsilon", "1.5", "[1e-9, 1)"][..],
        ),
        (
            "controller.proposed.k21=nan",
            &["controller.proposed.k21", "NaN"],
        ),
        ("constraint.h=-0.1", &["constraint.h", "-0.1", "> 0"]),
        ("sim.sample_period=inf", &["sim.sample_period", "inf"]),
    ] {
        assert_rejected_naming(&["run", "paper-sim", "--set", set], needles);
    }
}

#[test]
fn infeasible_start_says_by_how_much() {
    assert_rejected_naming(
        &["run", "paper-sim", "--set", "initial.q1=[0.05, 0.0]"],
        &["0.05", "0.02", "by 0.03"],
    );
}

#[test]
fn too_many_steps_is_refused() {
    assert_rejected_naming(
        &["run", "paper-sim", "--set", "sim.duration=1e7"],
        &["sim.duration", "2000000"],
    );
}

#[test]
fn missing_file_and_unknown_preset_are_refused() {
    assert_rejected_naming(
        &["run", "no/such/file.toml"],
        &["no/such/file.toml", "No such file"],
    );
    assert_rejected_naming(&["run", "paper-sims"], &["paper-sims", "paper-sim,"]);
}

#[test]
fn toml_syntax_error_gives_line_and_column() {
    let (tmp, f) = helictl_testkit::temp_path("bad.toml");
    std::fs::write(&f, "name = \"x\"\n\n[sim\nduration = 1\n").unwrap();
    let e = rejected(&["run", f.to_str().unwrap()], &tmp.path().join("o"));
    assert!(e.contains("line 3") && e.contains("column"), "{e}");
}

#[test]
fn bad_controller_name_is_refused() {
    assert_rejected_naming(
        &["run", "paper-sim", "--controller", "lqr"],
        &["lqr", "finite-time"],
    );
}

#[test]
fn non_finite_state_stops_the_run_keeps_the_trace_and_exits_1() {
    let (_tmp, out) = helictl_testkit::temp_path("nf");
    let o = helictl()
        .args([
            "run",
            "paper-sim",
            "-q",
            "--set",
            "true_plant.disturbance={ kind = \"constant\", value = [1e308, 1e308] }",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("non-finite") && err.contains("t = "), "{err}");
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["complete"], false);
    assert_eq!(summary["termination"]["reason"], "non-finite");
    assert!(summary["termination"]["t"].as_f64().is_some());
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(
        trace.lines().count() >= 2,
        "the samples before the fault are kept"
    );
    assert!(!trace.contains("NaN") && !trace.contains("inf"));
}

#[test]
fn the_readme_scenario_example_is_valid() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    let start = readme
        .find("```toml\n")
        .expect("a toml example in README.md")
        + 8;
    let end = start + readme[start..].find("```").unwrap();
    let (_tmp, f) = helictl_testkit::temp_path("readme.toml");
    std::fs::write(&f, &readme[start..end]).unwrap();
    helictl().arg("check").arg(&f).assert().success();
}

#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = helictl_testkit::helictl_process()
        .args(["compare", "paper-sim", "--set", "sim.duration=0.2", "--out"])
        .arg(tempfile::tempdir().unwrap().path().join("o"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before the table is printed
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(status.code(), Some(101), "{err}");
}

#[test]
fn check_estimates_the_integration_error_and_warns_on_a_coarse_step() {
    // Every shipped scenario's default step is far inside the 1e-9 rad tolerance.
    for name in ["paper-sim", "paper-ic", "paper-exp"] {
        let o = helictl().args(["check", name]).output().unwrap();
        assert!(o.status.success(), "{name}");
        let out = String::from_utf8_lossy(&o.stdout);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            out.contains("integration error (step doubling"),
            "{name}: {out}"
        );
        assert!(!err.contains("warning"), "{name}: {err}");
    }
    // A 20 ms sample period with one RK4 step per period is not: the warning names both keys.
    let o = helictl()
        .args(["check", "paper-sim", "--set", "sim.sample_period=0.02"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning: the integration error"), "{err}");
    assert!(
        err.contains("sim.substeps (now 1)") && err.contains("sim.sample_period (now 0.02 s)"),
        "{err}"
    );
}

/// `--jobs 0` is refused alike by every command with a worker pool (tune took it for
/// "every core").
#[test]
fn jobs_0_is_refused_by_sweep_tune_and_paper_readings() {
    let tmp = tempfile::tempdir().unwrap();
    let (sweep, tune) = (
        helictl_testkit::files::fixture("small.toml"),
        helictl_testkit::files::fixture("tune-mc.toml"),
    );
    let (sweep, tune) = (sweep.to_str().unwrap(), tune.to_str().unwrap());
    let out = tmp.path().join("o");
    let tail = ["--jobs", "0", "--out", out.to_str().unwrap()];
    let tune_pd = [
        "tune",
        tune,
        "--controller",
        "pd",
        "--param",
        "kp[0]=5..300",
    ];
    for c in [
        &["sweep", sweep][..],
        &tune_pd,
        &["paper", "--readings", "1"],
    ] {
        let err = helictl_testkit::helictl_exits(2, [c, &tail].concat());
        assert!(
            err.contains("--jobs 0 is out of range: must be ≥ 1"),
            "{c:?}: {err}"
        );
        assert!(!out.exists(), "{c:?} left {}", out.display());
    }
}
