//! `helictl plot`: overlays traces, picks the format by extension, and refuses bad CSVs
//! without writing anything.

use std::fs;
use std::path::Path;

use helictl_testkit::helictl;

fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

/// Two one-second runs of paper-sim, in `dir/runs/<controller>/trace.csv`.
fn two_runs(dir: &Path) -> [std::path::PathBuf; 2] {
    ["proposed", "pd"].map(|c| {
        let out = dir.join("runs").join(c);
        helictl()
            .args([
                "-q",
                "run",
                "paper-sim",
                "--set",
                "sim.duration=1",
                "--controller",
                c,
            ])
            .arg("--out")
            .arg(&out)
            .assert()
            .success();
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
    helictl()
        .args(["-q", "plot"])
        .arg(&a)
        .arg(&b)
        .args(["--layout", "exp4", "--out"])
        .arg(&svg_path)
        .assert()
        .success();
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
    helictl()
        .args(["-q", "plot"])
        .arg(&a)
        .arg(&b)
        .args([
            "--layout", "compare2", "--label", "mine", "--label", "theirs", "--out",
        ])
        .arg(&svg_path)
        .assert()
        .success();
    let svg = fs::read_to_string(&svg_path).unwrap();
    assert!(svg.contains("mine z11") && svg.contains("theirs V_f"));
    assert!(!svg.contains("proposed z11"));
}

#[test]
fn csv_without_the_trace_columns_is_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    fs::write(&bad, "t,theta,psi,z11\n0,0,0,0\n0.001,0,0,0\n").unwrap();
    let out_dir = dir.path().join("figs");
    let out = helictl()
        .arg("plot")
        .arg(&bad)
        .arg("--out")
        .arg(out_dir.join("fig.png"))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    for col in ["theta_dot", "psi_dot", "theta_d", "z12", "qu1", "qu2"] {
        assert!(stderr.contains(col), "`{col}` not named in: {stderr}");
    }
    assert!(stderr.contains("bad.csv"), "{stderr}");
    assert!(!out_dir.exists(), "an output directory was created");
    let names: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["bad.csv"]);

    // A good trace next to the bad one does not change that.
    let [good, _] = two_runs(dir.path());
    helictl()
        .arg("plot")
        .arg(&good)
        .arg(&bad)
        .arg("--out")
        .arg(out_dir.join("fig.svg"))
        .assert()
        .code(2);
    assert!(!out_dir.exists());
}

#[test]
fn bad_arguments_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope/trace.csv");
    let out = helictl().arg("plot").arg(&missing).assert().code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(stderr.contains("cannot open"), "{stderr}");
    let [a, _] = two_runs(dir.path());
    let out = helictl()
        .arg("plot")
        .arg(&a)
        .arg("--out")
        .arg(dir.path().join("fig.jpg"))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        stderr.contains(".png") && stderr.contains(".svg"),
        "{stderr}"
    );
    assert!(!dir.path().join("fig.jpg").exists());
    helictl()
        .arg("plot")
        .arg(&a)
        .args(["--label", "x", "--label", "y"])
        .arg("--out")
        .arg(dir.path().join("fig.png"))
        .assert()
        .code(2);
    assert!(!dir.path().join("fig.png").exists());
}
