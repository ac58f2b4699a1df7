//! Degenerate offline inputs are refused with the field named (exit 2), an adaptive
//! integrator cannot run for hours, and a dead process's temporary files do not outlive the
//! next run in their folder.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use helictl_testkit::files::TempDir;
use helictl_testkit::{
    assert_names_all, code_and_stderr, helictl_exits, helictl_process, helictl_quiet_ok, path_arg,
    pd_run, temp_dir, temp_fixture, write_file,
};

#[test]
fn a_duration_shorter_than_a_sample_is_refused_naming_sim_duration() {
    let err = helictl_exits(2, ["check", "paper-sim", "--set", "sim.duration=1e-300"]);
    assert!(err.contains("sim.duration"), "{err}");
}

#[test]
fn a_huge_initial_angle_is_refused_naming_initial_q1() {
    let err = helictl_exits(
        2,
        ["check", "paper-sim", "--set", "initial.q1=[1e308, 0.0]"],
    );
    assert_names_all(&err, &["initial.q1", "out of range"]);
    assert!(!err.contains("inf"), "no infinite norm: {err}");
}

#[test]
fn an_open_loop_schedule_over_64_steps_says_the_limit() {
    let dir = temp_dir();
    let steps: Vec<String> = (0..65).map(|i| format!("[{}.0, 0.0, 0.0]", i)).collect();
    let p = write_file(
        dir.path(),
        "ol.toml",
        format!(
            "name = \"ol\"\n[[controller]]\nname = \"ol\"\nkind = \"open-loop\"\nsteps = [{}]\n",
            steps.join(", ")
        ),
    );
    let err = helictl_exits(2, ["check", path_arg(&p)]);
    assert_names_all(&err, &["65 steps", "64"]);
}

#[test]
fn a_uniform_draw_whose_width_overflows_is_refused() {
    let (dir, p) = temp_fixture("wide-uniform.toml");
    let out = dir.path().join("out");
    let err = helictl_exits(2, ["sweep", path_arg(&p), "-q", "--out", path_arg(&out)]);
    assert_names_all(&err, &["high", "overflows"]);
}

#[test]
fn dopri5_at_extreme_tolerances_stops_on_its_work_budget() {
    let dir = temp_dir();
    let mut child = helictl_process()
        .args([
            "run",
            "paper-sim",
            "--controller",
            "pd",
            "-q",
            "--set",
            "sim.duration=2",
            "--set",
            "sim.integrator=dopri5",
            "--set",
            "sim.rtol=1e-12",
            "--set",
            "sim.atol=1e-14",
            "--set",
            "true_plant.disturbance={kind=\"sine\",amplitude=[0.05,0.05],omega=1e7,phase=[0,0]}",
            "--out",
        ])
        .arg(dir.path().join("run"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // without a budget this run takes minutes even in release; with one, seconds (a debug
    // build on a loaded machine included)
    let deadline = Instant::now() + Duration::from_secs(300);
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the dopri5 run did not stop on its work budget");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("MAX_DOPRI5_EVALS_PER_SAMPLE"), "{err}");
    assert!(err.contains("sim.rtol"), "{err}");
}

#[test]
fn a_dead_runs_temporary_trace_is_removed_by_the_next_run() {
    let dir = temp_dir();
    let out = dir.path().join("run");
    std::fs::create_dir_all(&out).unwrap();
    let stale = out.join(".trace.csv.4000000000-0.tmp");
    std::fs::write(&stale, "t,theta\n0,0\n").unwrap();
    helictl_quiet_ok(&pd_run(&["sim.duration=0.1"]), &out);
    assert!(!stale.exists());
    assert!(out.join("trace.csv").exists());
}

/// `helictl ARGS -q` in `dir` under a 768 MB address-space limit: a 1 GB file cannot be read
/// whole there, so a command that passes has read it in bounded memory or not at all.
fn run_limited(dir: &std::path::Path, args: &[&str]) -> (i32, String) {
    let mut c = helictl_process();
    c.current_dir(dir).args(args).arg("-q");
    // SAFETY: setrlimit(2) is async-signal-safe; it only lowers this child's limit.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut c, || {
            let lim = libc::rlimit {
                rlim_cur: 768 << 20,
                rlim_max: 768 << 20,
            };
            libc::setrlimit(libc::RLIMIT_AS, &lim);
            Ok(())
        });
    }
    code_and_stderr(&mut c)
}

/// A sparse file of 1 GB (zeros, no newline) at `path`.
fn sparse_gb(path: &std::path::Path) {
    std::fs::File::create(path)
        .unwrap()
        .set_len(1_000_000_000)
        .unwrap();
}

/// A fresh temporary folder (removed when dropped) holding a sparse file of 1 GB,
/// `big.csv`: the folder and the file's path.
fn temp_sparse_gb() -> (TempDir, PathBuf) {
    let dir = temp_dir();
    let big = dir.path().join("big.csv");
    sparse_gb(&big);
    (dir, big)
}

/// [`run_limited`], which must exit 0.
fn ok_limited(dir: &Path, args: &[&str]) {
    let (code, err) = run_limited(dir, args);
    assert_eq!(code, 0, "{args:?}: {err}");
}

/// [`run_limited`], which must exit 2 naming every one of `words`.
fn refused_limited(dir: &Path, args: &[&str], words: &[&str]) {
    let (code, err) = run_limited(dir, args);
    assert_eq!(code, 2, "{args:?}: {err}");
    assert_names_all(&err, words);
}

#[test]
fn metrics_merge_and_resume_refuse_a_1_gb_sparse_file_in_bounded_memory() {
    let (dir, big) = temp_sparse_gb();
    refused_limited(
        dir.path(),
        &["metrics", path_arg(&big)],
        &["1000000000 bytes"],
    );
    // a shard's table and a journal: read line by line, the endless line refused
    let sweep = write_file(
        dir.path(),
        "s.toml",
        "scenario = \"paper-sim\"\nset = [\"sim.duration=0.05\"]\ncontrollers = [\"pd\", \"proposed\"]\n",
    );
    let s = path_arg(&sweep);
    let shards = dir.path().join("shards");
    for i in ["0", "1"] {
        let shard = ["--shard-index", i, "--shard-count", "2"];
        ok_limited(
            dir.path(),
            &[&["sweep", s][..], &shard, &["--out", path_arg(&shards)]].concat(),
        );
    }
    sparse_gb(&shards.join("sweep-shard-0-of-2.csv"));
    refused_limited(
        dir.path(),
        &["merge", path_arg(&shards)],
        &["sweep-shard-0-of-2.csv", "longer than"],
    );
    let whole = dir.path().join("whole");
    ok_limited(dir.path(), &["sweep", s, "--out", path_arg(&whole)]);
    sparse_gb(&whole.join("sweep.journal"));
    refused_limited(
        dir.path(),
        &["sweep", s, "--resume", "--out", path_arg(&whole)],
        &["sweep.journal", "longer than"],
    );
}

#[test]
fn plot_and_identify_refuse_a_1_gb_sparse_file_at_once_and_a_reversed_trace() {
    let (dir, big) = temp_sparse_gb();
    for cmd in [
        vec!["plot", path_arg(&big), "--out", "x.png"],
        vec!["identify", path_arg(&big)],
    ] {
        // under a 768 MB address-space limit the file cannot be read whole: it must not be
        refused_limited(dir.path(), &cmd, &["1000000000 bytes"]);
    }
    // a trace whose time runs backwards
    helictl_quiet_ok(&pd_run(&["sim.duration=0.05"]), &dir.path().join("r"));
    let text = std::fs::read_to_string(dir.path().join("r/trace.csv")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[1..].reverse();
    let rev = dir.path().join("rev.csv");
    std::fs::write(&rev, lines.join("\n") + "\n").unwrap();
    for cmd in [
        vec!["plot", rev.to_str().unwrap(), "--out", "y.png"],
        vec!["identify", rev.to_str().unwrap()],
    ] {
        let (code, err) = code_and_stderr(
            helictl_process()
                .current_dir(dir.path())
                .args(&cmd)
                .arg("-q"),
        );
        assert_eq!(code, 2, "{cmd:?}: {err}");
        assert_names_all(&err, &["line 3", "must increase"]);
    }
}

/// A full disk (here a file-size limit, SIGXFSZ ignored: the write fails with EFBIG as with
/// ENOSPC): the run fails (exit 1) with a message that names the file and gives the OS error
/// once, for the streamed CSV, a Parquet trace, a comparison's and a sweep's traces.
#[test]
fn a_write_that_fails_names_the_file_and_the_os_error_once() {
    let dir = temp_dir();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (run, pq, mc, cmp, sw) = (d("run"), d("pq"), d("mc"), d("cmp"), d("sw"));
    let sweep = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../sweeps/fixed-time-ic.toml"
    );
    let cases: [Vec<&str>; 5] = [
        vec!["run", "paper-sim", "--out", &run],
        vec!["run", "paper-sim", "--format", "parquet", "--out", &pq],
        vec!["run", "paper-sim", "--format", "mcap", "--out", &mc],
        vec!["compare", "paper-sim", "--out", &cmp],
        vec!["sweep", sweep, "--keep-traces", "--jobs", "1", "--out", &sw],
    ];
    for args in cases {
        let mut c = helictl_process();
        c.args(&args).arg("-q");
        // SAFETY: signal(2) and setrlimit(2) are async-signal-safe; they change only this child.
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut c, || {
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                let lim = libc::rlimit {
                    rlim_cur: 200_000,
                    rlim_max: 200_000,
                };
                libc::setrlimit(libc::RLIMIT_FSIZE, &lim);
                Ok(())
            });
        }
        let out = c.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("writing ") && err.contains("trace"),
            "{args:?}: {err}"
        );
        assert_eq!(err.matches("os error").count(), 1, "{args:?}: {err}");
    }
}
