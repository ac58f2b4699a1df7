//! What the files of `run`, `compare` and `sweep --keep-traces` say, not only that they exist:
//! every trace row is the loop's sample (t = k·Ts, z1 = q1 − q_d, the PD law of Eq. 62 on the
//! recorded state, voltages within the limits), the summaries' metrics are those of the
//! traces written next to them, and `compare` and `sweep` write what `run` writes for the
//! same controller and values.

use helictl_testkit::read::json;
use helictl_testkit::{helictl_quiet_ok, path_arg, pd_run, temp_fixture};
use std::collections::HashMap;
use std::path::Path;

/// A trace.csv as columns by name.
struct Trace {
    rows: Vec<HashMap<String, f64>>,
}

fn read_trace(path: &Path) -> Trace {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect();
    Trace { rows }
}

impl Trace {
    fn col(&self, name: &str) -> Vec<f64> {
        self.rows.iter().map(|r| r[name]).collect()
    }
    fn rms(&self, name: &str) -> f64 {
        let v = self.col(name);
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
    fn max_abs(&self, name: &str) -> f64 {
        self.col(name).iter().fold(0.0, |m, x| m.max(x.abs()))
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn a_pd_run_writes_the_loops_samples_and_their_metrics() {
    let (_tmp, out) = helictl_testkit::temp_path("r");
    helictl_quiet_ok(&pd_run(&["sim.duration=0.5"]), &out);
    let tr = read_trace(&out.join("trace.csv"));
    assert_eq!(tr.rows.len(), 500);
    let (a_th, a_ps) = (std::f64::consts::PI / 18.0, std::f64::consts::PI / 12.0);
    for (k, r) in tr.rows.iter().enumerate() {
        let t = k as f64 * 1e-3;
        assert!(close(r["t"], t), "row {k}: t = {}", r["t"]);
        // the shipped reference and Eq. 24, from the recorded state
        assert!(close(r["theta_d"], a_th * t.sin()) && close(r["psi_d"], a_ps * t.sin()));
        assert_eq!(r["z11"], r["theta"] - r["theta_d"], "row {k}");
        assert_eq!(r["z12"], r["psi"] - r["psi_d"], "row {k}");
        assert_eq!(r["c"], 0.02);
        // Eq. 62 with K_p = 36, K_d = 40 on the recorded state (ideal sensor)
        let u1 = -36.0 * r["z11"] - 40.0 * (r["theta_dot"] - a_th * t.cos());
        let u2 = -36.0 * r["z12"] - 40.0 * (r["psi_dot"] - a_ps * t.cos());
        assert!(close(r["u1"], u1) && close(r["u2"], u2), "row {k}: u");
        // the applied voltage is a quantizer level near the command, within the limits
        for (u, q) in [(r["u1"], r["qu1"]), (r["u2"], r["qu2"])] {
            assert!(q.abs() <= 24.0, "row {k}: {q}");
            if u.abs() > 0.05 && u.abs() < 24.0 {
                assert!((q - u).abs() <= 0.1 * u.abs() + 1e-12, "row {k}: {u} → {q}");
            }
        }
        assert_eq!((r["theta_hat_norm"], r["delta_hat"]), (0.0, 0.0));
    }
    // the initial state of the scenario
    assert_eq!(
        [tr.rows[0]["theta"], tr.rows[0]["psi_dot"]],
        [0.01, 0.01],
        "paper-sim starts at 0.01"
    );
    let s = json(&out.join("summary.json"));
    let m = &s["metrics"];
    for (axis, col) in [("theta", "z11"), ("psi", "z12")] {
        let rms = m[axis]["rms"].as_f64().unwrap();
        assert!((rms - tr.rms(col)).abs() <= 1e-12 * rms, "{axis} rms {rms}");
        assert_eq!(m[axis]["max_abs"].as_f64().unwrap(), tr.max_abs(col));
    }
    let outside = tr
        .rows
        .iter()
        .filter(|r| (r["z11"].powi(2) + r["z12"].powi(2)).sqrt() >= r["c"])
        .count();
    assert!(outside > 0, "PD leaves c = 0.02 on paper-sim");
    assert_eq!(m["violations"].as_u64().unwrap() as usize, outside);
}

#[test]
fn compare_writes_for_each_controller_what_run_writes_and_tabulates_its_metrics() {
    let (tmp, out) = helictl_testkit::temp_path("c");
    let table = helictl_quiet_ok(&["compare", "paper-sim", "--set", "sim.duration=0.3"], &out);
    let all = json(&out.join("compare.json"));
    for (i, c) in ["proposed", "pd", "finite-time"].iter().enumerate() {
        let alone = tmp.path().join(format!("alone-{c}"));
        helictl_quiet_ok(
            &[
                "run",
                "paper-sim",
                "--controller",
                c,
                "--set",
                "sim.duration=0.3",
            ],
            &alone,
        );
        assert_eq!(
            std::fs::read(out.join(c).join("trace.csv")).unwrap(),
            std::fs::read(alone.join("trace.csv")).unwrap(),
            "{c}: compare's trace differs from run's"
        );
        let s = json(&out.join(c).join("summary.json"));
        assert_eq!(
            s["metrics"],
            json(&alone.join("summary.json"))["metrics"],
            "{c}"
        );
        assert_eq!(all[i]["controller"], *c);
        assert_eq!(all[i]["metrics"], s["metrics"], "{c}: compare.json");
        // the table's row shows this controller's RMS values
        let row = table
            .lines()
            .find(|l| l.split_whitespace().next() == Some(c))
            .unwrap_or_else(|| panic!("no row for {c}: {table}"));
        for axis in ["theta", "psi"] {
            let rms = format!("{:.3e}", s["metrics"][axis]["rms"].as_f64().unwrap());
            assert!(row.contains(&rms), "{c}: {rms} not in `{row}`");
        }
    }
}

#[test]
fn a_swept_runs_trace_and_row_are_those_of_the_run_alone() {
    let (tmp, file) = temp_fixture("kp-grid.toml");
    let out = tmp.path().join("s");
    helictl_quiet_ok(&["sweep", path_arg(&file), "--keep-traces"], &out);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2);
    let mut rms = Vec::new();
    for (id, kp) in [(0, 10), (1, 60)] {
        let row = rows
            .iter()
            .find(|r| r[col("run_id")] == id.to_string())
            .unwrap();
        assert_eq!(
            row[col("controller.pd.kp[0]")].parse::<f64>().unwrap(),
            kp as f64
        );
        let trace = out.join(format!("traces/run-{id}.csv"));
        let alone = tmp.path().join(format!("alone-{id}"));
        let kp_set = format!("controller.pd.kp=[{kp}, {kp}]");
        helictl_quiet_ok(&pd_run(&["sim.duration=0.5", &kp_set]), &alone);
        assert_eq!(
            std::fs::read(&trace).unwrap(),
            std::fs::read(alone.join("trace.csv")).unwrap(),
            "run {id}: the sweep's trace differs from the run alone"
        );
        let tr = read_trace(&trace);
        let r: f64 = row[col("theta.rms")].parse().unwrap();
        assert!((r - tr.rms("z11")).abs() <= 1e-12 * r, "run {id}: {r}");
        rms.push(r);
    }
    // and the swept gain did change the run
    assert!((rms[0] - rms[1]).abs() > 1e-4 * rms[0], "{rms:?}");
}
