//! `helictl sweep` and `helictl merge` end to end: shards that merge into the unsharded
//! sweep row for row, merges refused for shards of different sweeps or missing shards, a run
//! repeated alone (by `--only` and by the printed `helictl run` line), failing runs recorded
//! as rows, bad input rejected before anything is written, and the Slurm script of
//! docs/sweeps-on-a-cluster.md run with simulated array variables.

use std::path::{Path, PathBuf};

use helictl_testkit::files::TempDir;
use helictl_testkit::read::file_names;
use helictl_testkit::{
    assert_ok, fixture_text, helictl, helictl_exits, path_arg, temp_fixture, write_file,
};

/// The sweep of most tests here: 7 runs of 0.5 s, one constrained controller in a funnel,
/// 7 random starts and masses (`seed = 9`).
const SMALL: &str = "small.toml";

/// The rows of a CSV file (header first).
fn rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    r.records()
        .map(|rec| rec.unwrap().iter().map(str::to_string).collect())
        .collect()
}

/// Rows without the shard column (column 1).
fn without_shard(mut rows: Vec<Vec<String>>) -> Vec<Vec<String>> {
    assert_eq!(rows[0][..2], ["run_id", "shard"]);
    for r in &mut rows {
        r.remove(1);
    }
    rows
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

fn sweep_ok(args: &[&str], file: &Path, out: &Path) -> String {
    let o = helictl()
        .arg("sweep")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert_ok(&o, &format!("sweep {args:?}"));
    String::from_utf8(o.stdout).unwrap()
}

/// Shards `indices` of `count` of the sweep `file`, into `out` (each must exit 0).
fn sweep_shards(file: &Path, out: &Path, count: &str, indices: &[&str]) {
    for i in indices {
        sweep_ok(
            &["--shard-index", i, "--shard-count", count, "-q"],
            file,
            out,
        );
    }
}

/// [`SMALL`] in a temporary directory, sharded as [`sweep_shards`] into its folder `out`: the
/// directory, the sweep file and the shards' folder.
fn small_shards(out: &str, count: &str, indices: &[&str]) -> (TempDir, PathBuf, PathBuf) {
    let (tmp, file) = temp_fixture(SMALL);
    let out = tmp.path().join(out);
    sweep_shards(&file, &out, count, indices);
    (tmp, file, out)
}

fn merge(args: &[&Path]) -> std::process::Output {
    helictl().arg("merge").args(args).output().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn three_shards_merge_into_the_unsharded_sweep_row_for_row() {
    let (tmp, file) = temp_fixture(SMALL);
    let all = tmp.path().join("all");
    sweep_ok(&["--jobs", "2", "-q"], &file, &all);
    let whole = rows(&all.join("sweep.csv"));
    assert_eq!(whole.len(), 1 + 7);
    let status = col(&whole[0], "status");
    assert!(whole[1..].iter().all(|r| r[status] == "ok"), "{whole:?}");
    let info = json(&all.join("sweep.json"));
    assert_eq!(info["shard_count"], 1);
    assert_eq!(info["runs_total"], 7);
    assert_eq!(info["sweep_sha256"].as_str().unwrap().len(), 64);

    // Shard 0 from the flags, 1 from Slurm's variables, 2 from a Kubernetes Indexed Job's.
    let shards = tmp.path().join("shards");
    sweep_shards(&file, &shards, "3", &["0"]);
    let o = helictl()
        .arg("sweep")
        .arg(&file)
        .arg("--out")
        .arg(&shards)
        .args(["--jobs", "1", "-q"])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert_ok(&o, "shard 1 from Slurm's variables");
    let o = helictl()
        .arg("sweep")
        .arg(&file)
        .arg("--out")
        .arg(&shards)
        .arg("-q")
        .env("JOB_COMPLETION_INDEX", "2")
        .env("HELICTL_SHARD_COUNT", "3")
        .output()
        .unwrap();
    assert_ok(&o, "shard 2 from a Kubernetes Indexed Job's");
    for i in 0..3u64 {
        let part = rows(&shards.join(format!("sweep-shard-{i}-of-3.csv")));
        assert_eq!(part[0], whole[0]);
        for r in &part[1..] {
            assert_eq!(r[0].parse::<u64>().unwrap() % 3, i);
            assert_eq!(r[1], i.to_string());
        }
        let info = json(&shards.join(format!("sweep-shard-{i}-of-3.json")));
        assert_eq!(
            (info["shard_index"].as_u64(), info["shard_count"].as_u64()),
            (Some(i), Some(3))
        );
    }
    let o = merge(&[&shards]);
    assert_ok(&o, "merge");
    let merged = rows(&shards.join("sweep.csv"));
    assert_eq!(without_shard(merged), without_shard(whole));
    let info = json(&shards.join("sweep.json"));
    assert_eq!(info["merged_from"], 3);
    assert_eq!(info["ok"], 7);
}

#[test]
fn merge_refuses_shards_of_different_sweeps_and_missing_shards() {
    let (tmp, file, out) = small_shards("res", "3", &["0", "1"]);
    // Missing shard 2.
    let o = merge(&[&out]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing shard(s) 2 of 3"), "{err}");
    assert!(!out.join("sweep.csv").exists());

    // Shard 2 of an edited sweep file (same runs, different bytes).
    write_file(tmp.path(), SMALL, fixture_text(SMALL) + "# edited\n");
    sweep_shards(&file, &out, "3", &["2"]);
    let o = merge(&[&out]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("different sweeps") && err.contains("SHA-256"),
        "{err}"
    );
    assert!(!out.join("sweep.csv").exists());

    // A shard of a different split of the same sweep.
    let other = tmp.path().join("other");
    write_file(tmp.path(), SMALL, fixture_text(SMALL));
    sweep_shards(&file, &other, "3", &["2"]);
    sweep_shards(&file, &other, "2", &["1"]);
    let o = merge(&[
        &out.join("sweep-shard-0-of-3.csv"),
        &out.join("sweep-shard-1-of-3.csv"),
        &other.join("sweep-shard-1-of-2.csv"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shard count"), "{err}");

    // The right three files merge.
    let target = tmp.path().join("merged.csv");
    let o = helictl()
        .arg("merge")
        .arg(out.join("sweep-shard-0-of-3.csv"))
        .arg(out.join("sweep-shard-1-of-3.csv"))
        .arg(other.join("sweep-shard-2-of-3.csv"))
        .arg("--out")
        .arg(&target)
        .output()
        .unwrap();
    assert_ok(&o, "merge of the right three files");
    assert_eq!(rows(&target).len(), 8);

    // A shard whose rows were tampered with (a run id twice).
    let p = out.join("sweep-shard-1-of-3.csv");
    let mut text = std::fs::read_to_string(&p).unwrap();
    let first_row = text.lines().nth(1).unwrap().to_string();
    text.push_str(&first_row);
    text.push('\n');
    std::fs::write(&p, text).unwrap();
    let o = helictl()
        .arg("merge")
        .arg(out.join("sweep-shard-0-of-3.csv"))
        .arg(&p)
        .arg(other.join("sweep-shard-2-of-3.csv"))
        .arg("--out")
        .arg(tmp.path().join("bad.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!tmp.path().join("bad.csv").exists());
}

#[test]
fn a_run_alone_gives_the_same_row_and_the_printed_run_line_the_same_metrics() {
    let (tmp, file) = temp_fixture(SMALL);
    let out = tmp.path().join("o");
    let stdout = sweep_ok(&[], &file, &out);
    let whole = rows(&out.join("sweep.csv"));
    for id in [0usize, 4] {
        sweep_ok(&["--only", &id.to_string(), "-q"], &file, &out);
        let alone = rows(&out.join(format!("sweep-run-{id}.csv")));
        assert_eq!(alone.len(), 2);
        assert_eq!(
            without_shard(alone)[1],
            without_shard(whole.clone())[1 + id]
        );
    }
    // The printed reproduction lines.
    assert!(stdout.contains("--only"), "{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("helictl run "))
        .unwrap_or_else(|| panic!("no run line in {stdout}"));
    let id: usize = stdout
        .lines()
        .find_map(|l| l.strip_prefix("reproduce run "))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    let bin = assert_cmd::cargo::cargo_bin("helictl");
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let run_dir = tmp.path().join("alone");
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!("{} --out '{}' -q", line.trim(), run_dir.display()))
        .env("PATH", path)
        .output()
        .unwrap();
    assert_ok(&o, line);
    let summary = json(&run_dir.join("summary.json"));
    let h = &whole[0];
    for metric in ["theta.rms", "psi.itae", "min_margin"] {
        let (axis, name) = metric.split_once('.').unwrap_or(("", metric));
        let v = if axis.is_empty() {
            &summary["metrics"][name]
        } else {
            &summary["metrics"][axis][name]
        };
        let cell: f64 = whole[1 + id][col(h, metric)].parse().unwrap();
        // serde_json's default float parser may be one ulp off; the values are the same.
        let v = v.as_f64().unwrap();
        assert!(
            (v - cell).abs() <= 4.0 * f64::EPSILON * cell.abs(),
            "{metric}: {v} vs {cell}"
        );
    }
}

#[test]
fn a_failing_run_is_a_row_with_its_error_and_the_sweep_exits_0() {
    // c = 0.02 and a start at ‖z1(0)‖ = 0.5·√2: infeasible for the constrained controller.
    let (tmp, file) = temp_fixture("bad-start.toml");
    let out = tmp.path().join("o");
    let stdout = sweep_ok(&[], &file, &out);
    let r = rows(&out.join("sweep.csv"));
    let (status, message) = (col(&r[0], "status"), col(&r[0], "message"));
    let got: Vec<&str> = r[1..].iter().map(|x| x[status].as_str()).collect();
    assert_eq!(got, ["ok", "ok", "error", "ok"]);
    assert!(r[3][message].contains("‖z1(0)‖"), "{}", r[3][message]);
    assert!(r[3][col(&r[0], "theta.rms")].is_empty());
    assert!(
        stdout.contains("proposed: 1 ok, 0 incomplete, 1 error"),
        "{stdout}"
    );
    assert!(
        stdout.contains("reproduce run 2 (first run with status error)"),
        "{stdout}"
    );
    assert_eq!(json(&out.join("sweep.json"))["error"], 1);
}

#[test]
fn bad_input_exits_2_before_anything_is_written() {
    let tmp = helictl_testkit::temp_dir();
    let small = fixture_text(SMALL);
    let cases: [(&str, &[&str], &str); 6] = [
        ("scenario = \"paper-sim\"\nsed = 1\n", &[], "sed"),
        (
            "scenario = \"paper-sim\"\n[[grid]]\nkey = \"initial.q3\"\nvalues = [[0, 0]]\n",
            &[],
            "run 0",
        ),
        (
            "scenario = \"paper-sim\"\n[[grid]]\nkey = \"controller.lqr.k\"\nvalues = [1]\n",
            &[],
            "lqr",
        ),
        (&small, &["--only", "7"], "--only 7"),
        (
            &small,
            &["--shard-index", "3", "--shard-count", "3"],
            "out of range",
        ),
        (&small, &["--shard-index", "1"], "shard count"),
    ];
    for (k, (text, args, needle)) in cases.iter().enumerate() {
        let file = write_file(tmp.path(), &format!("b{k}.toml"), text);
        let out = tmp.path().join(format!("o{k}"));
        let o = helictl()
            .arg("sweep")
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .args(*args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k}: {err}");
        assert!(err.contains(needle), "case {k}: {err}");
        assert!(!out.exists(), "case {k} wrote {}", out.display());
    }
    let o = merge(&[tmp.path()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no shard files"));
}

#[test]
fn keep_traces_writes_one_trace_per_run() {
    let (tmp, file) = temp_fixture(SMALL);
    let out = tmp.path().join("o");
    sweep_ok(&["--keep-traces", "--jobs", "2", "-q"], &file, &out);
    for id in 0..7 {
        let t = std::fs::read_to_string(out.join(format!("traces/run-{id}.csv"))).unwrap();
        assert!(t.starts_with("t,theta,psi,"), "{id}");
        assert_eq!(t.lines().count(), 1 + 500);
    }
    let names = file_names(&out.join("traces"));
    assert_eq!(names.len(), 7, "{names:?}");
}

#[test]
fn the_slurm_script_shards_by_the_array_variables_and_merges() {
    let (tmp, file) = temp_fixture(SMALL);
    let all = tmp.path().join("all");
    sweep_ok(&["-q"], &file, &all);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-sweep.sh");
    let bin = assert_cmd::cargo::cargo_bin("helictl");
    let results = tmp.path().join("results");
    for task in 0..4 {
        let mut c = std::process::Command::new("bash");
        c.arg(&script);
        for v in helictl_study::sweep::SCHEDULER_VARIABLES
            .iter()
            .chain(&["SLURM_CPUS_PER_TASK"])
        {
            c.env_remove(v);
        }
        let o = c
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "4")
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_CPUS_PER_TASK", "2")
            .env("SWEEP", &file)
            .env("OUT", &results)
            .env("HELICTL", &bin)
            .output()
            .unwrap();
        assert_ok(&o, &format!("task {task}"));
        assert!(
            results
                .join(format!("sweep-shard-{task}-of-4.csv"))
                .is_file()
        );
    }
    let o = merge(&[&results]);
    assert_ok(&o, "merge");
    assert_eq!(
        without_shard(rows(&results.join("sweep.csv"))),
        without_shard(rows(&all.join("sweep.csv")))
    );
}

/// Every corrupted cell of a shard is refused with file, line and column, and so is a
/// sidecar whose counts disagree with its table.
#[test]
fn merge_refuses_each_corrupted_cell_naming_file_line_and_column() {
    let (tmp, _file, clean) = small_shards("clean", "2", &["0", "1"]);
    let shard0 = "sweep-shard-0-of-2.csv";
    let text = std::fs::read_to_string(clean.join(shard0)).unwrap();
    let header: Vec<String> = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let corrupt = |name: &str, column: &str, value: &str| -> String {
        let dir = tmp.path().join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for f in std::fs::read_dir(&clean).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, dir.join(f.file_name().unwrap())).unwrap();
        }
        let c = col(&header, column);
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[2].split(',').map(String::from).collect();
        cells[c] = value.to_string();
        lines[2] = cells.join(",");
        std::fs::write(dir.join(shard0), lines.join("\n") + "\n").unwrap();
        let o = merge(&[&dir]);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(!dir.join("sweep.csv").exists(), "{name}");
        err
    };
    for (name, column, value) in [
        ("abc", "theta.rms", "abc"),
        ("nan", "psi.iae", "NaN"),
        ("status", "status", "okay"),
        ("shard", "shard", "1"),
    ] {
        let err = corrupt(name, column, value);
        assert!(
            err.contains("line 3") && err.contains(column),
            "{name}: {err}"
        );
    }
    // the controller and a drawn value are recomputed from the sweep file and the run id
    for (name, column, value) in [
        ("controller", "controller", "pd"),
        ("drawn", "true_plant.scale.m", "1.25"),
    ] {
        let err = corrupt(name, column, value);
        assert!(
            err.contains("line 3")
                && err.contains(column)
                && err.contains("not the value the sweep file gives run 2"),
            "{name}: {err}"
        );
    }
    // a flipped status: the sidecar's counts no longer agree
    let err = corrupt("flipped", "status", "error");
    assert!(err.contains("sidecar counts"), "{err}");
}

/// The sweep file is needed to check the rows: a moved one is found with --sweep, a
/// missing or edited one is refused.
#[test]
fn merge_needs_the_sweep_file_the_shards_ran() {
    let (tmp, file, shards) = small_shards("shards", "2", &["0", "1"]);
    let moved = tmp.path().join("moved.toml");
    std::fs::rename(&file, &moved).unwrap();
    let o = merge(&[&shards]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("small.toml") && err.contains("--sweep"),
        "{err}"
    );
    std::fs::write(&file, fixture_text(SMALL).replace("seed = 9", "seed = 10")).unwrap();
    let err = helictl_exits(2, ["merge", path_arg(&shards), "--sweep", path_arg(&file)]);
    assert!(
        err.contains("is not the sweep file the shards ran"),
        "{err}"
    );
    let o = helictl()
        .arg("merge")
        .arg(&shards)
        .arg("--sweep")
        .arg(&moved)
        .output()
        .unwrap();
    assert_ok(&o, "merge --sweep of the moved file");
    assert!(shards.join("sweep.csv").is_file());
}
