//! `helictl plot`: overlays traces, picks the format by extension, and refuses bad CSVs
//! without writing anything.

use std::fs;
use std::path::Path;

use helictl_testkit::read::{file_names, png_size};
use helictl_testkit::{assert_names_all, helictl, helictl_exits, helictl_quiet_ok, path_arg};

/// Two one-second runs of paper-sim, in `dir/runs/<controller>/trace.csv`.
fn two_runs(dir: &Path) -> [std::path::PathBuf; 2] {
    ["proposed", "pd"].map(|c| {
        let out = dir.join("runs").join(c);
        let run = [
            "run",
            "paper-sim",
            "--set",
            "sim.duration=1",
            "--controller",
            c,
        ];
        helictl_quiet_ok(&run, &out);
        out.join("trace.csv")
    })
}

#[test]
fn overlays_two_traces_as_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b] = two_runs(dir.path());

    let png_path = dir.path().join("fig.png");
    let out = helictl()
        .arg("plot")
        .arg(&a)
        .arg(&b)
        .arg("--out")
        .arg(&png_path)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(stdout.contains("fig.png"), "{stdout}");
    assert_eq!(png_size(&png_path), (1800, 1350));

    // Labels default to the folder names; the SVG carries them as text.
    let svg_path = dir.path().join("sub/fig.svg");
    let (a, b) = (path_arg(&a), path_arg(&b));
    helictl_quiet_ok(&["plot", a, b, "--layout", "exp4"], &svg_path);
    let svg = fs::read_to_string(&svg_path).unwrap();
    assert!(svg.contains("<svg") && svg.contains("</svg>"));
    for label in [
        "proposed θ",
        "pd θ",
        "proposed V_f",
        "pd V_d",
        "(d) input voltages",
    ] {
        assert!(svg.contains(label), "no `{label}` in the SVG");
    }

    // Given labels replace them, in order.
    let svg_path = dir.path().join("labelled.svg");
    let labels = ["--label", "mine", "--label", "theirs"];
    helictl_quiet_ok(
        &[&["plot", a, b, "--layout", "compare2"], &labels[..]].concat(),
        &svg_path,
    );
    let svg = fs::read_to_string(&svg_path).unwrap();
    assert!(svg.contains("mine z11") && svg.contains("theirs V_f"));
    assert!(!svg.contains("proposed z11"));
}

#[test]
fn csv_without_the_trace_columns_is_refused_and_nothing_is_written() {
    let (dir, bad) = helictl_testkit::temp_path("bad.csv");
    fs::write(&bad, "t,theta,psi,z11\n0,0,0,0\n0.001,0,0,0\n").unwrap();
    let out_dir = dir.path().join("figs");
    let fig = out_dir.join("fig.png");
    let stderr = helictl_exits(2, ["plot", path_arg(&bad), "--out", path_arg(&fig)]);
    let columns = ["theta_dot", "psi_dot", "theta_d", "z12", "qu1", "qu2"];
    assert_names_all(&stderr, &columns);
    assert_names_all(&stderr, &["bad.csv"]);
    assert!(!out_dir.exists(), "an output directory was created");
    assert_eq!(file_names(dir.path()), ["bad.csv"]);

    // A good trace next to the bad one does not change that.
    let [good, _] = two_runs(dir.path());
    let fig = out_dir.join("fig.svg");
    helictl_exits(
        2,
        [
            "plot",
            path_arg(&good),
            path_arg(&bad),
            "--out",
            path_arg(&fig),
        ],
    );
    assert!(!out_dir.exists());
}

#[test]
fn bad_arguments_exit_2() {
    let (dir, missing) = helictl_testkit::temp_path("nope/trace.csv");
    let stderr = helictl_exits(2, ["plot", path_arg(&missing)]);
    assert!(stderr.contains("cannot open"), "{stderr}");
    let [a, _] = two_runs(dir.path());
    let (jpg, png) = (dir.path().join("fig.jpg"), dir.path().join("fig.png"));
    let stderr = helictl_exits(2, ["plot", path_arg(&a), "--out", path_arg(&jpg)]);
    assert_names_all(&stderr, &[".png", ".svg"]);
    assert!(!jpg.exists());
    let labels = ["--label", "x", "--label", "y"];
    helictl_exits(
        2,
        [
            &["plot", path_arg(&a)],
            &labels[..],
            &["--out", path_arg(&png)],
        ]
        .concat(),
    );
    assert!(!png.exists());
}
