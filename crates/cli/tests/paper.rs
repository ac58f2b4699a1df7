//! `helictl paper` end to end, on one shortened invocation (every scenario run for 4 s) that
//! every test here reads: figures, run folders, metrics, claims against metrics, the
//! feasibility map, and a self-contained report.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use helictl_testkit::helictl;
use helictl_testkit::read::{png_size, scalar_metric_names};
use serde_json::Value;

const FIGURES: [&str; 14] = [
    "fig3",
    "fig4",
    "fig5",
    "fig7",
    "fig8",
    "fig9",
    "fig10",
    "fig7-relaxed",
    "fig8-relaxed",
    "fig9-relaxed",
    "fig10-relaxed",
    "quanser",
    "quantizer",
    "feasibility",
];

const RUNS: [&str; 18] = [
    "paper-sim/proposed",
    "paper-sim/pd",
    "paper-sim/finite-time",
    "paper-sim-logarithmic/proposed",
    "paper-ic/q0=0.06/proposed",
    "paper-ic/q0=0.14/proposed",
    "paper-ic/q0=0.22/proposed",
    "paper-ic/q0=0.30/proposed",
    "paper-exp/proposed",
    "paper-exp/proposed-unconstrained",
    "paper-exp/finite-time",
    "paper-exp-relaxed/proposed",
    "paper-exp-relaxed/proposed-unconstrained",
    "paper-exp-relaxed/finite-time",
    "quanser/proposed",
    "quanser/pd",
    "quanser/pd-gravity",
    "quanser/finite-time",
];

fn json(path: &Path) -> Value {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Escapes as the report does, to find claim texts in it.
fn esc(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

/// Every `http://` or `https://` in `html` that is not the value of an `xmlns` attribute.
fn external_urls(html: &str) -> Vec<String> {
    let mut bad = Vec::new();
    for scheme in ["http://", "https://"] {
        for (i, _) in html.match_indices(scheme) {
            let before = html[..i].trim_end_matches(['"', '\'']);
            let attr = before
                .strip_suffix('=')
                .and_then(|b| b.rsplit(|c: char| c.is_whitespace() || c == '<').next());
            if !attr.is_some_and(|a| a.starts_with("xmlns")) {
                bad.push(html[i..(i + 60).min(html.len())].to_string());
            }
        }
    }
    bad
}

#[test]
fn external_url_check_accepts_only_namespaces() {
    assert!(
        external_urls(
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink='http://www.w3.org/1999/xlink'>"#
        )
        .is_empty()
    );
    assert_eq!(external_urls(r#"<img src="https://x/y.png">"#).len(), 1);
    assert_eq!(external_urls("see http://example.org").len(), 1);
}

/// The one `helictl paper --set sim.duration=4` every test reads: its folder and stdout.
struct Paper {
    _tmp: tempfile::TempDir,
    out: PathBuf,
    stdout: String,
    /// The rows of its metrics.json.
    metrics: Vec<Value>,
}

impl Paper {
    /// The metrics rows by run name.
    fn by_run(&self) -> BTreeMap<&str, &Value> {
        self.metrics
            .iter()
            .map(|r| (r["run"].as_str().unwrap(), r))
            .collect()
    }
}

/// The shared report, made on first use.
fn paper() -> &'static Paper {
    static PAPER: OnceLock<Paper> = OnceLock::new();
    PAPER.get_or_init(|| {
        let (tmp, out) = helictl_testkit::temp_path("paper");
        let done = helictl()
            .args(["paper", "--set", "sim.duration=4", "--out"])
            .arg(&out)
            .assert()
            .success();
        let stdout = String::from_utf8_lossy(&done.get_output().stdout).into_owned();
        let metrics = json(&out.join("metrics.json")).as_array().unwrap().clone();
        Paper {
            _tmp: tmp,
            out,
            stdout,
            metrics,
        }
    })
}

/// Each figure as PNG (at least 1600×1200) and one closed SVG; the claims table printed.
#[test]
fn every_figure_is_a_png_and_an_svg() {
    let out = &paper().out;
    let stdout = &paper().stdout;
    assert!(stdout.contains("paper's claim — measured"), "{stdout}");
    // Figures: PNG and SVG of each.
    for stem in FIGURES {
        let (w, h) = png_size(&out.join(format!("{stem}.png")));
        assert!(w >= 1600 && h >= 1200, "{stem}.png is {w}×{h}");
        let svg = fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        let head = svg.trim_start();
        assert!(
            head.starts_with("<svg") || head.starts_with("<?xml"),
            "{stem}.svg"
        );
        assert!(
            svg.trim_end().ends_with("</svg>"),
            "{stem}.svg is not closed"
        );
        assert_eq!(svg.matches("<svg").count(), 1, "{stem}.svg");
    }
}

/// metrics.json: one row per run, equal to the run's own summary.json.
#[test]
fn metrics_json_has_one_row_per_run_equal_to_its_summary() {
    let out = &paper().out;
    let by_run = paper().by_run();
    assert_eq!(by_run.keys().copied().collect::<Vec<_>>(), {
        let mut v = RUNS.to_vec();
        v.sort();
        v
    });
    for (run, row) in &by_run {
        let dir = out.join("runs").join(run);
        for f in ["trace.csv", "scenario.toml"] {
            assert!(dir.join(f).is_file(), "{run}: no {f}");
        }
        let s = json(&dir.join("summary.json"));
        let m = &s["metrics"];
        for axis in ["theta", "psi"] {
            let fields = m[axis].as_object().unwrap();
            assert!(!fields.is_empty());
            for (k, v) in fields {
                assert_eq!(&row[format!("{axis}_{k}")], v, "{run}: {axis}.{k}");
            }
        }
        // the six of Metrics: settling time, margin, violations, the first, duration, samples
        let scalars = scalar_metric_names();
        assert_eq!(scalars.len(), 6, "{scalars:?}");
        for k in &scalars {
            assert_eq!(&row[k], &m[k], "{run}: {k}");
        }
        for k in [
            "controller",
            "kind",
            "complete",
            "fixed_time_bound",
            "controller_violations",
            "wall_time",
        ] {
            assert_eq!(&row[k], &s[k], "{run}: {k}");
        }
        assert_eq!(row["quantizer_switches_theta"], s["quantizer_switches"][0]);
        assert_eq!(row["quantizer_switches_psi"], s["quantizer_switches"][1]);
        assert_eq!(
            row["samples"], 4000,
            "{run}: --set sim.duration=4 not applied"
        );
        assert_eq!(row["complete"], true, "{run}");
    }
    let toml =
        fs::read_to_string(out.join("runs/paper-sim-logarithmic/proposed/scenario.toml")).unwrap();
    assert!(toml.contains("logarithmic"), "{toml}");
}

/// metrics.csv: the rows and columns of metrics.json.
#[test]
fn metrics_csv_has_the_rows_and_columns_of_metrics_json() {
    let out = &paper().out;
    let rows = &paper().metrics;
    // metrics.csv: the same rows and columns.
    let mut csv = csv::Reader::from_path(out.join("metrics.csv")).unwrap();
    let header: Vec<String> = csv.headers().unwrap().iter().map(str::to_string).collect();
    let keys: Vec<&String> = rows[0].as_object().unwrap().keys().collect();
    let mut sorted_header = header.clone();
    sorted_header.sort();
    assert_eq!(sorted_header.iter().collect::<Vec<_>>(), keys);
    let records: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(records.len(), rows.len());
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for (rec, row) in records.iter().zip(rows) {
        assert_eq!(&rec[col("run")], row["run"].as_str().unwrap());
        // serde_json's default float parser may be off by an ulp; std's is exact.
        let rms: f64 = rec[col("theta_rms")].parse().unwrap();
        let json_rms = row["theta_rms"].as_f64().unwrap();
        assert!(
            (rms - json_rms).abs() <= 4.0 * f64::EPSILON * rms.abs(),
            "{rms} {json_rms}"
        );
        assert_eq!(&rec[col("violations")], row["violations"].to_string());
    }
}

/// claims.json: every number read from a run equals metrics.json; verdicts follow the rules.
#[test]
fn claims_read_the_metrics_and_follow_their_rules() {
    let stdout = &paper().stdout;
    let out = &paper().out;
    let by_run = paper().by_run();
    let html = fs::read_to_string(out.join("report.html")).unwrap();
    // claims.json: every number read from a run equals metrics.json; verdicts follow the rules.
    let claims = json(&out.join("claims.json"));
    let claims = claims.as_array().unwrap();
    let ids: Vec<&str> = claims.iter().map(|c| c["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids,
        [
            "1", "2", "3", "4", "5", "6a", "6b", "7", "8", "9", "10", "11a", "11b", "12a", "12b",
            "13a", "13b", "14a", "14b", "15a", "15b"
        ]
    );
    let num = |run: &str, field: &str| by_run[run][field].as_f64().unwrap();
    // Both axes of a metric.
    let axes = |run: &str, metric: &str| {
        [
            num(run, &format!("theta_{metric}")),
            num(run, &format!("psi_{metric}")),
        ]
    };
    let below = |a: [f64; 2], b: [f64; 2]| a[0] < b[0] && a[1] < b[1];
    let feasibility = json(&out.join("feasibility.json"));
    let cells: BTreeMap<&str, &Value> = feasibility["cells"]
        .as_array()
        .unwrap()
        .iter()
        .chain(feasibility["ideal"].as_array().unwrap())
        .map(|c| (c["id"].as_str().unwrap(), c))
        .collect();
    let markdown = fs::read_to_string(out.join("claims.md")).unwrap();
    for c in claims {
        let id = c["id"].as_str().unwrap();
        let numbers = c["numbers"].as_array().unwrap();
        assert!(!numbers.is_empty(), "claim {id}");
        for n in numbers {
            if let (Some(run), Some(field)) = (n["run"].as_str(), n["field"].as_str()) {
                let source = match n["source"].as_str() {
                    Some("metrics.json") => by_run.get(run),
                    Some("feasibility.json") => cells.get(run),
                    other => panic!("claim {id}: number from {other:?}"),
                };
                let source = source.unwrap_or_else(|| panic!("claim {id}: no {run}"));
                assert_eq!(n["value"], source[field], "claim {id}: {run} {field}");
            } else {
                assert_eq!(n["source"], "derived", "claim {id}");
            }
        }
        // A claim that does not hold says why, in every output; one that holds does not.
        match c["why"].as_str() {
            Some(why) => {
                assert!(!c["holds"].as_bool().unwrap(), "claim {id}");
                assert!(
                    html.contains(&esc(why)),
                    "claim {id}: why not in report.html"
                );
                assert!(markdown.contains(why), "claim {id}: why not in claims.md");
                assert!(stdout.contains(why), "claim {id}: why not printed");
            }
            None => assert!(c["holds"].as_bool().unwrap(), "claim {id} has no why"),
        }
        let holds = c["holds"].as_bool().unwrap();
        let verdict = if holds { "holds" } else { "does not hold" };
        let measured = c["measured"].as_str().unwrap();
        assert!(
            html.contains(&esc(measured)),
            "claim {id} not in report.html"
        );
        assert!(html.contains(&esc(c["claim"].as_str().unwrap())));
        assert!(markdown.contains(&format!("| {id} |")) && markdown.contains(measured));
        assert!(stdout.contains(measured), "claim {id} not printed");
        // Claims 11–12 and 14–15: on paper-exp (a) or paper-exp-relaxed (b), the proposed
        // controller's tv_per_s (the first claim) or v_ripple_rms (the second) below `other`'s.
        let exp_below = |other: &str, tv_claim: &str| {
            let s = if id.ends_with('a') {
                "paper-exp"
            } else {
                "paper-exp-relaxed"
            };
            let m = if id.starts_with(tv_claim) {
                "tv_per_s"
            } else {
                "v_ripple_rms"
            };
            below(
                axes(&format!("{s}/proposed"), m),
                axes(&format!("{s}/{other}"), m),
            )
        };
        let expected = match id {
            "1" => num("paper-sim/proposed", "violations") == 0.0,
            "2" => {
                num("paper-sim/proposed", "theta_rms") < num("paper-sim/pd", "theta_rms")
                    && num("paper-sim/proposed", "psi_rms") < num("paper-sim/pd", "psi_rms")
            }
            "3" => {
                let (p, f) = ("paper-sim/proposed", "paper-sim/finite-time");
                num(p, "theta_rms") < num(f, "theta_rms") && num(p, "psi_rms") < num(f, "psi_rms")
            }
            "4" => {
                num("paper-sim/proposed", "quantizer_switches_total")
                    < num("paper-sim-logarithmic/proposed", "quantizer_switches_total")
            }
            "5" => {
                let ts: Vec<Option<f64>> = RUNS
                    .iter()
                    .filter(|r| r.starts_with("paper-ic/"))
                    .map(|r| by_run[r]["settling_time"].as_f64())
                    .collect();
                let tmax = num("paper-ic/q0=0.06/proposed", "fixed_time_bound");
                if ts.iter().any(Option::is_none) {
                    false
                } else {
                    let ts: Vec<f64> = ts.into_iter().flatten().collect();
                    let max = ts.iter().copied().fold(f64::MIN, f64::max);
                    let min = ts.iter().copied().fold(f64::MAX, f64::min);
                    let mean = ts.iter().sum::<f64>() / ts.len() as f64;
                    max < tmax && (max - min) / mean <= 0.5
                }
            }
            "6a" => num("paper-exp/proposed", "violations") == 0.0,
            "6b" => num("paper-exp-relaxed/proposed", "violations") == 0.0,
            "7" => num("paper-exp/proposed-unconstrained", "violations") > 0.0,
            "8" => below(
                axes("paper-sim/proposed", "sign_changes_start"),
                axes("paper-sim/finite-time", "sign_changes_start"),
            ),
            "9" => below(
                axes("paper-sim/proposed", "u_ripple_rms"),
                axes("paper-sim/finite-time", "u_ripple_rms"),
            ),
            "10" => below(
                axes("paper-sim/proposed", "v_ripple_rms"),
                axes("paper-sim/finite-time", "v_ripple_rms"),
            ),
            "11a" | "11b" | "12a" | "12b" => exp_below("proposed-unconstrained", "11"),
            "13a" => num("paper-exp/finite-time", "violations") == 0.0,
            "13b" => num("paper-exp-relaxed/finite-time", "violations") == 0.0,
            "14a" | "14b" | "15a" | "15b" => exp_below("finite-time", "14"),
            other => panic!("unexpected claim {other}"),
        };
        assert_eq!(holds, expected, "claim {id}: {measured}");
        assert!(html.contains(&format!("<b>{verdict}</b>")));
    }
}

/// report.html: self-contained, every figure inlined, every run in a table.
#[test]
fn the_report_is_self_contained_with_every_figure_and_run() {
    let out = &paper().out;
    let html = fs::read_to_string(out.join("report.html")).unwrap();
    // report.html: self-contained, every figure inlined.
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.trim_end().ends_with("</html>"));
    assert_eq!(external_urls(&html), Vec::<String>::new());
    for tag in ["<script", "<link", "<iframe", "url("] {
        assert!(!html.contains(tag), "report.html contains {tag}");
    }
    for (i, _) in html.match_indices("src=\"") {
        assert!(html[i + 5..].starts_with("data:"), "non-inline src at {i}");
    }
    for stem in FIGURES {
        assert!(
            html.contains(&format!("<figure id=\"{stem}\"><img")),
            "{stem} not in report"
        );
    }
    assert_eq!(
        html.matches("data:image/png;base64,").count(),
        FIGURES.len()
    );
    for section in [
        "paper-sim",
        "paper-ic",
        "paper-exp",
        "paper-exp-relaxed",
        "quanser",
    ] {
        assert!(
            html.contains(&format!("<h2 id=\"{section}\">")),
            "{section}"
        );
    }
    assert!(html.contains("T_max"));
    assert!(html.contains("<pre>"), "no resolved scenario");
    for run in RUNS {
        assert!(
            html.contains(&format!(">{}<", esc(run))),
            "{run} not in a metrics table"
        );
    }
}

#[test]
fn feasibility_map_cells_equal_separate_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = &paper().out;
    let map = json(&out.join("feasibility.json"));
    let grid = map["cells"].as_array().unwrap();
    let ideal = map["ideal"].as_array().unwrap();
    let (n_counts, n_cutoffs) = (
        map["counts"].as_array().unwrap().len(),
        map["cutoffs"].as_array().unwrap().len(),
    );
    // Two starts × the grid, and the ideal sensor per start; the paper's setting is a cell.
    assert_eq!(grid.len(), 2 * n_counts * n_cutoffs);
    assert_eq!(ideal.len(), 2);
    for start in ["rest", "reference"] {
        assert!(
            grid.iter().any(|c| c["start"] == start
                && c["counts_per_rev"] == map["paper_counts"]
                && c["rate_cutoff_hz"] == map["paper_cutoff"]),
            "no paper cell {start}"
        );
    }
    // Every cell is what `helictl run` of the same settings measures.
    for (k, cell) in grid.iter().chain(ideal).enumerate() {
        let dir = tmp.path().join(format!("cell{k}"));
        let mut cmd = helictl();
        cmd.args(["run", "paper-exp", "--controller", "proposed"]);
        cmd.args(["--set", "sim.duration=4"]);
        for s in cell["sets"].as_array().unwrap() {
            cmd.args(["--set", s.as_str().unwrap()]);
        }
        cmd.arg("--out").arg(&dir).assert().success();
        let s = json(&dir.join("summary.json"));
        let m = &s["metrics"];
        let id = cell["id"].as_str().unwrap();
        for k in ["violations", "min_margin", "first_violation", "samples"] {
            assert_eq!(cell[k], m[k], "{id}: {k}");
        }
        assert_eq!(
            cell["controller_violations"], s["controller_violations"],
            "{id}"
        );
        assert_eq!(cell["complete"], s["complete"], "{id}");
        for axis in ["theta", "psi"] {
            for k in ["v_ripple_rms", "saturated_fraction"] {
                assert_eq!(cell[format!("{axis}_{k}")], m[axis][k], "{id}: {axis}.{k}");
            }
        }
        // The command it prints is the one just run.
        let command = cell["command"].as_str().unwrap();
        assert!(
            command.starts_with("helictl run paper-exp --controller proposed --set sim.duration=4"),
            "{command}"
        );
        for s in cell["sets"].as_array().unwrap() {
            assert!(command.contains(s.as_str().unwrap()), "{command}");
        }
    }
    // The report draws the map and states its result.
    let html = fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<figure id=\"feasibility\"><img"));
    assert!(out.join("feasibility.svg").is_file());
}
