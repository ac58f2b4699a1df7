//! Trace formats end to end: `--format parquet` on run, compare and sweep writes traces
//! whose values equal the CSV traces bit for bit, `plot` draws both, a sweep's table as
//! sweep.parquet, and the energy and switch counts of summary.json.

use std::path::Path;

use helictl_control::trace::Trace;
use helictl_testkit::read::file_names;
use helictl_testkit::{helictl, helictl_exits, helictl_quiet_ok, path_arg, temp_fixture};

fn read_csv(p: &Path) -> Trace {
    helictl_tracefile::csvio::read_trace(std::fs::File::open(p).unwrap()).unwrap()
}

fn read_parquet(p: &Path) -> Trace {
    helictl_tracefile::parquetio::read_trace_bytes(std::fs::read(p).unwrap()).unwrap()
}

fn bits(t: &Trace) -> Vec<u64> {
    t.samples
        .iter()
        .flat_map(|s| {
            [
                s.t,
                s.x[0],
                s.x[1],
                s.x[2],
                s.x[3],
                s.qd[0],
                s.qd[1],
                s.z1[0],
                s.z1[1],
                s.c,
                s.u_cmd[0],
                s.u_cmd[1],
                s.v_app[0],
                s.v_app[1],
                s.theta_hat_norm,
                s.delta_hat,
            ]
        })
        .map(f64::to_bits)
        .collect()
}

#[test]
fn parquet_traces_equal_the_csv_traces_bit_for_bit_and_plot_reads_both() {
    let tmp = tempfile::tempdir().unwrap();
    for (cmd, scenario) in [("run", "paper-sim"), ("compare", "paper-exp")] {
        let dir = |f: &str| tmp.path().join(format!("{cmd}-{f}"));
        for f in ["csv", "parquet"] {
            helictl()
                .args([
                    cmd,
                    scenario,
                    "--set",
                    "sim.duration=2",
                    "-q",
                    "--format",
                    f,
                ])
                .arg("--out")
                .arg(dir(f))
                .assert()
                .success();
        }
        let sub = if cmd == "run" { "" } else { "proposed" };
        let csv = dir("csv").join(sub).join("trace.csv");
        let pq = dir("parquet").join(sub).join("trace.parquet");
        assert!(!dir("parquet").join(sub).join("trace.csv").exists());
        let (a, b) = (read_csv(&csv), read_parquet(&pq));
        assert_eq!(a.samples.len(), 2000);
        assert_eq!(bits(&a), bits(&b), "{cmd}");
        assert_eq!(std::fs::read(&pq).unwrap()[..4], *b"PAR1");
        // the summaries do not depend on the trace format
        let summary = |d: &Path| {
            let mut v: serde_json::Value =
                serde_json::from_slice(&std::fs::read(d.join(sub).join("summary.json")).unwrap())
                    .unwrap();
            for k in ["wall_time", "steps_per_second", "real_time_factor"] {
                v[k] = serde_json::Value::Null;
            }
            v
        };
        assert_eq!(summary(&dir("csv")), summary(&dir("parquet")));

        let png = tmp.path().join(format!("{cmd}.png"));
        helictl()
            .arg("plot")
            .arg(&pq)
            .arg(&csv)
            .args(["--label", "parquet", "--label", "csv", "-q", "--out"])
            .arg(&png)
            .assert()
            .success();
        assert_eq!(std::fs::read(&png).unwrap()[1..4], *b"PNG");
    }
    // Neither CSV nor Parquet: the error names the file.
    let bad = tmp.path().join("bad.parquet");
    std::fs::write(&bad, b"PAR1 not really").unwrap();
    let x = tmp.path().join("x.png");
    let err = helictl_exits(
        2,
        ["plot", bad.to_str().unwrap(), "--out", x.to_str().unwrap()],
    );
    assert!(err.contains("bad.parquet"), "{err}");
}

#[test]
fn a_parquet_sweep_keeps_parquet_traces_and_writes_its_table_as_parquet() {
    let (tmp, file) = temp_fixture("k21-grid.toml");
    let run = |f: &str| {
        let out = tmp.path().join(f);
        helictl_quiet_ok(
            &["sweep", path_arg(&file), "--keep-traces", "--format", f],
            &out,
        );
        out
    };
    let (csv, pq) = (run("csv"), run("parquet"));
    assert_eq!(
        std::fs::read(csv.join("sweep.csv")).unwrap(),
        std::fs::read(pq.join("sweep.csv")).unwrap()
    );
    assert!(!csv.join("sweep.parquet").exists());
    assert_eq!(
        std::fs::read(pq.join("sweep.parquet")).unwrap()[..4],
        *b"PAR1"
    );
    for id in 0..4 {
        let a = read_csv(&csv.join(format!("traces/run-{id}.csv")));
        let b = read_parquet(&pq.join(format!("traces/run-{id}.parquet")));
        assert_eq!(bits(&a), bits(&b), "run {id}");
    }
}

#[test]
fn a_saturated_run_reports_an_applied_energy_within_v_max_squared_times_t() {
    let (_tmp, out) = helictl_testkit::temp_path("exp");
    helictl()
        .args(["run", "paper-exp", "--set", "sim.duration=2", "-q", "--out"])
        .arg(&out)
        .assert()
        .success();
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let t = s["metrics"]["duration"].as_f64().unwrap();
    let trace = read_csv(&out.join("trace.csv"));
    for (i, axis) in ["theta", "psi"].into_iter().enumerate() {
        let m = &s["metrics"][axis];
        let (applied, command) = (
            m["control_energy"].as_f64().unwrap(),
            m["command_energy"].as_f64().unwrap(),
        );
        let v_max = 24.0_f64;
        assert!(m["saturated_fraction"].as_f64().unwrap() > 0.5);
        assert!(applied <= v_max * v_max * t, "{axis}: {applied}");
        assert!(command > v_max * v_max * t, "{axis}: {command}");
        let from_trace: f64 = trace.samples.iter().map(|x| x.v_app[i].powi(2)).sum();
        assert_eq!(applied, from_trace * trace.sample_period);
        // one definition of a switch
        assert_eq!(m["switches"], s["quantizer_switches"][i], "{axis}");
    }
}

#[test]
fn the_trace_written_during_a_run_equals_the_one_formatted_after_it() {
    // `run` streams trace.csv to disk while it simulates; `compare` formats the recorded
    // trace afterwards: the same scenario gives the same bytes
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--set", "sim.duration=5", "-q", "--out"];
    helictl()
        .args(["run", "paper-sim", "--controller", "proposed"])
        .args(args)
        .arg(tmp.path().join("run"))
        .assert()
        .success();
    helictl()
        .args(["compare", "paper-sim"])
        .args(args)
        .arg(tmp.path().join("compare"))
        .assert()
        .success();
    let streamed = std::fs::read(tmp.path().join("run/trace.csv")).unwrap();
    let formatted = std::fs::read(tmp.path().join("compare/proposed/trace.csv")).unwrap();
    assert_eq!(
        read_csv(&tmp.path().join("run/trace.csv")).samples.len(),
        5000
    );
    assert!(streamed == formatted, "the two trace.csv differ");
    let names = file_names(&tmp.path().join("run"));
    assert_eq!(names.len(), 3, "{names:?}");
}

#[test]
fn a_trace_that_cannot_be_put_in_place_fails_the_run_and_leaves_no_temporary_file() {
    // a directory where trace.csv should go: the streamed file cannot be renamed onto it
    let (_tmp, out) = helictl_testkit::temp_path("run");
    std::fs::create_dir_all(out.join("trace.csv").join("keep")).unwrap();
    let o = helictl()
        .args(["run", "paper-sim", "--set", "sim.duration=1", "-q", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("trace.csv"), "{err}");
    assert_eq!(
        file_names(&out),
        ["trace.csv"],
        "only the directory that was there"
    );
    assert!(out.join("trace.csv/keep").is_dir());
}

#[cfg(unix)]
#[test]
fn an_interrupted_run_leaves_neither_a_trace_nor_its_temporary_file() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    // the longest run allowed (2·10⁶ samples, seconds of work): interrupted while its trace
    // is being written, it must leave no file behind, named or temporary
    let (_tmp, out) = helictl_testkit::temp_path("run");
    let mut child = helictl_testkit::helictl_process()
        .args([
            "run",
            "paper-sim",
            "--set",
            "sim.duration=1999",
            "-q",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let files = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d)
            .map(|r| {
                r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default()
    };
    let start = Instant::now();
    // wait for the temporary trace to exist and to have grown
    loop {
        let growing = files(&out).iter().any(|n| {
            n.ends_with(".tmp") && std::fs::metadata(out.join(n)).is_ok_and(|m| m.len() > 1_000_000)
        });
        if growing || start.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before it could be interrupted"
    );
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(120) {
            child.kill().unwrap();
            panic!("the interrupted run did not end");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status.signal(), Some(libc::SIGINT), "{status:?}");
    // No trace, no temporary file, no lock (the signal handler removes the folder's lock
    // with the temporary trace); the next run in the folder starts.
    assert_eq!(files(&out), Vec::<String>::new(), "files left in {out:?}");
    helictl_testkit::helictl_quiet_ok(&helictl_testkit::pd_run(&["sim.duration=0.1"]), &out);
}
