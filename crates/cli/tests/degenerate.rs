//! Degenerate offline inputs are refused with the field named (exit 2), an adaptive
//! integrator cannot run for hours, and a dead process's temporary files do not outlive the
//! next run in their folder.

use std::time::{Duration, Instant};

use helictl_testkit::{
    code_and_stderr, helictl_code, helictl_process, helictl_quiet_ok, pd_run, write_file,
};

#[test]
fn a_duration_shorter_than_a_sample_is_refused_naming_sim_duration() {
    let (code, err) = helictl_code(["check", "paper-sim", "--set", "sim.duration=1e-300"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("sim.duration"), "{err}");
}

#[test]
fn a_huge_initial_angle_is_refused_naming_initial_q1() {
    let (code, err) = helictl_code(["check", "paper-sim", "--set", "initial.q1=[1e308, 0.0]"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("initial.q1") && err.contains("out of range"),
        "{err}"
    );
    assert!(!err.contains("inf"), "no infinite norm: {err}");
}

#[test]
fn an_open_loop_schedule_over_64_steps_says_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let steps: Vec<String> = (0..65).map(|i| format!("[{}.0, 0.0, 0.0]", i)).collect();
    let p = write_file(
        dir.path(),
        "ol.toml",
        format!(
            "name = \"ol\"\n[[controller]]\nname = \"ol\"\nkind = \"open-loop\"\nsteps = [{}]\n",
            steps.join(", ")
        ),
    );
    let (code, err) = helictl_code(["check", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("65 steps") && err.contains("64"), "{err}");
}

#[test]
fn a_uniform_draw_whose_width_overflows_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_file(
        dir.path(),
        "wide.toml",
        "scenario = \"paper-sim\"\nset = [\"sim.duration=0.1\"]\ncontrollers = [\"pd\"]\nseed = 1\n\
         [monte_carlo]\ndraws = 2\n\
         [[random]]\nkey = \"initial.q1\"\ndist = \"uniform\"\nlow = [-1e308, 0.0]\nhigh = [1e308, 0.0]\n",
    );
    let out = dir.path().join("out");
    let (code, err) = helictl_code([
        "sweep",
        p.to_str().unwrap(),
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("high") && err.contains("overflows"), "{err}");
}

#[test]
fn dopri5_at_extreme_tolerances_stops_on_its_work_budget() {
    let dir = tempfile::tempdir().unwrap();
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
    let dir = tempfile::tempdir().unwrap();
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

#[test]
fn metrics_merge_and_resume_refuse_a_1_gb_sparse_file_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.csv");
    sparse_gb(&big);
    let (code, err) = run_limited(dir.path(), &["metrics", big.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("1000000000 bytes"), "{err}");
    // a shard's table and a journal: read line by line, the endless line refused
    let sweep = write_file(
        dir.path(),
        "s.toml",
        "scenario = \"paper-sim\"\nset = [\"sim.duration=0.05\"]\ncontrollers = [\"pd\", \"proposed\"]\n",
    );
    let s = sweep.to_str().unwrap();
    let shards = dir.path().join("shards");
    for i in ["0", "1"] {
        let (code, err) = run_limited(
            dir.path(),
            &[
                "sweep",
                s,
                "--shard-index",
                i,
                "--shard-count",
                "2",
                "--out",
                shards.to_str().unwrap(),
            ],
        );
        assert_eq!(code, 0, "{err}");
    }
    sparse_gb(&shards.join("sweep-shard-0-of-2.csv"));
    let (code, err) = run_limited(dir.path(), &["merge", shards.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("sweep-shard-0-of-2.csv") && err.contains("longer than"),
        "{err}"
    );
    let whole = dir.path().join("whole");
    let (code, err) = run_limited(dir.path(), &["sweep", s, "--out", whole.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    sparse_gb(&whole.join("sweep.journal"));
    let (code, err) = run_limited(
        dir.path(),
        &["sweep", s, "--resume", "--out", whole.to_str().unwrap()],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("sweep.journal") && err.contains("longer than"),
        "{err}"
    );
}

#[test]
fn plot_and_identify_refuse_a_1_gb_sparse_file_at_once_and_a_reversed_trace() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.csv");
    sparse_gb(&big);
    for cmd in [
        vec!["plot", big.to_str().unwrap(), "--out", "x.png"],
        vec!["identify", big.to_str().unwrap()],
    ] {
        // under a 768 MB address-space limit the file cannot be read whole: it must not be
        let (code, err) = run_limited(dir.path(), &cmd);
        assert_eq!(code, 2, "{cmd:?}: {err}");
        assert!(err.contains("1000000000 bytes"), "{err}");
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
        assert!(
            err.contains("line 3") && err.contains("must increase"),
            "{cmd:?}: {err}"
        );
    }
}

/// A full disk (here a file-size limit, SIGXFSZ ignored: the write fails with EFBIG as with
/// ENOSPC): the run fails (exit 1) with a message that names the file and gives the OS error
/// once, for the streamed CSV, a Parquet trace, a comparison's and a sweep's traces.
#[test]
fn a_write_that_fails_names_the_file_and_the_os_error_once() {
    let dir = tempfile::tempdir().unwrap();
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
