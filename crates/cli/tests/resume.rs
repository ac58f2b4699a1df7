//! Resumable sweeps: a sweep killed with SIGKILL after some runs and resumed gives exactly
//! the rows of an uninterrupted one; SIGTERM finishes the runs in flight and exits 3 with a
//! journal to resume from; a resumed shard refuses the journal of a different sweep file.

use std::path::Path;
use std::process::{Child, Command, Stdio};

use helictl_testkit::helictl_process as helictl;
use helictl_testkit::{fixture_text, temp_file, write_file};
use std::time::{Duration, Instant};

/// 1500 runs of 1 s (the fixture `resume.toml`), seeded with `seed`: long enough as a
/// whole to be stopped in the middle.
fn sweep_file(seed: u64) -> String {
    format!("seed = {seed}\n{}", fixture_text("resume.toml"))
}

const RUNS: usize = 1500;

fn sweep(file: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = helictl();
    c.arg("sweep")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(["-j", "2", "-q"]);
    c.args(extra);
    c
}

/// Finished runs in a journal (complete lines after the header).
fn journaled(path: &Path) -> usize {
    let text = std::fs::read(path).unwrap_or_default();
    text.iter()
        .filter(|&&b| b == b'\n')
        .count()
        .saturating_sub(1)
}

/// Starts a sweep and waits until its journal has at least `runs` rows.
fn start_and_wait(file: &Path, out: &Path, journal: &str, extra: &[&str], runs: usize) -> Child {
    let mut child = sweep(file, out, extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let path = out.join(journal);
    let start = Instant::now();
    while journaled(&path) < runs {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the sweep ended ({status}) before {runs} runs were journaled");
        }
        assert!(start.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

fn uninterrupted(file: &Path, out: &Path) -> Vec<u8> {
    let o = sweep(file, out, &[]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join("sweep.csv")).unwrap()
}

#[test]
fn a_killed_sweep_resumed_gives_the_rows_of_an_uninterrupted_one() {
    let (tmp, file) = temp_file("s.toml", sweep_file(5));
    let want = uninterrupted(&file, &tmp.path().join("all"));
    assert_eq!(want.iter().filter(|&&b| b == b'\n').count(), RUNS + 1);

    let out = tmp.path().join("killed");
    let mut child = start_and_wait(&file, &out, "sweep.journal", &[], 40);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = journaled(&out.join("sweep.journal"));
    assert!((40..RUNS).contains(&done), "{done} runs journaled");
    assert!(
        !out.join("sweep.csv").exists(),
        "a killed sweep wrote its CSV"
    );

    // A resume killed again, then resumed to the end.
    let mut child = start_and_wait(&file, &out, "sweep.journal", &["--resume"], done + 20);
    child.kill().unwrap();
    child.wait().unwrap();
    let o = sweep(&file, &out, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(out.join("sweep.csv")).unwrap(), want);
    assert_eq!(journaled(&out.join("sweep.journal")), RUNS);
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(info["runs"], RUNS as u64);

    // Resuming a finished sweep runs nothing and writes the same file.
    let o = sweep(&file, &out, &["--resume"]).output().unwrap();
    assert!(o.status.success());
    assert_eq!(std::fs::read(out.join("sweep.csv")).unwrap(), want);
}

#[cfg(unix)]
#[test]
fn sigterm_finishes_the_runs_in_flight_and_exits_3() {
    let (tmp, file) = temp_file("s.toml", sweep_file(6));
    let want = uninterrupted(&file, &tmp.path().join("all"));
    let out = tmp.path().join("term");
    let child = start_and_wait(&file, &out, "sweep.journal", &[], 30);
    // SAFETY: kill(2) on the child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    let journal = std::fs::read(out.join("sweep.journal")).unwrap();
    assert_eq!(
        journal.last(),
        Some(&b'\n'),
        "the journal ends in a partial row"
    );
    let done = journaled(&out.join("sweep.journal"));
    assert!(done < RUNS, "{done}");
    let o = sweep(&file, &out, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(out.join("sweep.csv")).unwrap(), want);
}

#[test]
fn a_resumed_shard_refuses_the_journal_of_a_different_sweep_file() {
    let (tmp, a) = temp_file("a.toml", sweep_file(7));
    let b = write_file(tmp.path(), "b.toml", sweep_file(8));
    let out = tmp.path().join("shards");
    let shard = ["--shard-index", "1", "--shard-count", "3"];
    let mut child = start_and_wait(&a, &out, "sweep-shard-1-of-3.journal", &shard, 10);
    child.kill().unwrap();
    child.wait().unwrap();
    let journal = out.join("sweep-shard-1-of-3.journal");
    let before = std::fs::read(&journal).unwrap();

    let mut args = shard.to_vec();
    args.push("--resume");
    let o = sweep(&b, &out, &args).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("different sweep") && stderr.contains("sweep file SHA-256"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&journal).unwrap(),
        before,
        "the journal was touched"
    );
    assert!(!out.join("sweep-shard-1-of-3.csv").exists());

    // Another shard of the same file is refused too: its journal is its own file, so this
    // one is untouched by a resume of shard 0 (which starts afresh).
    let o = sweep(
        &a,
        &out,
        &["--shard-index", "0", "--shard-count", "3", "--resume"],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&journal).unwrap(), before);

    // The same file resumes it.
    let o = sweep(&a, &out, &args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("sweep-shard-1-of-3.csv").is_file());
}

/// A journaled row goes into sweep.csv as it is: a flipped digit in a drawn value or a
/// metric, or another controller, is refused by --resume naming the journal, run and column.
#[test]
fn resume_refuses_a_journal_row_whose_cells_the_sweep_did_not_write() {
    let (tmp, file) = temp_file("a.toml", sweep_file(7));
    let out = tmp.path().join("o");
    let mut child = start_and_wait(&file, &out, "sweep.journal", &[], 4);
    child.kill().unwrap();
    child.wait().unwrap();
    let journal = out.join("sweep.journal");
    let text = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let header: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    let columns: Vec<String> = serde_json::from_value(header["columns"].clone()).unwrap();
    let row: Vec<String> = serde_json::from_str(lines[1]).unwrap();
    let id = row[0].clone();
    for column in ["controller", columns[3].as_str(), "theta.rms"] {
        let j = columns.iter().position(|c| c == column).unwrap();
        let mut bad = row.clone();
        bad[j] = match column {
            "controller" => "someone-else".into(),
            "theta.rms" => "abc".into(),
            _ => format!("{}1", bad[j].trim_end_matches('0')),
        };
        let mut edited: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        edited[1] = serde_json::to_string(&bad).unwrap();
        std::fs::write(&journal, edited.join("\n") + "\n").unwrap();
        let o = sweep(&file, &out, &["--resume"]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{column}: {err}");
        assert!(
            err.contains("sweep.journal")
                && err.contains(&format!("run {id}"))
                && err.contains(&format!("column {column}")),
            "{column}: {err}"
        );
        assert!(!out.join("sweep.csv").exists(), "{column}");
    }
}
