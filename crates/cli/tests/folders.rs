//! One output per folder: `run`, `compare`, `sweep` and `paper` refuse a folder holding
//! another run's, flight's, sweep's or command's files (exit 2, the files named, nothing
//! changed) unless `--force`, which replaces them; a rerun of the same run or sweep replaces
//! its own files without being asked.

use std::path::Path;

use helictl_testkit::{helictl, helictl_quiet_ok};

/// `helictl ARGS -q`: (exit code, stderr).
fn run(args: &[&str]) -> (i32, String) {
    let out = helictl().args(args).arg("-q").output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const SHORT: &str = "sim.duration=0.2";

/// A fresh temporary folder (removed when dropped) holding the folder `o` of a short
/// paper-sim run: the folder and `o`.
fn short_run() -> (helictl_testkit::files::TempDir, std::path::PathBuf) {
    let dir = helictl_testkit::temp_dir();
    let out = dir.path().join("o");
    helictl_quiet_ok(&["run", "paper-sim", "--set", SHORT], &out);
    (dir, out)
}

#[test]
fn a_run_of_another_scenario_is_refused_unless_forced_and_a_rerun_replaces_its_own() {
    let (_dir, out) = short_run();
    let o = out.to_str().unwrap();
    // the same run again: its own files, replaced
    helictl_quiet_ok(&["run", "paper-sim", "--set", SHORT], &out);
    let before = (
        read(&out.join("trace.csv")),
        read(&out.join("scenario.toml")),
    );
    // another controller: refused, nothing changed
    let other = [
        "run",
        "paper-sim",
        "--controller",
        "pd",
        "--set",
        SHORT,
        "--out",
        o,
    ];
    let (code, err) = run(&other);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("scenario.toml") && err.contains("--force"),
        "{err}"
    );
    assert!(err.contains("another scenario or controller"), "{err}");
    let after = (
        read(&out.join("trace.csv")),
        read(&out.join("scenario.toml")),
    );
    assert_eq!(before, after, "a refused run changed the folder");
    // forced: the other run's files, and only those
    let mut forced = other.to_vec();
    forced.push("--force");
    let (code, err) = run(&forced);
    assert_eq!(code, 0, "{err}");
    assert!(read(&out.join("scenario.toml")).contains("\"pd\""));
    // a run's files without their scenario.toml cannot be vouched for
    std::fs::remove_file(out.join("scenario.toml")).unwrap();
    let (code, err) = run(&other);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("scenario.toml is missing"), "{err}");
}

#[test]
fn a_comparison_and_a_report_refuse_a_single_runs_folder_and_a_run_refuses_theirs() {
    let (dir, out) = short_run();
    let o = out.to_str().unwrap();
    let (code, err) = run(&["compare", "paper-sim", "--set", SHORT, "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("trace.csv") && err.contains("a single run's"),
        "{err}"
    );
    assert!(!out.join("compare.json").exists());
    // refused before a single figure is computed (a report takes minutes)
    let (code, err) = run(&["paper", "--set", SHORT, "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("summary.json") && err.contains("--force"),
        "{err}"
    );
    assert!(!out.join("report.html").exists() && !out.join("runs").exists());
    // a comparison's folder: a rerun replaces it, a single run is refused
    let cmp = dir.path().join("c");
    let c = cmp.to_str().unwrap();
    for _ in 0..2 {
        let (code, err) = run(&["compare", "paper-sim", "--set", SHORT, "--out", c]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, err) = run(&["run", "paper-sim", "--set", SHORT, "--out", c]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("compare.json"), "{err}");
    let (code, err) = run(&["run", "paper-sim", "--set", SHORT, "--out", c, "--force"]);
    assert_eq!(code, 0, "{err}");
    assert!(!cmp.join("compare.json").exists());
}

/// A sweep file of `n` grid values into `dir`.
fn sweep_file(dir: &Path, name: &str, values: &str) -> String {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "scenario = \"paper-sim\"\nset = [\"{SHORT}\"]\ncontrollers = [\"pd\"]\n\n\
             [[grid]]\nkey = \"controller.pd.kp\"\nvalues = {values}\n"
        ),
    )
    .unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn two_different_sweeps_into_one_folder_the_second_is_refused_and_forced_replaces_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let a = sweep_file(dir.path(), "a.toml", "[[30, 30], [40, 40], [50, 50]]");
    let b = sweep_file(dir.path(), "b.toml", "[[20, 20]]");
    let out = dir.path().join("s");
    let o = out.to_str().unwrap();
    let sweep = |file: &str, extra: &[&str]| {
        let mut args = vec!["sweep", file, "--jobs", "1", "--keep-traces", "--out", o];
        args.extend_from_slice(extra);
        run(&args)
    };
    let (code, err) = sweep(&a, &[]);
    assert_eq!(code, 0, "{err}");
    let (code, err) = sweep(&a, &[]); // the same sweep again
    assert_eq!(code, 0, "{err}");
    let table = read(&out.join("sweep.csv"));
    let (code, err) = sweep(&b, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("another sweep's") && err.contains("sweep.json"),
        "{err}"
    );
    assert_eq!(
        read(&out.join("sweep.csv")),
        table,
        "a refused sweep changed the table"
    );
    let (code, err) = sweep(&b, &["--force"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(read(&out.join("sweep.csv")).lines().count(), 2);
    // the other sweep's traces went with its table: one run, one trace
    let traces = std::fs::read_dir(out.join("traces")).unwrap().count();
    assert_eq!(
        traces, 1,
        "traces of the other sweep left beside this one's"
    );
}

/// A failed run into a folder with an earlier run's files never leaves the two mixed: without
/// `--force` nothing is touched; with it, the folder holds the failed run's files alone (its
/// trace so far, its `summary.json` marked incomplete, its `scenario.toml`), and the earlier
/// run's trace in another format is gone too.
#[test]
fn a_failed_run_leaves_its_own_files_never_beside_an_earlier_runs() {
    let (_dir, out) = helictl_testkit::temp_path("o");
    let o = out.to_str().unwrap();
    let (code, err) = run(&[
        "run",
        "paper-sim",
        "--set",
        SHORT,
        "--format",
        "parquet",
        "--out",
        o,
    ]);
    assert_eq!(code, 0, "{err}");
    let diverging = "true_plant.disturbance={ kind = \"constant\", value = [1e308, 1e308] }";
    let failing = [
        "run",
        "paper-sim",
        "--set",
        SHORT,
        "--set",
        diverging,
        "--out",
        o,
    ];
    let before = std::fs::read(out.join("trace.parquet")).unwrap();
    let (code, err) = run(&failing);
    assert_eq!(code, 2, "{err}");
    assert_eq!(std::fs::read(out.join("trace.parquet")).unwrap(), before);
    assert!(!out.join("trace.csv").exists());
    let mut forced = failing.to_vec();
    forced.push("--force");
    let (code, err) = run(&forced);
    assert_eq!(code, 1, "{err}");
    assert!(
        !out.join("trace.parquet").exists(),
        "the earlier run's trace stayed"
    );
    assert!(out.join("trace.csv").is_file());
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["complete"], false);
    assert!(read(&out.join("scenario.toml")).contains("kind = \"constant\""));
}
