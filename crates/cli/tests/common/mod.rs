//! What the rig tests (`fly.rs`, `auth.rs`) share: a virtual rig on a free loopback port,
//! `helictl fly` runs, and readers for the files they write.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// One served rig (and so one real-time flight against it) at a time in a test binary
/// (flights against `--rig sim` do not take it): the tests of a binary run on parallel
/// threads, and several 1 kHz loops with their rigs on two cores make one another miss
/// periods, a load the tests would then measure as their own
/// (a flight flew 1941 of its 3000 periods beside five others).
static ONE_RIG: Mutex<()> = Mutex::new(());

/// A virtual rig on a free loopback port, killed when dropped; while it lives no other test
/// of the binary starts one ([`ONE_RIG`]).
pub struct Serve {
    pub child: Child,
    pub addr: String,
    _turn: MutexGuard<'static, ()>,
}

impl Serve {
    /// `helictl rig serve SCENARIO --listen 127.0.0.1:0 --out OUT EXTRA…`; waits for the
    /// address it prints.
    pub fn start(scenario: &str, out: &Path, extra: &[&str]) -> Serve {
        // a test that failed while holding it leaves it poisoned, and the rest still run
        let turn = ONE_RIG.lock().unwrap_or_else(|e| e.into_inner());
        let mut child = helictl_testkit::helictl_process()
            .args([
                "rig",
                "serve",
                scenario,
                "--listen",
                "127.0.0.1:0",
                "-q",
                "--out",
            ])
            .arg(out)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr = line
            .trim()
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        Serve {
            child,
            addr,
            _turn: turn,
        }
    }
    /// `udp://ADDR`.
    pub fn rig(&self) -> String {
        format!("udp://{}", self.addr)
    }
    /// SIGINT, then wait (the server flushes its logs and writes its summary).
    pub fn stop(mut self) {
        signal(&self.child, libc::SIGINT);
        wait_for(&mut self.child, "the rig did not stop on SIGINT");
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A fresh temporary folder (removed when dropped) and, in it, the paths of a rig's log
/// folder `rig` and of a flight's folder `fly` (neither created).
pub fn rig_and_flight() -> (helictl_testkit::files::TempDir, PathBuf, PathBuf) {
    let dir = helictl_testkit::temp_dir();
    let (rig_log, out) = (dir.path().join("rig"), dir.path().join("fly"));
    (dir, rig_log, out)
}

/// paper-sim's finite-time controller flown for `duration` seconds into `out`, against a
/// virtual rig served for it with `serve_extra` (its log in `rig_log`) and stopped after
/// the flight: the flight's exit code and stderr.
pub fn fly_served(
    rig_log: &Path,
    serve_extra: &[&str],
    duration: &str,
    out: &Path,
) -> (i32, String) {
    let serve = Serve::start("paper-sim", rig_log, serve_extra);
    let flown = fly_finite_time(&serve.rig(), duration, out, &[]);
    serve.stop();
    flown
}

/// [`fly_served`], which must end completed or stopped by the supervisor (exit 0 or 3;
/// delay and jitter may trip it): the flight's summary.json.
pub fn fly_served_summary(
    rig_log: &Path,
    serve_extra: &[&str],
    duration: &str,
    out: &Path,
) -> serde_json::Value {
    let (code, err) = fly_served(rig_log, serve_extra, duration, out);
    assert!(code == 0 || code == 3, "{err}");
    json(&out.join("summary.json"))
}

/// [`fly_served_summary`] in a fresh temporary folder ([`rig_and_flight`]): the folder, the
/// rig's log folder, the flight's folder and its summary.json.
pub fn fly_served_temp(
    serve_extra: &[&str],
    duration: &str,
) -> (
    helictl_testkit::files::TempDir,
    PathBuf,
    PathBuf,
    serde_json::Value,
) {
    let (dir, rig_log, out) = rig_and_flight();
    let summary = fly_served_summary(&rig_log, serve_extra, duration, &out);
    (dir, rig_log, out, summary)
}

/// Sends `sig` to a child process.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// Waits at most 10 s for `child` to exit and returns its exit code.
pub fn wait_for(child: &mut Child, what: &str) -> Option<i32> {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code();
        }
        assert!(Instant::now() < deadline, "{what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `helictl fly ARGS… -q`: exit code and stderr.
pub fn fly(args: &[&str]) -> (i32, String) {
    helictl_testkit::helictl_code([&["fly"], args, &["-q"]].concat())
}

/// The command `helictl fly ARGS… -q --out OUT`, stdout discarded, for a test to add to and
/// spawn.
pub fn fly_command(args: &[&str], out: &Path) -> Command {
    let mut c = helictl_testkit::helictl_process();
    c.arg("fly")
        .args(args)
        .arg("-q")
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null());
    c
}

/// `helictl fly ARGS… -q --out OUT`, spawned with stdout discarded and `stderr` as its
/// stderr.
pub fn spawn_fly(args: &[&str], out: &Path, stderr: Stdio) -> Child {
    fly_command(args, out).stderr(stderr).spawn().unwrap()
}

/// paper-sim with its own controller flown for `duration` seconds against `rig` into
/// `out`, with `extra` arguments: exit code and stderr.
pub fn fly_paper_sim(rig: &str, duration: &str, out: &Path, extra: &[&str]) -> (i32, String) {
    let out = helictl_testkit::path_arg(out);
    let args = [
        "paper-sim",
        "--rig",
        rig,
        "--duration",
        duration,
        "--out",
        out,
    ];
    fly(&[&args[..], extra].concat())
}

/// paper-sim flown for `duration` seconds on the in-process rig (`--rig sim`) into the
/// folder `fly` of a fresh temporary folder, spawned with stdout discarded and `stderr` as
/// its stderr: the temporary folder (removed when dropped), `fly` and the flight.
pub fn spawn_sim_flight(
    duration: &str,
    stderr: Stdio,
) -> (helictl_testkit::files::TempDir, PathBuf, Child) {
    let (dir, out) = helictl_testkit::temp_path("fly");
    let args = ["paper-sim", "--rig", "sim", "--duration", duration];
    let child = spawn_fly(&args, &out, stderr);
    (dir, out, child)
}

/// paper-sim's finite-time controller (robust to delay and loss) against `rig` for
/// `duration` seconds: the arguments of `helictl fly` before `--out`.
pub fn finite_time_args<'a>(rig: &'a str, duration: &'a str) -> [&'a str; 7] {
    [
        "paper-sim",
        "--controller",
        "finite-time",
        "--rig",
        rig,
        "--duration",
        duration,
    ]
}

/// paper-sim's finite-time controller (robust to delay and loss) flown for `duration`
/// seconds against `rig`, writing to `out`.
pub fn fly_finite_time(rig: &str, duration: &str, out: &Path, extra: &[&str]) -> (i32, String) {
    fly_paper_sim(
        rig,
        duration,
        out,
        &[&["--controller", "finite-time"], extra].concat(),
    )
}

/// paper-sim's finite-time controller flown for `duration` seconds against `rig` into
/// `out`, spawned (stderr piped).
pub fn spawn_finite_time(rig: &str, duration: &str, out: &Path) -> Child {
    spawn_fly(&finite_time_args(rig, duration), out, Stdio::piped())
}

/// Waits until `out/trace.csv` has more than `rows` rows (at most 10 s).
pub fn wait_rows(out: &Path, rows: usize) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let n = std::fs::read_to_string(out.join("trace.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if n > rows + 1 {
            return;
        }
        assert!(Instant::now() < deadline, "the flight did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[allow(unused_imports)] // not every test file reads both
pub use helictl_testkit::read::{csv_numbers as csv, json};

/// The index of column `name`.
pub fn col(h: &[String], name: &str) -> usize {
    h.iter().position(|c| c == name).unwrap()
}

/// The rig applied exactly the controller's quantized voltages, command by command, in
/// sequence order (first the arming 0 V: one, or a few more sent until a measurement
/// reported the rig armed). Bitwise but for the sign of zero.
/// A row records what the rig held over its period, so the row of a command that arrived
/// late (after the next sample) holds the voltage before it, and is not compared.
pub fn assert_applied_equals_controller(rig_log: &Path, out: &Path) {
    let (h, rows) = csv(&out.join("trace.csv"));
    let (q1, q2) = (col(&h, "qu1"), col(&h, "qu2"));
    let (ch, cmds) = csv(&rig_log.join("commands.csv"));
    let (v1, v2, seq) = (col(&ch, "v1"), col(&ch, "v2"), col(&ch, "seq"));
    let late = col(&ch, "late");
    assert!(
        cmds.windows(2).all(|w| w[1][seq] > w[0][seq]),
        "applied in sequence order"
    );
    // one applied command per row, after the arming ones: the first 0 V and one more for
    // each measurement read while the rig did not yet report armed (counted in the
    // summary's arming_missed_periods, with the one that reported it)
    let arming = cmds.len().saturating_sub(rows.len());
    let s = json(&out.join("summary.json"));
    let waited = s["timing"]["arming_missed_periods"].as_u64().unwrap() as usize;
    assert!(
        (1..=1 + waited).contains(&arming),
        "{} commands applied for {} rows: {arming} while arming, {waited} periods waited",
        cmds.len(),
        rows.len()
    );
    assert!(
        cmds[..arming].iter().all(|c| c[v1] == 0.0 && c[v2] == 0.0),
        "the arming commands are 0 V"
    );
    for (r, c) in rows.iter().zip(&cmds[arming..]) {
        if c[late] != 0.0 {
            continue;
        }
        assert!(
            r[q1] == c[v1] && r[q2] == c[v2],
            "{} {} vs {} {}",
            r[q1],
            r[q2],
            c[v1],
            c[v2]
        );
        for (a, b) in [(r[q1], c[v1]), (r[q2], c[v2])] {
            if a != 0.0 {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }
}
