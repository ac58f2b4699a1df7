//! Sweep files and run expansion: the run-id order, draws that depend on the seed and the
//! draw alone (not on sharding, thread count or completion order), the checks that reject a
//! bad file before anything runs, failing runs recorded as rows, and runs that repeat alone.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use helictl_scenario::Scenario;
use helictl_sim::run;
use helictl_study::sweep::{
    self, Distribution, RunRecord, RunStatus, Selection, Sweep, SweepError, draw_rng,
};
use helictl_testkit::{assert_names_all, fixture_text};
use rand_core::Rng;
use toml::Value;

fn parse(text: &str) -> Sweep {
    Sweep::from_toml(text, "test.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

fn parse_err(text: &str) -> SweepError {
    Sweep::from_toml(text, "test.toml", Path::new(".")).unwrap_err()
}

/// 2 × 3 grid, 2 draws, 2 controllers = 24 runs (the fixture `ordered.toml`).
fn ordered() -> String {
    fixture_text("ordered.toml")
}

/// A small sweep of ~0.3 s runs: 7 draws of one controller in a funnel (the fixture
/// `small-scalar-bounds.toml`).
fn small() -> Sweep {
    parse(&fixture_text("small-scalar-bounds.toml"))
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}

/// Every record of `selection`, in the order the sink receives them.
fn collect(sw: &Sweep, selection: &Selection, threads: usize) -> Vec<RunRecord> {
    let mut out = Vec::new();
    sweep::execute(sw, selection, &pool(threads), None, None, |r| {
        out.push(r);
        Ok(())
    })
    .unwrap();
    out
}

/// The row cells without the shard column.
fn row(sw: &Sweep, r: &RunRecord) -> Vec<String> {
    let mut c = sw.cells(r, 0);
    c.remove(1);
    c
}

#[test]
fn run_ids_put_the_controller_fastest_then_the_draw_then_the_grid_point() {
    let sw = parse(&ordered());
    assert_eq!(sw.grid_points(), 6);
    assert_eq!(sw.draws, 2);
    assert_eq!(sw.total_runs(), 24);
    let ctrl = ["proposed", "finite-time"];
    let k21 = [4, 8];
    let eps = [0.1, 0.2, 0.3];
    for id in 0..24u64 {
        let s = sw.spec(id).unwrap();
        let (c, draw, point) = (id % 2, (id / 2) % 2, id / 4);
        assert_eq!(s.run_id, id);
        assert_eq!(s.controller, ctrl[c as usize]);
        assert_eq!((s.point, s.draw), (point, draw));
        // Odometer: the last grid varies fastest.
        assert_eq!(s.values[0].1, Value::Integer(k21[(point / 3) as usize]));
        assert_eq!(s.values[1].1, Value::Float(eps[(point % 3) as usize]));
        assert_eq!(s.values[2].0, "initial.q1");
    }
    assert!(matches!(
        sw.spec(24),
        Err(SweepError::RunId {
            run_id: 24,
            total: 24
        })
    ));
    assert_eq!(
        sw.value_columns(),
        [
            "controller.proposed.k21",
            "quantizer.epsilon",
            "initial.q1[0]",
            "initial.q1[1]"
        ]
    );
    let cols = sw.columns();
    assert_eq!(&cols[..3], ["run_id", "shard", "controller"]);
    assert_eq!(&cols[cols.len() - 2..], ["status", "message"]);
    assert!(cols.contains(&"theta.rms".to_string()) && cols.contains(&"min_margin".to_string()));
}

#[test]
fn draws_depend_on_the_seed_and_the_draw_only() {
    let sw = parse(&ordered());
    let q1 = |id: u64| sw.spec(id).unwrap().values[2].1.clone();
    // Same draw: equal for both controllers and every grid point (common random numbers).
    for id in 0..24 {
        let draw = (id / 2) % 2;
        assert_eq!(q1(id), q1(2 * draw), "run {id}");
    }
    assert_ne!(q1(0), q1(2));
    // Asking in any order gives the same values.
    let forward: Vec<Value> = (0..24).map(q1).collect();
    let backward: Vec<Value> = (0..24).rev().map(q1).collect();
    assert!(forward.iter().eq(backward.iter().rev()));
    // A different master seed changes the draws; the generator is keyed by (seed, draw).
    let other = parse(&ordered().replace("seed = 11", "seed = 12"));
    assert_ne!(other.spec(0).unwrap().values[2].1, q1(0));
    assert_eq!(
        draw_rng(11, 1).next_u64(),
        draw_rng(11, 1).next_u64(),
        "deterministic"
    );
    assert_ne!(draw_rng(11, 1).next_u64(), draw_rng(11, 2).next_u64());
    assert_ne!(draw_rng(11, 1).next_u64(), draw_rng(12, 1).next_u64());
    // Adding controllers or grid points does not change draw m.
    let fewer = parse(&ordered().replace(
        "controllers = [\"proposed\", \"finite-time\"]",
        "controllers = [\"finite-time\"]",
    ));
    assert_eq!(fewer.spec(1).unwrap().values[2].1, q1(2));
}

#[test]
fn distributions_stay_in_their_ranges() {
    let sw = parse(
        r#"
scenario = "paper-sim"
seed = 3
[monte_carlo]
draws = 2000
[[random]]
key = "initial.q1"
dist = "uniform"
low = [-0.3, 0.1]
high = [0.3, 0.2]
[[random]]
key = "true_plant.scale.m"
dist = "scale"
rel = 0.3
[[random]]
key = "quantizer.epsilon"
dist = "normal"
mean = 0.2
std = 0.01
[[random]]
key = "initial.q2"
dist = "scale"
rel = [0.5, 0.0]
"#,
    );
    assert_eq!(sw.value_columns().len(), 6);
    match &sw.random[1].dist {
        Distribution::Scale { base, rel } => {
            assert_eq!(base, &[1.0]);
            assert_eq!(rel, &[0.3]);
        }
        other => panic!("{other:?}"),
    }
    let (mut sum, mut sum2) = (0.0, 0.0);
    let n = sw.draws;
    for m in 0..n {
        let v = sw.draw_values(m);
        let q1 = v[0].1.as_array().unwrap();
        let (a, b) = (q1[0].as_float().unwrap(), q1[1].as_float().unwrap());
        assert!((-0.3..0.3).contains(&a) && (0.1..0.2).contains(&b));
        let m_scale = v[1].1.as_float().unwrap();
        assert!((0.7..1.3).contains(&m_scale), "{m_scale}");
        let e = v[2].1.as_float().unwrap();
        sum += e;
        sum2 += e * e;
        // initial.q2 defaults to [0.01, 0.01]: ±50 % on the first, exact on the second.
        let q2 = v[3].1.as_array().unwrap();
        assert!((0.005..0.015).contains(&q2[0].as_float().unwrap()));
        assert_eq!(q2[1].as_float().unwrap(), 0.01);
    }
    let mean = sum / n as f64;
    let std = (sum2 / n as f64 - mean * mean).sqrt();
    assert!((mean - 0.2).abs() < 1e-3, "{mean}");
    assert!((std - 0.01).abs() < 1e-3, "{std}");
}

#[test]
fn results_do_not_depend_on_threads_or_shards() {
    let sw = small();
    sw.check().unwrap();
    assert_eq!(sw.total_runs(), 7);
    let all = collect(&sw, &Selection::all(7), 1);
    let ids: Vec<u64> = all.iter().map(|r| r.spec.run_id).collect();
    assert_eq!(ids, (0..7).collect::<Vec<_>>());
    assert!(all.iter().all(|r| r.status == RunStatus::Ok), "{all:?}");
    let rows: Vec<Vec<String>> = all.iter().map(|r| row(&sw, r)).collect();
    let two: Vec<Vec<String>> = collect(&sw, &Selection::all(7), 2)
        .iter()
        .map(|r| row(&sw, r))
        .collect();
    assert_eq!(rows, two);
    // Three shards: run r in shard r mod 3, each in order; together every run once.
    let mut union = vec![None; 7];
    for i in 0..3 {
        let sel = Selection::shard(7, i, 3);
        assert_eq!(sel.len, [3, 2, 2][i as usize]);
        let part = collect(&sw, &sel, 2);
        for r in &part {
            assert_eq!(r.spec.run_id % 3, i);
            assert!(union[r.spec.run_id as usize].is_none());
            union[r.spec.run_id as usize] = Some(row(&sw, r));
        }
    }
    let union: Vec<Vec<String>> = union.into_iter().map(Option::unwrap).collect();
    assert_eq!(union, rows);
    // One run alone.
    let alone = collect(&sw, &Selection::only(4), 1);
    assert_eq!(row(&sw, &alone[0]), rows[4]);
    // More shards than runs: the extra shards are empty.
    assert_eq!(Selection::shard(7, 8, 9).len, 0);
}

#[test]
fn a_run_told_to_stop_is_abandoned_and_a_stopping_sweep_hands_on_nothing_it_did_not_finish() {
    let sw = small();
    let stopped = AtomicBool::new(true);
    assert!(sw.run_until(0, false, &stopped).unwrap().is_none());
    let go = AtomicBool::new(false);
    let (rec, _) = sw.run_until(3, false, &go).unwrap().unwrap();
    assert_eq!(row(&sw, &rec), row(&sw, &sw.run(3, false).unwrap().0));
    // The flag set as run 0 finishes: with the runs in flight abandoned, what the sink gets
    // is a prefix of the sweep, run 0 at least, each row the run's own. (Set as the first
    // run to finish does, the sink may rightly get nothing: run 1 can finish first, and
    // run 0, still in flight, is abandoned.)
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let flag = AtomicBool::new(false);
    let hook = |r: &RunRecord| {
        if r.spec.run_id == 0 {
            flag.store(true, Ordering::Relaxed);
        }
    };
    let list = sweep::RunList::Selection(Selection::all(sw.total_runs()));
    let mut got = Vec::new();
    let stop = sweep::Stop::abandoning(&flag);
    let n = sweep::execute_list(&sw, &list, &pool, None, Some(&hook), stop, |r| {
        got.push(r);
        Ok(())
    })
    .unwrap();
    assert!(n >= 1 && n < sw.total_runs(), "{n} of {}", sw.total_runs());
    assert_eq!(got.len() as u64, n);
    for (k, r) in got.iter().enumerate() {
        assert_eq!(r.spec.run_id, k as u64);
        assert_eq!(row(&sw, r), row(&sw, &sw.run(k as u64, false).unwrap().0));
    }
}

#[test]
fn a_run_repeats_from_the_scenario_and_its_overrides() {
    let sw = small();
    for id in [0, 6] {
        let (rec, _) = sw.run(id, false).unwrap();
        let spec = sw.spec(id).unwrap();
        let mut s = Scenario::load(&sw.scenario, &sw.overrides(&spec)).unwrap();
        s.select_controller(&spec.controller).unwrap();
        s.validate().unwrap();
        let alone = run::run(&s, &s.controllers[0], None).unwrap();
        assert_eq!(
            rec.summary.as_ref().unwrap().metrics,
            alone.summary.metrics,
            "run {id}"
        );
    }
}

#[test]
fn the_sink_gets_every_run_in_order_beyond_the_reorder_window() {
    let n = sweep::REORDER_WINDOW + 500;
    let sw = parse(&format!(
        r#"
scenario = "paper-sim"
set = ["sim.duration=0.002"]
controllers = ["pd"]
[monte_carlo]
draws = {n}
[[random]]
key = "initial.q2"
dist = "uniform"
low = -0.01
high = 0.01
"#
    ));
    let mut next = 0;
    let mut seen = 0u64;
    sweep::execute(
        &sw,
        &Selection::all(n),
        &pool(2),
        None,
        Some(&|_: &RunRecord| {}),
        |r| {
            assert_eq!(r.spec.run_id, next);
            next += 1;
            seen += 1;
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(seen, n);
}

#[test]
fn a_failing_run_is_a_row_and_the_sweep_goes_on() {
    // c = 0.02: the second start has ‖z1(0)‖ = 0.5·√2 > c for the constrained controller.
    let sw = parse(
        r#"
scenario = "paper-sim"
set = ["sim.duration=0.1"]
controllers = ["proposed", "pd"]
[[grid]]
key = "initial.q1"
values = [[0.0, 0.0], [0.5, 0.5], [0.001, 0.0]]
"#,
    );
    sw.check().unwrap();
    let recs = collect(&sw, &Selection::all(sw.total_runs()), 2);
    let status: Vec<RunStatus> = recs.iter().map(|r| r.status).collect();
    use RunStatus::{Error, Ok};
    assert_eq!(status, [Ok, Ok, Error, Ok, Ok, Ok]);
    let bad = &recs[2];
    assert!(
        bad.message.contains("‖z1(0)‖") && bad.message.contains("proposed"),
        "{}",
        bad.message
    );
    let cells = sw.cells(bad, 0);
    assert_eq!(cells[cells.len() - 2], "error");
    assert!(cells[5..cells.len() - 2].iter().all(String::is_empty));
    assert_eq!(&cells[3..5], ["0.5", "0.5"]);
}

/// Each bad file is rejected, the message naming every word of its case.
#[test]
fn bad_files_are_rejected_with_the_key() {
    let mc =
        "scenario = \"paper-sim\"\n[monte_carlo]\ndraws = 3\n[[random]]\nkey = \"initial.q1\"\n";
    let cases: [(String, &[&str]); 12] = [
        ("scenario = \"paper-sim\"\nsed = 1\n".into(), &["sed", "line 2"]),
        (
            "scenario = \"paper-sim\"\n[[grid]]\nkey = \"a\"\nvalue = [1]\n".into(),
            &["value"],
        ),
        ("scenario = \"no-such-preset\"\n".into(), &["no-such-preset"]),
        (
            "scenario = \"paper-sim\"\ncontrollers = [\"lqr\"]\n".into(),
            &["controllers[0]", "lqr", "finite-time"],
        ),
        (
            "scenario = \"paper-sim\"\n[[random]]\nkey = \"initial.q1\"\ndist = \"uniform\"\nlow = 0\nhigh = 1\n"
                .into(),
            &["monte_carlo"],
        ),
        (
            format!("{mc}dist = \"uniform\"\nlow = 0\nhigh = 1\nmean = 0\n"),
            &["random[0].mean", "low, high"],
        ),
        (
            format!("{mc}dist = \"uniform\"\nlow = 1\nhigh = 0\n"),
            &["random[0].high"],
        ),
        (
            format!("{mc}dist = \"normal\"\nmean = 0\nstd = -1\n"),
            &["random[0].std"],
        ),
        (format!("{mc}dist = \"gamma\"\n"), &["gamma"]),
        (
            format!(
                "{mc}dist = \"scale\"\nrel = 0.1\n[[grid]]\nkey = \"initial.q1\"\nvalues = [[0, 0]]\n"
            ),
            &["swept twice"],
        ),
        (
            "scenario = \"paper-sim\"\n[[grid]]\nkey = \"sim.duration\"\nvalues = [1, [2, 3]]\n"
                .into(),
            &["grid[0].values[1]"],
        ),
        ("scenario = \"paper-ic\"\n".into(), &["case", "q0=0.30"]),
    ];
    for (text, words) in &cases {
        assert_names_all(&parse_err(text).to_string(), words);
    }
    // bounds of different lengths: invalid, whatever the message
    let e = parse_err(&format!(
        "{mc}dist = \"uniform\"\nlow = [0, 0, 0]\nhigh = [1, 1]\n"
    ));
    assert!(matches!(e, SweepError::Invalid { .. }), "{e}");
}

#[test]
fn a_bad_key_path_fails_the_check_as_run_0() {
    let sw = parse("scenario = \"paper-sim\"\n[[grid]]\nkey = \"initial.q3\"\nvalues = [[0, 0]]\n");
    let e = sw.check().unwrap_err().to_string();
    assert!(e.starts_with("run 0") && e.contains("q3"), "{e}");
    // A bad value deeper in a grid is caught too, before anything runs.
    let sw = parse(
        "scenario = \"paper-sim\"\n[[grid]]\nkey = \"quantizer.kind\"\nvalues = [\"none\", \"logarithmic\", \"cubic\"]\n",
    );
    let e = sw.check().unwrap_err().to_string();
    assert!(e.contains("grid[0]") && e.contains("cubic"), "{e}");
    // A bad base value is bad input.
    let sw = parse("scenario = \"paper-sim\"\nset = [\"quantizer.epsilon=1.5\"]\n");
    let e = sw.check().unwrap_err().to_string();
    assert!(
        e.contains("base scenario") && e.contains("quantizer.epsilon"),
        "{e}"
    );
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("helictl-sweep-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_scenario_path_is_relative_to_the_sweep_file_and_cases_apply_last() {
    let dir = temp_dir("relative");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    let scenario = Scenario::load("paper-ic", &[]).unwrap().to_resolved_toml();
    std::fs::write(dir.join("sub/base.toml"), scenario).unwrap();
    let file = dir.join("sub/s.toml");
    std::fs::write(
        &file,
        "scenario = \"base.toml\"\ncase = \"q0=0.06\"\nset = [\"sim.duration=0.05\"]\n[[grid]]\nkey = \"controller.proposed.k21\"\nvalues = [4, 6]\n",
    )
    .unwrap();
    let sw = Sweep::load(&file).unwrap();
    assert_eq!(Path::new(&sw.scenario), dir.join("sub/base.toml"));
    sw.check().unwrap();
    let s = sw.scenario_for(&sw.spec(1).unwrap()).unwrap();
    assert_eq!(s.initial.q1, [0.06, 0.06]);
    assert_eq!(s.sim.duration, 0.05);
    // A swept key that the case sets would be hidden by it.
    std::fs::write(
        &file,
        "scenario = \"base.toml\"\ncase = \"q0=0.06\"\n[[grid]]\nkey = \"initial.q1\"\nvalues = [[0, 0]]\n",
    )
    .unwrap();
    let e = Sweep::load(&file).unwrap_err().to_string();
    assert!(e.contains("set by case"), "{e}");
    // The file hash follows the bytes of the file.
    let h1 = Sweep::from_toml("scenario = \"paper-sim\"\n", "a", &dir)
        .unwrap()
        .file_sha256;
    let h2 = Sweep::from_toml("scenario = \"paper-sim\"  # x\n", "a", &dir)
        .unwrap()
        .file_sha256;
    assert_ne!(h1, h2);
    assert_eq!(h1.len(), 64);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_shipped_sweeps_load_and_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps");
    for (name, runs) in [("fixed-time-ic.toml", 400), ("robustness.toml", 400)] {
        let sw = Sweep::load(&root.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        sw.check().unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(sw.total_runs(), runs, "{name}");
        assert_eq!(sw.controllers, ["proposed", "finite-time"]);
    }
    // Every start of the initial-condition box is feasible for the constrained controller.
    let sw = Sweep::load(&root.join("fixed-time-ic.toml")).unwrap();
    for id in (0..sw.total_runs()).step_by(2) {
        let s = sw.scenario_for(&sw.spec(id).unwrap()).unwrap();
        s.validate().unwrap_or_else(|e| panic!("run {id}: {e}"));
    }
}

/// A device or a directory named as a sweep file is refused without being read (reading
/// `/dev/zero` whole would never end and fill memory).
#[test]
fn a_sweep_file_that_is_not_a_regular_file_is_refused_at_once() {
    for p in ["/dev/zero", "/tmp"] {
        let e = helictl_study::sweep::Sweep::load(std::path::Path::new(p)).unwrap_err();
        let m = e.to_string();
        assert!(m.contains(p) && m.contains("not a regular file"), "{m}");
    }
}

/// A sink's failure is a typed error: the sweep stops with `SweepError::Output` for the run
/// being written, whose error is the sink's own (here an I/O error), with its message.
#[test]
fn a_failing_sink_stops_the_sweep_with_its_typed_error() {
    let sw = small();
    let e = sweep::execute(&sw, &Selection::all(7), &pool(2), None, None, |r| {
        if r.spec.run_id == 2 {
            Err(sweep::SinkError::row(std::io::Error::other("disk full")))
        } else {
            Ok(())
        }
    })
    .unwrap_err();
    assert_eq!(e.to_string(), "run 2: disk full");
    let SweepError::Output { run_id, error } = &e else {
        panic!("{e:?}");
    };
    assert_eq!(*run_id, 2);
    assert!(matches!(error, sweep::SinkError::Row(_)));
    let io = error.error().downcast_ref::<std::io::Error>().unwrap();
    assert_eq!(io.kind(), std::io::ErrorKind::Other);

    let write = |id: u64, _: &helictl_control::trace::Trace| {
        if id == 1 {
            Err(sweep::SinkError::trace("no room for the trace"))
        } else {
            Ok(())
        }
    };
    let e = sweep::execute(
        &sw,
        &Selection::all(7),
        &pool(1),
        Some(&write),
        None,
        |_| Ok(()),
    )
    .unwrap_err();
    assert_eq!(e.to_string(), "run 1: no room for the trace");
    assert!(matches!(
        e,
        SweepError::Output {
            run_id: 1,
            error: sweep::SinkError::Trace(_)
        }
    ));
}
