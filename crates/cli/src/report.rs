//! What `helictl paper` concludes from its runs: the flat metrics rows of `metrics.json` and
//! `metrics.csv`, the table "paper's claim — measured" (`claims.json`, `claims.md`) and the
//! self-contained `report.html`.
//!
//! Every number of a claim is read back from the serialized metrics row it names (run and
//! field), so `claims.json` and `metrics.json` agree by construction and a reader can check
//! each verdict against the rows.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use helictl_sim::run::{Summary, T_MAX_EPSILON};
use serde::Serialize;
use serde_json::{Map, Value};

/// Largest relative spread (max − min) / mean of the paper-ic settling times that still
/// counts as "nearly independent of the initial condition" (claim 5).
pub const SETTLING_SPREAD_LIMIT: f64 = 0.5;

/// One run's metrics, flattened: one row of `metrics.csv` and one object of `metrics.json`.
///
/// Axis fields are those of `AxisMetrics` with a `theta_` or `psi_` prefix; times are in s,
/// errors in rad, energies in V²·s.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsRow {
    /// `scenario/case/controller` or `scenario/controller`; also the run folder under `runs/`.
    pub run: String,
    /// Scenario name as the report uses it (e.g. `paper-sim-logarithmic`).
    pub scenario: String,
    /// Case name (paper-ic), empty otherwise.
    pub case: Option<String>,
    /// Controller name.
    pub controller: String,
    /// Controller kind.
    pub kind: String,
    /// Whether every sample was computed.
    pub complete: bool,
    /// Why the run ended.
    pub termination: String,
    pub theta_rms: f64,
    pub theta_iae: f64,
    pub theta_ise: f64,
    pub theta_itae: f64,
    pub theta_max_abs: f64,
    pub theta_rms_last_half: f64,
    pub theta_settling_time: Option<f64>,
    pub theta_control_energy: f64,
    pub theta_switches: u64,
    pub theta_switches_per_s: f64,
    pub theta_saturated_fraction: f64,
    pub psi_rms: f64,
    pub psi_iae: f64,
    pub psi_ise: f64,
    pub psi_itae: f64,
    pub psi_max_abs: f64,
    pub psi_rms_last_half: f64,
    pub psi_settling_time: Option<f64>,
    pub psi_control_energy: f64,
    pub psi_switches: u64,
    pub psi_switches_per_s: f64,
    pub psi_saturated_fraction: f64,
    /// Settling time of both axes (s).
    pub settling_time: Option<f64>,
    /// min over samples of c − ‖z1‖ (rad).
    pub min_margin: f64,
    /// Samples with ‖z1‖ ≥ c.
    pub violations: u64,
    /// Time of the first violation (s).
    pub first_violation: Option<f64>,
    /// Simulated duration (s).
    pub duration: f64,
    /// Number of samples.
    pub samples: usize,
    /// Barrier clamps counted by the controller.
    pub controller_violations: u64,
    /// Output switches counted by the pitch channel's quantizer.
    pub quantizer_switches_theta: u64,
    /// Output switches counted by the yaw channel's quantizer.
    pub quantizer_switches_psi: u64,
    /// Both channels' quantizer switches.
    pub quantizer_switches_total: u64,
    /// T_max of Eq. 57 with ε' = 0.5 (proposed controllers) (s).
    pub fixed_time_bound: Option<f64>,
    /// Wall-clock time of the simulation loop (s).
    pub wall_time: f64,
}

impl MetricsRow {
    /// The row of run `run` of scenario `scenario`.
    pub fn new(run: String, scenario: &str, case: Option<&str>, s: &Summary) -> Self {
        let m = &s.metrics;
        let (t, p) = (&m.theta, &m.psi);
        MetricsRow {
            run,
            scenario: scenario.to_string(),
            case: case.map(str::to_string),
            controller: s.controller.clone(),
            kind: s.kind.clone(),
            complete: s.complete,
            termination: s.termination.to_string(),
            theta_rms: t.rms,
            theta_iae: t.iae,
            theta_ise: t.ise,
            theta_itae: t.itae,
            theta_max_abs: t.max_abs,
            theta_rms_last_half: t.rms_last_half,
            theta_settling_time: t.settling_time,
            theta_control_energy: t.control_energy,
            theta_switches: t.switches,
            theta_switches_per_s: t.switches_per_s,
            theta_saturated_fraction: t.saturated_fraction,
            psi_rms: p.rms,
            psi_iae: p.iae,
            psi_ise: p.ise,
            psi_itae: p.itae,
            psi_max_abs: p.max_abs,
            psi_rms_last_half: p.rms_last_half,
            psi_settling_time: p.settling_time,
            psi_control_energy: p.control_energy,
            psi_switches: p.switches,
            psi_switches_per_s: p.switches_per_s,
            psi_saturated_fraction: p.saturated_fraction,
            settling_time: m.settling_time,
            min_margin: m.min_margin,
            violations: m.violations,
            first_violation: m.first_violation,
            duration: m.duration,
            samples: m.samples,
            controller_violations: s.controller_violations,
            quantizer_switches_theta: s.quantizer_switches[0],
            quantizer_switches_psi: s.quantizer_switches[1],
            quantizer_switches_total: s.quantizer_switches[0] + s.quantizer_switches[1],
            fixed_time_bound: s.fixed_time_bound,
            wall_time: s.wall_time,
        }
    }
}

/// What the claims need to know of a scenario besides its metrics.
#[derive(Debug, Clone)]
pub struct ScenarioFacts {
    /// The constraint as text, e.g. `c = 0.02`.
    pub constraint: String,
    /// Half-width of the settling band (rad).
    pub settle_band: f64,
}

/// The constraint c(t) = k e^(−ρt) + h of Eq. 28 as text.
pub fn constraint_text(c: &helictl_core::constraint::Constraint) -> String {
    if c.k == 0.0 {
        format!("c = {}", c.h)
    } else {
        let rate = if c.rho == 1.0 {
            String::new()
        } else {
            format!("{} ", c.rho)
        };
        format!("c(t) = {} e^(−{rate}t) + {}", c.k, c.h)
    }
}

/// One number behind a claim.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimNumber {
    /// What it is, e.g. `violations` or `spread/mean`.
    pub name: String,
    /// The run it was read from (`None` for a number derived from others).
    pub run: Option<String>,
    /// The field of that run's row in `metrics.json`.
    pub field: Option<String>,
    /// The value exactly as in `metrics.json` (`null`: the metric has no value, e.g. a run
    /// that never settles).
    pub value: Value,
}

/// One row of "paper's claim — measured".
#[derive(Debug, Clone, Serialize)]
pub struct Claim {
    /// Row number, e.g. `1` or `6a`.
    pub id: String,
    /// What the paper claims.
    pub claim: String,
    /// How the verdict is decided from the numbers.
    pub rule: String,
    /// The measured numbers as text.
    pub measured: String,
    /// Whether the claim holds on these runs by `rule`.
    pub holds: bool,
    /// Every number used, with where it came from.
    pub numbers: Vec<ClaimNumber>,
}

impl Claim {
    /// "holds" or "does not hold".
    pub fn verdict(&self) -> &'static str {
        if self.holds { "holds" } else { "does not hold" }
    }
}

/// The metrics rows as JSON objects, for reading numbers by field name.
struct Rows {
    rows: BTreeMap<String, Map<String, Value>>,
}

/// Collects the numbers of one claim and remembers which runs it read.
struct Reader<'a> {
    rows: &'a Rows,
    numbers: Vec<ClaimNumber>,
    runs: Vec<String>,
}

impl Reader<'_> {
    fn field(&mut self, run: &str, field: &str) -> Result<Option<f64>, String> {
        let row = self
            .rows
            .rows
            .get(run)
            .ok_or_else(|| format!("run {run} was not made"))?;
        let v = row
            .get(field)
            .ok_or_else(|| format!("metrics have no field {field}"))?;
        let number = match v {
            Value::Null => None,
            Value::Number(n) => n.as_f64(),
            other => return Err(format!("{run}: {field} is not a number ({other})")),
        };
        if !self.runs.iter().any(|r| r == run) {
            self.runs.push(run.to_string());
        }
        self.numbers.push(ClaimNumber {
            name: field.to_string(),
            run: Some(run.to_string()),
            field: Some(field.to_string()),
            value: v.clone(),
        });
        Ok(number)
    }

    /// A metric that always has a value.
    fn num(&mut self, run: &str, field: &str) -> Result<f64, String> {
        self.field(run, field)?
            .ok_or_else(|| format!("{run}: {field} has no value"))
    }

    fn derived(&mut self, name: &str, value: Option<f64>) {
        self.numbers.push(ClaimNumber {
            name: name.to_string(),
            run: None,
            field: None,
            value: value.map_or(Value::Null, Value::from),
        });
    }

    /// Runs this claim read that did not finish.
    fn incomplete(&self) -> Vec<String> {
        self.runs
            .iter()
            .filter(|r| self.rows.rows[r.as_str()].get("complete") != Some(&Value::Bool(true)))
            .cloned()
            .collect()
    }
}

fn e3(v: f64) -> String {
    format!("{v:.3e}")
}

fn secs(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "never".to_string())
}

fn when(v: Option<f64>) -> String {
    v.map(|x| format!(", first at t = {x:.3} s"))
        .unwrap_or_default()
}

/// The measured text and verdict of one claim.
type Outcome = Result<(String, bool), String>;

/// Builds the table "paper's claim — measured" from the metrics rows.
///
/// `facts` holds, per scenario name, its constraint and settling band. A claim whose runs are
/// missing or incomplete does not hold, and its text says why.
pub fn claims(rows: &[MetricsRow], facts: &BTreeMap<String, ScenarioFacts>) -> Vec<Claim> {
    let rows = Rows {
        rows: rows
            .iter()
            .map(|r| {
                let obj = match serde_json::to_value(r) {
                    Ok(Value::Object(m)) => m,
                    _ => Map::new(),
                };
                (r.run.clone(), obj)
            })
            .collect(),
    };
    let c_of = |s: &str| {
        facts
            .get(s)
            .map(|f| f.constraint.clone())
            .unwrap_or_else(|| "c".to_string())
    };
    let band = facts.get("paper-ic").map(|f| f.settle_band).unwrap_or(0.0);
    let mut out = Vec::new();
    let mut add = |id: &str, claim: String, rule: String, f: &dyn Fn(&mut Reader) -> Outcome| {
        let mut r = Reader {
            rows: &rows,
            numbers: Vec::new(),
            runs: Vec::new(),
        };
        let (measured, holds) = match f(&mut r) {
            Ok((text, holds)) => {
                let bad = r.incomplete();
                if bad.is_empty() {
                    (text, holds)
                } else {
                    (
                        format!("{text} — run(s) incomplete: {}", bad.join(", ")),
                        false,
                    )
                }
            }
            Err(e) => (format!("not measured: {e}"), false),
        };
        out.push(Claim {
            id: id.to_string(),
            claim,
            rule,
            measured,
            holds,
            numbers: r.numbers,
        });
    };

    add(
        "1",
        format!(
            "The proposed control keeps the tracking error inside the constraint {} \
             (paper-sim, Fig. 3(c)–(d))",
            c_of("paper-sim")
        ),
        "holds if no sample has ‖z1‖ ≥ c (0 violations)".into(),
        &|r| inside(r, "paper-sim/proposed"),
    );
    add(
        "2",
        "The proposed control tracks with smaller errors than PD (paper-sim, Fig. 3)".into(),
        "holds if the proposed control's whole-run RMS of z11 and of z12 are both below PD's"
            .into(),
        &|r| {
            let (p, q) = ("paper-sim/proposed", "paper-sim/pd");
            let (pt, qt) = (r.num(p, "theta_rms")?, r.num(q, "theta_rms")?);
            let (pp, qp) = (r.num(p, "psi_rms")?, r.num(q, "psi_rms")?);
            Ok((
                format!(
                    "RMS z11: {} (proposed) vs {} rad (PD); RMS z12: {} vs {} rad",
                    e3(pt),
                    e3(qt),
                    e3(pp),
                    e3(qp)
                ),
                pt < qt && pp < qp,
            ))
        },
    );
    add(
        "3",
        "The proposed control tracks better than the finite-time control (paper-sim, Fig. 4)"
            .into(),
        "holds if the proposed control's whole-run RMS of z11 and of z12 are both below the \
         finite-time control's; the last-half RMS is shown for the steady state"
            .into(),
        &|r| {
            let (p, q) = ("paper-sim/proposed", "paper-sim/finite-time");
            let (pt, qt) = (r.num(p, "theta_rms")?, r.num(q, "theta_rms")?);
            let (pp, qp) = (r.num(p, "psi_rms")?, r.num(q, "psi_rms")?);
            let (lt, mt) = (
                r.num(p, "theta_rms_last_half")?,
                r.num(q, "theta_rms_last_half")?,
            );
            let (lp, mp) = (
                r.num(p, "psi_rms_last_half")?,
                r.num(q, "psi_rms_last_half")?,
            );
            let last = if lt < mt && lp < mp {
                "lower on both axes"
            } else if lt >= mt && lp >= mp {
                "higher on both axes"
            } else {
                "lower on one axis only"
            };
            Ok((
                format!(
                    "whole run: RMS z11 {} (proposed) vs {} rad (finite-time), RMS z12 {} vs {} \
                     rad; last half: RMS z11 {} vs {} rad, RMS z12 {} vs {} rad (proposed {last})",
                    e3(pt),
                    e3(qt),
                    e3(pp),
                    e3(qp),
                    e3(lt),
                    e3(mt),
                    e3(lp),
                    e3(mp)
                ),
                pt < qt && pp < qp,
            ))
        },
    );
    add(
        "4",
        "The hysteresis quantizer switches less often than a logarithmic quantizer \
         (paper-sim, proposed control)"
            .into(),
        "holds if the total quantizer switches (both channels) with the hysteresis quantizer \
         are fewer than with the logarithmic one on the same run"
            .into(),
        &|r| {
            let h = r.num("paper-sim/proposed", "quantizer_switches_total")?;
            let l = r.num("paper-sim-logarithmic/proposed", "quantizer_switches_total")?;
            let ratio = if l > 0.0 { Some(h / l) } else { None };
            r.derived("hysteresis/logarithmic", ratio);
            Ok((
                format!(
                    "{h} switches (hysteresis) vs {l} (logarithmic){}",
                    ratio.map(|x| format!(", ratio {x:.3}")).unwrap_or_default()
                ),
                h < l,
            ))
        },
    );
    add(
        "5",
        "The settling time is nearly independent of the initial condition and below the \
         fixed-time bound T_max (paper-ic, Fig. 5)"
            .into(),
        format!(
            "settling time: both axes stay within |z1_i| ≤ {band} rad from then on; holds if \
             every start settles before T_max (Eq. 57, ε' = {T_MAX_EPSILON}) and \
             (max − min)/mean of the settling times ≤ {SETTLING_SPREAD_LIMIT}"
        ),
        &|r| {
            let runs: Vec<String> = rows
                .rows
                .iter()
                .filter(|(_, o)| o.get("scenario") == Some(&Value::String("paper-ic".into())))
                .filter(|(_, o)| o.get("controller") == Some(&Value::String("proposed".into())))
                .map(|(k, _)| k.clone())
                .collect();
            if runs.is_empty() {
                return Err("no paper-ic runs".into());
            }
            let mut parts = Vec::new();
            let mut times = Vec::new();
            let mut below = true;
            for run in &runs {
                let ts = r.field(run, "settling_time")?;
                let tmax = r.num(run, "fixed_time_bound")?;
                let case = run.split('/').nth(1).unwrap_or(run);
                parts.push(format!("{case}: {}", secs(ts)));
                match ts {
                    Some(t) => {
                        below &= t < tmax;
                        times.push(t);
                    }
                    None => below = false,
                }
            }
            let tmax = r.num(&runs[0], "fixed_time_bound")?;
            let all = times.len() == runs.len();
            let (spread, mean, rel) = if all {
                let max = times.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let min = times.iter().copied().fold(f64::INFINITY, f64::min);
                let mean = times.iter().sum::<f64>() / times.len() as f64;
                (Some(max - min), Some(mean), Some((max - min) / mean))
            } else {
                (None, None, None)
            };
            r.derived("spread max−min (s)", spread);
            r.derived("mean (s)", mean);
            r.derived("spread/mean", rel);
            let text = format!(
                "{}; spread {} over mean {} = {}; T_max = {tmax:.3} s{}",
                parts.join(", "),
                secs(spread),
                secs(mean),
                rel.map(|x| format!("{x:.3}")).unwrap_or_else(|| "—".into()),
                if below {
                    ", all below T_max"
                } else {
                    ", not all below T_max"
                }
            );
            Ok((
                text,
                all && below && rel.is_some_and(|x| x <= SETTLING_SPREAD_LIMIT),
            ))
        },
    );
    for (id, s) in [("6a", "paper-exp"), ("6b", "paper-exp-relaxed")] {
        add(
            id,
            format!(
                "On the rig-like plant, the constrained proposed control keeps the errors inside {} \
                 ({s}, Fig. 7(c))",
                c_of(s)
            ),
            "holds if no sample has ‖z1‖ ≥ c (0 violations)".into(),
            &|r| inside(r, &format!("{s}/proposed")),
        );
    }
    add(
        "7",
        format!(
            "Without the output constraint the errors leave the bound {} (paper-exp, Fig. 8(c))",
            c_of("paper-exp")
        ),
        "holds if the unconstrained proposed control has samples with ‖z1‖ ≥ c (violations > 0)"
            .into(),
        &|r| {
            let run = "paper-exp/proposed-unconstrained";
            let v = r.num(run, "violations")?;
            let n = r.num(run, "samples")?;
            let m = r.num(run, "min_margin")?;
            let first = r.field(run, "first_violation")?;
            let constrained = r.num("paper-exp/proposed", "violations")?;
            Ok((
                format!(
                    "{v} of {n} samples outside{}; worst margin {} rad (the constrained \
                     control: {constrained} samples outside)",
                    when(first),
                    e3(m)
                ),
                v > 0.0,
            ))
        },
    );
    out
}

/// Claims 1 and 6: the run stays inside its constraint.
fn inside(r: &mut Reader, run: &str) -> Outcome {
    let v = r.num(run, "violations")?;
    let n = r.num(run, "samples")?;
    let m = r.num(run, "min_margin")?;
    let first = r.field(run, "first_violation")?;
    Ok((
        format!(
            "{v} of {n} samples with ‖z1‖ ≥ c{}; min margin c − ‖z1‖ = {} rad",
            when(first),
            e3(m)
        ),
        v == 0.0,
    ))
}

/// The claims as a plain-text table for the terminal.
pub fn claims_text(claims: &[Claim]) -> String {
    let mut s = String::from("paper's claim — measured\n");
    for c in claims {
        let _ = writeln!(s, "{:>3}  {:<13}  {}", c.id, c.verdict(), c.claim);
        let _ = writeln!(s, "{:>3}  {:<13}  {}", "", "", c.measured);
    }
    s
}

fn md_cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The claims as a Markdown table.
pub fn claims_markdown(claims: &[Claim]) -> String {
    let mut s =
        String::from("| # | paper's claim | rule | measured | verdict |\n|---|---|---|---|---|\n");
    for c in claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | **{}** |",
            c.id,
            md_cell(&c.claim),
            md_cell(&c.rule),
            md_cell(&c.measured),
            c.verdict()
        );
    }
    s
}

/// Escapes text for HTML element content and attribute values.
pub fn esc(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            c => s.push(c),
        }
    }
    s
}

/// Standard base64 (RFC 4648, with padding), for `data:` URIs.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = |i: usize| u32::from(chunk.get(i).copied().unwrap_or(0));
        let n = (b(0) << 16) | (b(1) << 8) | b(2);
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(char::from(ALPHABET[((n >> (18 - 6 * i)) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A figure of a report section.
pub struct ReportFigure {
    /// File stem, e.g. `fig3`.
    pub stem: String,
    /// Caption.
    pub caption: String,
    /// The PNG bytes, inlined.
    pub png: Vec<u8>,
}

/// One scenario of the report.
pub struct ReportSection {
    /// Scenario name.
    pub name: String,
    /// Its description.
    pub description: String,
    /// The constraint as text.
    pub constraint: String,
    /// The resolved scenario TOML (all controllers, cases).
    pub toml: String,
    /// Its figures.
    pub figures: Vec<ReportFigure>,
}

/// Everything `report.html` shows.
pub struct Report<'a> {
    /// The command line that made it.
    pub command: String,
    /// Every run's metrics.
    pub rows: &'a [MetricsRow],
    /// The claims table.
    pub claims: &'a [Claim],
    /// Per scenario.
    pub sections: &'a [ReportSection],
    /// Settling band (rad), for the captions.
    pub settle_band: f64,
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;\
color:#222;line-height:1.4}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}\
th,td{border:1px solid #bbb;padding:3px 7px;text-align:right;vertical-align:top}\
th{background:#eee}td.l,th.l{text-align:left}td.ok{background:#dfd}td.no{background:#fdd}\
figure{margin:1.5em 0}figure img{width:100%;height:auto;border:1px solid #ddd}\
figcaption{font-size:0.9em;color:#444}pre{background:#f6f6f6;padding:0.8em;overflow-x:auto;\
font-size:0.85em}code{background:#f2f2f2;padding:0 3px}.wide{overflow-x:auto}";

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "never".into())
}

/// The metrics table of some runs.
fn metrics_table(html: &mut String, rows: &[&MetricsRow]) {
    let head = [
        "run",
        "kind",
        "complete",
        "RMS z11",
        "RMS z12",
        "RMS z11 2nd half",
        "RMS z12 2nd half",
        "max|z11|",
        "max|z12|",
        "IAE z11",
        "IAE z12",
        "ITAE z11",
        "ITAE z12",
        "settle θ (s)",
        "settle ψ (s)",
        "settle (s)",
        "T_max (s)",
        "min margin",
        "violations",
        "first violation (s)",
        "energy u1 (V²s)",
        "energy u2 (V²s)",
        "saturated u1",
        "saturated u2",
        "quantizer switches",
        "barrier clamps",
        "wall (s)",
    ];
    html.push_str("<div class=\"wide\"><table>\n<tr>");
    for (i, h) in head.iter().enumerate() {
        let class = if i < 2 { " class=\"l\"" } else { "" };
        let _ = write!(html, "<th{class}>{}</th>", esc(h));
    }
    html.push_str("</tr>\n");
    for r in rows {
        let cells = [
            r.run.clone(),
            r.kind.clone(),
            if r.complete {
                "yes".into()
            } else {
                format!("NO: {}", r.termination)
            },
            e3(r.theta_rms),
            e3(r.psi_rms),
            e3(r.theta_rms_last_half),
            e3(r.psi_rms_last_half),
            e3(r.theta_max_abs),
            e3(r.psi_max_abs),
            e3(r.theta_iae),
            e3(r.psi_iae),
            e3(r.theta_itae),
            e3(r.psi_itae),
            opt(r.theta_settling_time, 3),
            opt(r.psi_settling_time, 3),
            opt(r.settling_time, 3),
            r.fixed_time_bound
                .map(|x| format!("{x:.3}"))
                .unwrap_or_else(|| "—".into()),
            e3(r.min_margin),
            r.violations.to_string(),
            r.first_violation
                .map(|x| format!("{x:.3}"))
                .unwrap_or_else(|| "—".into()),
            e3(r.theta_control_energy),
            e3(r.psi_control_energy),
            format!("{:.3}", r.theta_saturated_fraction),
            format!("{:.3}", r.psi_saturated_fraction),
            r.quantizer_switches_total.to_string(),
            r.controller_violations.to_string(),
            format!("{:.3}", r.wall_time),
        ];
        html.push_str("<tr>");
        for (i, c) in cells.iter().enumerate() {
            let class = if i < 2 { " class=\"l\"" } else { "" };
            let _ = write!(html, "<td{class}>{}</td>", esc(c));
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table></div>\n");
}

/// `report.html`: one self-contained page (figures inlined as `data:` PNGs, no external
/// resources).
pub fn html(rep: &Report) -> String {
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<title>helictl paper: reproduction report</title>\n");
    let _ = writeln!(h, "<style>{STYLE}</style>\n</head>\n<body>");
    h.push_str(
        "<h1>Neural-network-based adaptive fixed-time control of a 2-DOF helicopter: \
         reproduction</h1>\n",
    );
    let c_of = |name: &str| {
        rep.sections
            .iter()
            .find(|s| s.name == name)
            .map(|s| esc(&s.constraint))
            .unwrap_or_default()
    };
    let _ = writeln!(
        h,
        "<p>This report reruns the simulations and the (simulated) experiments of the paper \
         <em>Neural-Network-Based Adaptive Fixed-Time Control for a 2-DOF Helicopter System \
         With Input Quantization and Output Constraints</em>: the proposed fixed-time RBF-NN \
         controller with a hysteresis quantizer and a barrier on the tracking error, against \
         PD and an adaptive finite-time controller. Sec. IV (Figs. 3–5) is simulated on the \
         paper's plant (<code>paper-sim</code>, {}). <code>paper-ic</code> uses the funnel {} \
         because a constant c = 0.02 cannot contain its starts (‖z1(0)‖ &gt; 0.02). Sec. V \
         (Figs. 7–10) has no rig here, so <code>paper-exp</code> ({}) adds what a rig adds: \
         encoder quantization, filtered-difference rates, a perturbed plant and a \
         disturbance. Starting at rest while the reference moves saturates both motors there, \
         and the encoder-derived rates are noisy against the barrier's gain, so \
         <code>paper-exp-relaxed</code> repeats the comparison with {}. \
         <code>quanser</code> repeats the simulation comparison on the Quanser parameters.</p>",
        c_of("paper-sim"),
        c_of("paper-ic"),
        c_of("paper-exp"),
        c_of("paper-exp-relaxed")
    );
    let _ = writeln!(
        h,
        "<p>Made by <code>{}</code>. Every number below is computed from the runs; each \
         run's <code>trace.csv</code>, <code>summary.json</code> and resolved \
         <code>scenario.toml</code> are under <code>runs/&lt;scenario&gt;/…/&lt;controller&gt;/</code>, \
         all metrics in <code>metrics.csv</code> and <code>metrics.json</code>, the claims in \
         <code>claims.json</code>.</p>",
        esc(&rep.command)
    );

    h.push_str(
        "<h2>The paper's claims — measured</h2>\n<table>\n<tr><th>#</th>\
        <th class=\"l\">paper's claim</th><th class=\"l\">rule</th>\
        <th class=\"l\">measured</th><th class=\"l\">verdict</th></tr>\n",
    );
    for c in rep.claims {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td>\
             <td class=\"l\">{}</td><td class=\"l {}\"><b>{}</b></td></tr>",
            esc(&c.id),
            esc(&c.claim),
            esc(&c.rule),
            esc(&c.measured),
            if c.holds { "ok" } else { "no" },
            c.verdict()
        );
    }
    h.push_str("</table>\n");

    let _ = writeln!(
        h,
        "<h2>Fixed-time bound and measured settling times</h2>\n<p>T_max is the bound of \
         Eq. 57 computed from each proposed controller's gains with ε' = {T_MAX_EPSILON}; \
         the settling time of an axis is the first time after which |z1_i| ≤ {} rad for the \
         rest of the run (\"never\": the error is outside the band at the end).</p>",
        rep.settle_band
    );
    h.push_str(
        "<table>\n<tr><th class=\"l\">run</th><th>T_max (s)</th><th>settle θ (s)</th>\
         <th>settle ψ (s)</th><th>settle both (s)</th><th class=\"l\">below T_max</th></tr>\n",
    );
    for r in rep.rows.iter().filter(|r| r.fixed_time_bound.is_some()) {
        let tmax = r.fixed_time_bound.unwrap_or(f64::NAN);
        let below = match r.settling_time {
            Some(t) if t < tmax => "yes",
            Some(_) => "no",
            None => "no (never settles)",
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{tmax:.3}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"l\">{below}</td></tr>",
            esc(&r.run),
            opt(r.theta_settling_time, 3),
            opt(r.psi_settling_time, 3),
            opt(r.settling_time, 3)
        );
    }
    h.push_str("</table>\n");

    h.push_str(
        "<h2>Settling time per initial condition (paper-ic)</h2>\n<table>\n\
         <tr><th class=\"l\">start</th><th>max|z11| (rad)</th><th>max|z12| (rad)</th>\
         <th>settle θ (s)</th><th>settle ψ (s)</th><th>settle both (s)</th><th>T_max (s)</th>\
         <th class=\"l\">below T_max</th></tr>\n",
    );
    for r in rep.rows.iter().filter(|r| r.scenario == "paper-ic") {
        let below = match (r.settling_time, r.fixed_time_bound) {
            (Some(t), Some(b)) if t < b => "yes",
            _ => "no",
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td class=\"l\">{below}</td></tr>",
            esc(r.case.as_deref().unwrap_or("")),
            e3(r.theta_max_abs),
            e3(r.psi_max_abs),
            opt(r.theta_settling_time, 3),
            opt(r.psi_settling_time, 3),
            opt(r.settling_time, 3),
            opt(r.fixed_time_bound, 3)
        );
    }
    h.push_str("</table>\n");

    for s in rep.sections {
        let _ = writeln!(
            h,
            "<h2 id=\"{0}\">{0}</h2>\n<p>{1}</p>\n<p>Constraint: {2}.</p>",
            esc(&s.name),
            esc(&s.description),
            esc(&s.constraint)
        );
        for f in &s.figures {
            let _ = writeln!(
                h,
                "<figure id=\"{}\"><img alt=\"{}\" src=\"data:image/png;base64,{}\">\
                 <figcaption>{} ({}.png, {}.svg)</figcaption></figure>",
                esc(&f.stem),
                esc(&f.caption),
                base64(&f.png),
                esc(&f.caption),
                esc(&f.stem),
                esc(&f.stem)
            );
        }
        let runs: Vec<&MetricsRow> = rep.rows.iter().filter(|r| r.scenario == s.name).collect();
        metrics_table(&mut h, &runs);
        let _ = writeln!(
            h,
            "<details><summary>Parameters: the resolved scenario</summary><pre>{}</pre></details>",
            esc(&s.toml)
        );
    }
    h.push_str("</body>\n</html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), enc, "{plain}");
        }
        assert_eq!(base64(&[0xff, 0xfe, 0xfd]), "//79");
    }

    #[test]
    fn escaping_covers_markup() {
        assert_eq!(esc("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&#39;");
        assert_eq!(md_cell("|z11|"), "\\|z11\\|");
    }

    fn row(run: &str, scenario: &str, controller: &str) -> MetricsRow {
        let mut s = Summary {
            scenario: scenario.into(),
            controller: controller.into(),
            kind: controller.into(),
            complete: true,
            termination: helictl_sim::simulation::Termination::Completed,
            metrics: Default::default(),
            fixed_time_bound: Some(5.0),
            controller_violations: 0,
            quantizer_switches: [10, 20],
            wall_time: 0.01,
            steps_per_second: 1.0,
            real_time_factor: 1.0,
            rhs_evals: 0,
        };
        s.metrics.samples = 100;
        s.metrics.theta.rms = 0.1;
        s.metrics.psi.rms = 0.1;
        s.metrics.settling_time = Some(1.0);
        MetricsRow::new(run.into(), scenario, run.split('/').nth(1), &s)
    }

    #[test]
    fn missing_and_incomplete_runs_do_not_hold() {
        let mut rows = vec![
            row("paper-sim/proposed", "paper-sim", "proposed"),
            row("paper-sim/pd", "paper-sim", "pd"),
        ];
        rows[1].psi_rms = 0.2;
        rows[1].theta_rms = 0.2;
        let c = claims(&rows, &BTreeMap::new());
        let get = |id: &str| c.iter().find(|c| c.id == id).unwrap().clone();
        assert!(get("1").holds, "{:?}", get("1"));
        assert!(get("2").holds);
        assert!(!get("3").holds);
        assert!(get("3").measured.contains("not measured"));
        rows[1].complete = false;
        let c = claims(&rows, &BTreeMap::new());
        let two = c.iter().find(|c| c.id == "2").unwrap();
        assert!(!two.holds && two.measured.contains("incomplete"), "{two:?}");
    }

    #[test]
    fn settling_spread_rule() {
        let mut rows = Vec::new();
        for (k, t) in [1.0, 1.2, 1.4, 1.6].iter().enumerate() {
            let mut r = row(&format!("paper-ic/q{k}/proposed"), "paper-ic", "proposed");
            r.settling_time = Some(*t);
            rows.push(r);
        }
        let five = |rows: &[MetricsRow]| {
            claims(rows, &BTreeMap::new())
                .into_iter()
                .find(|c| c.id == "5")
                .unwrap()
        };
        let c = five(&rows);
        assert!(c.holds, "{c:?}");
        let rel = c.numbers.iter().find(|n| n.name == "spread/mean").unwrap();
        assert!((rel.value.as_f64().unwrap() - 0.6 / 1.3).abs() < 1e-12);
        rows[3].settling_time = Some(5.5); // beyond T_max = 5
        assert!(!five(&rows).holds);
        rows[3].settling_time = None;
        assert!(!five(&rows).holds);
    }
}
