//! The table "paper's claim — measured": one rule per claim, every number read back from the
//! serialized metrics row it names.

use std::collections::BTreeMap;

use helictl_sim::run::T_MAX_EPSILON;
use serde::Serialize;
use serde_json::{Map, Value};

use crate::e3;
use crate::feasibility::{Cell, FeasibilityMap, Start};
use crate::rows::{MetricsRow, ScenarioFacts};

/// Largest relative spread (max − min) / mean of the paper-ic settling times that still
/// counts as "nearly independent of the initial condition" (claim 5).
pub const SETTLING_SPREAD_LIMIT: f64 = 0.5;

/// One number behind a claim.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimNumber {
    /// What it is, e.g. `violations` or `spread/mean`.
    pub name: String,
    /// Where it was read: `metrics.json` (a run of the report), `feasibility.json` (a cell
    /// of the feasibility map) or `derived` (computed from other numbers of the claim).
    pub source: &'static str,
    /// The run (`metrics.json`) or cell id (`feasibility.json`) it was read from (`None` for
    /// a number derived from others).
    pub run: Option<String>,
    /// The field of that run's row in `metrics.json` or of that cell in `feasibility.json`.
    pub field: Option<String>,
    /// The value exactly as in its source (`null`: the metric has no value, e.g. a run that
    /// never settles).
    pub value: Value,
}

/// Source names of [`ClaimNumber::source`].
pub const FROM_METRICS: &str = "metrics.json";
/// A number of a feasibility-map cell.
pub const FROM_FEASIBILITY: &str = "feasibility.json";
/// A number computed from others.
pub const DERIVED: &str = "derived";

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
    /// For a claim that does not hold: what the runs show about why, generated from their
    /// numbers (`None` when the claim holds).
    pub why: Option<String>,
    /// Every number used (for the verdict and for `why`), with where it came from.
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
pub(super) struct Reader<'a> {
    rows: &'a Rows,
    /// The feasibility map, when it was made.
    pub(super) map: Option<&'a FeasibilityMap>,
    numbers: Vec<ClaimNumber>,
    runs: Vec<String>,
}

impl Reader<'_> {
    /// A metric of a run that may have no value (a settling time that never happened).
    pub(super) fn field(&mut self, run: &str, field: &str) -> Result<Option<f64>, String> {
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
            source: FROM_METRICS,
            run: Some(run.to_string()),
            field: Some(field.to_string()),
            value: v.clone(),
        });
        Ok(number)
    }

    /// A metric that always has a value.
    pub(super) fn num(&mut self, run: &str, field: &str) -> Result<f64, String> {
        self.field(run, field)?
            .ok_or_else(|| format!("{run}: {field} has no value"))
    }

    /// A metric of both axes, `theta_{metric}` and `psi_{metric}`.
    pub(super) fn axes(&mut self, run: &str, metric: &str) -> Result<[f64; 2], String> {
        Ok([
            self.num(run, &format!("theta_{metric}"))?,
            self.num(run, &format!("psi_{metric}"))?,
        ])
    }

    /// Field `field` of a feasibility-map cell, recorded exactly as `feasibility.json` has it
    /// (0 if the cell has no such number).
    pub(super) fn cell(&mut self, cell: &Cell, field: &str) -> f64 {
        let value = serde_json::to_value(cell)
            .ok()
            .and_then(|v| v.get(field).cloned())
            .unwrap_or(Value::Null);
        let number = value.as_f64().unwrap_or(0.0);
        self.numbers.push(ClaimNumber {
            name: field.to_string(),
            source: FROM_FEASIBILITY,
            run: Some(cell.id.clone()),
            field: Some(field.to_string()),
            value,
        });
        number
    }

    /// A number computed from others.
    pub(super) fn derived(&mut self, name: &str, value: Option<f64>) {
        self.numbers.push(ClaimNumber {
            name: name.to_string(),
            source: DERIVED,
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

fn secs(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "never".to_string())
}

fn when(v: Option<f64>) -> String {
    v.map(|x| format!(", first at t = {x:.3} s"))
        .unwrap_or_default()
}

/// What a claim's rule found: the measured text, the verdict and what the runs show about
/// why (kept only when the claim does not hold).
pub(super) struct Verdict {
    /// The measured numbers as text.
    pub(super) measured: String,
    /// Whether the claim holds.
    pub(super) holds: bool,
    /// Why it does not hold, from the runs' numbers.
    pub(super) why: String,
}

/// The verdict of one claim, or why it could not be measured.
pub(super) type Outcome = Result<Verdict, String>;

/// One claim of the table: its text, rule and measurement.
pub(super) struct ClaimDef<'a> {
    /// Row number.
    pub(super) id: String,
    /// What the paper claims.
    pub(super) claim: String,
    /// How the verdict is decided.
    pub(super) rule: String,
    /// Reads the numbers and decides.
    pub(super) measure: Box<dyn Fn(&mut Reader) -> Outcome + 'a>,
}

/// `x / y` as "k times" text for a why, e.g. `6.80 times`.
pub(super) fn times(x: f64, y: f64) -> String {
    if y != 0.0 && (x / y).is_finite() {
        format!("{:.2} times", x / y)
    } else {
        "—".to_string()
    }
}

/// The name of axis `i` of z1.
pub(super) const AXIS: [&str; 2] = ["z11", "z12"];

/// Builds the table "paper's claim — measured" from the metrics rows.
///
/// `facts` holds, per scenario name, its constraint and settling band; `map` is the
/// feasibility map of claim 6a, when it was made. A claim whose runs are missing or
/// incomplete does not hold, and its text says why.
pub fn claims(
    rows: &[MetricsRow],
    facts: &BTreeMap<String, ScenarioFacts>,
    map: Option<&FeasibilityMap>,
) -> Vec<Claim> {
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
    let mut defs = paper_claims(&rows, facts);
    defs.extend(crate::figure_claims::claims(&c_of));
    defs.into_iter().map(|d| decide(&rows, map, d)).collect()
}

/// Runs one claim's rule and makes its row.
fn decide(rows: &Rows, map: Option<&FeasibilityMap>, d: ClaimDef) -> Claim {
    let mut r = Reader {
        rows,
        map,
        numbers: Vec::new(),
        runs: Vec::new(),
    };
    let (measured, holds, why) = match (d.measure)(&mut r) {
        Ok(v) => {
            let bad = r.incomplete();
            if bad.is_empty() {
                (v.measured, v.holds, v.why)
            } else {
                let why = format!("run(s) {} stopped before the end", bad.join(", "));
                (
                    format!("{} — run(s) incomplete: {}", v.measured, bad.join(", ")),
                    false,
                    why,
                )
            }
        }
        Err(e) => (
            format!("not measured: {e}"),
            false,
            format!("the runs it needs are missing ({e})"),
        ),
    };
    Claim {
        id: d.id,
        claim: d.claim,
        rule: d.rule,
        measured,
        holds,
        why: (!holds).then_some(why),
        numbers: r.numbers,
    }
}

/// Claims 1–7: constraint, tracking, quantizer and settling, one small function each.
fn paper_claims<'a>(rows: &'a Rows, facts: &BTreeMap<String, ScenarioFacts>) -> Vec<ClaimDef<'a>> {
    let c_of = |s: &str| {
        facts
            .get(s)
            .map(|f| f.constraint.clone())
            .unwrap_or_else(|| "c".to_string())
    };
    let band = facts.get("paper-ic").map(|f| f.settle_band).unwrap_or(0.0);
    vec![
        claim1(&c_of),
        claim2(),
        claim3(),
        claim4(),
        claim5(rows, band),
        claim6("6a", "paper-exp", &c_of),
        claim6("6b", "paper-exp-relaxed", &c_of),
        claim7(&c_of),
    ]
}

/// A claim row from its parts.
fn def<'a>(
    id: &str,
    claim: String,
    rule: &str,
    measure: impl Fn(&mut Reader) -> Outcome + 'a,
) -> ClaimDef<'a> {
    ClaimDef {
        id: id.to_string(),
        claim,
        rule: rule.to_string(),
        measure: Box::new(measure),
    }
}

/// The rule of every "inside the constraint" claim.
pub(super) const INSIDE_RULE: &str = "holds if no sample has ‖z1‖ ≥ c (0 violations)";

/// Claim 1: the proposed control stays inside c on paper-sim.
fn claim1<'a>(c_of: &dyn Fn(&str) -> String) -> ClaimDef<'a> {
    def(
        "1",
        format!(
            "The proposed control keeps the tracking error inside the constraint {} \
             (paper-sim, Fig. 3(c)–(d))",
            c_of("paper-sim")
        ),
        INSIDE_RULE,
        |r| inside(r, "paper-sim/proposed"),
    )
}

/// Claim 2: the proposed control's RMS below PD's on both axes.
fn claim2<'a>() -> ClaimDef<'a> {
    def(
        "2",
        "The proposed control tracks with smaller errors than PD (paper-sim, Fig. 3)".into(),
        "holds if the proposed control's whole-run RMS of z11 and of z12 are both below PD's",
        |r| {
            let (p, q) = ("paper-sim/proposed", "paper-sim/pd");
            let a = r.axes(p, "rms")?;
            let b = r.axes(q, "rms")?;
            Ok(Verdict {
                measured: format!(
                    "RMS z11: {} (proposed) vs {} rad (PD); RMS z12: {} vs {} rad",
                    e3(a[0]),
                    e3(b[0]),
                    e3(a[1]),
                    e3(b[1])
                ),
                holds: a[0] < b[0] && a[1] < b[1],
                why: not_below(a, b, "the proposed control's RMS", "PD's"),
            })
        },
    )
}

/// Claim 3: the proposed control's RMS below the finite-time control's.
fn claim3<'a>() -> ClaimDef<'a> {
    def(
        "3",
        "The proposed control tracks better than the finite-time control (paper-sim, Fig. 4)"
            .into(),
        "holds if the proposed control's whole-run RMS of z11 and of z12 are both below the \
         finite-time control's; the last-half RMS is shown for the steady state",
        measure3,
    )
}

/// Claim 4: hysteresis against logarithmic quantizer switches.
fn claim4<'a>() -> ClaimDef<'a> {
    def(
        "4",
        "The hysteresis quantizer switches less often than a logarithmic quantizer \
         (paper-sim, proposed control)"
            .into(),
        "holds if the total quantizer switches (both channels) with the hysteresis quantizer \
         are fewer than with the logarithmic one on the same run",
        |r| {
            let h = r.num("paper-sim/proposed", "quantizer_switches_total")?;
            let l = r.num("paper-sim-logarithmic/proposed", "quantizer_switches_total")?;
            let ratio = if l > 0.0 { Some(h / l) } else { None };
            r.derived("hysteresis/logarithmic", ratio);
            Ok(Verdict {
                measured: format!(
                    "{h} switches (hysteresis) vs {l} (logarithmic){}",
                    ratio.map(|x| format!(", ratio {x:.3}")).unwrap_or_default()
                ),
                holds: h < l,
                why: format!(
                    "the hysteresis quantizer switched {} as often as the logarithmic one",
                    times(h, l)
                ),
            })
        },
    )
}

/// Claim 5: the paper-ic settling times, below T_max and nearly equal.
fn claim5(rows: &Rows, band: f64) -> ClaimDef<'_> {
    def(
        "5",
        "The settling time is nearly independent of the initial condition and below the \
         fixed-time bound T_max (paper-ic, Fig. 5)"
            .into(),
        &format!(
            "settling time: both axes stay within |z1_i| ≤ {band} rad from then on; holds if \
             every start settles before T_max (Eq. 57, ε' = {T_MAX_EPSILON}) and \
             (max − min)/mean of the settling times ≤ {SETTLING_SPREAD_LIMIT}"
        ),
        move |r| measure5(r, rows),
    )
}

/// Claims 6a, 6b: the constrained proposed control stays inside c on scenario `s`; why
/// not, with the feasibility map when it is of `s`.
fn claim6<'a>(id: &str, s: &'static str, c_of: &dyn Fn(&str) -> String) -> ClaimDef<'a> {
    def(
        id,
        format!(
            "On the rig-like plant, the constrained proposed control keeps the errors inside {} \
             ({s}, Fig. 7(c))",
            c_of(s)
        ),
        INSIDE_RULE,
        move |r| {
            let mut v = inside(r, &format!("{s}/proposed"))?;
            if let Some(map) = r.map.filter(|m| m.scenario == s) {
                v.why = format!("{}. {}", v.why, map_why(r, map));
            }
            Ok(v)
        },
    )
}

/// Claim 7: without the constraint the errors leave c on paper-exp.
fn claim7<'a>(c_of: &dyn Fn(&str) -> String) -> ClaimDef<'a> {
    def(
        "7",
        format!(
            "Without the output constraint the errors leave the bound {} (paper-exp, Fig. 8(c))",
            c_of("paper-exp")
        ),
        "holds if the unconstrained proposed control has samples with ‖z1‖ ≥ c (violations > 0)",
        |r| {
            let run = "paper-exp/proposed-unconstrained";
            let v = r.num(run, "violations")?;
            let n = r.num(run, "samples")?;
            let m = r.num(run, "min_margin")?;
            let first = r.field(run, "first_violation")?;
            let constrained = r.num("paper-exp/proposed", "violations")?;
            let peak = r.axes(run, "max_abs")?;
            Ok(Verdict {
                measured: format!(
                    "{v} of {n} samples outside{}; worst margin {} rad (the constrained \
                     control: {constrained} samples outside)",
                    when(first),
                    e3(m)
                ),
                holds: v > 0.0,
                why: format!(
                    "the unconstrained control stays inside c by itself: its smallest margin is \
                     {} rad, max|z11| = {} and max|z12| = {} rad",
                    e3(m),
                    e3(peak[0]),
                    e3(peak[1])
                ),
            })
        },
    )
}

/// The axes `i` where `a[i]` is not `want` (less or greater) than `b[i]` (NaN is neither),
/// each described by `say(i)`: why an "on both axes" comparison failed.
pub(super) fn failing_axes(
    a: [f64; 2],
    b: [f64; 2],
    want: std::cmp::Ordering,
    say: impl Fn(usize) -> String,
) -> Vec<String> {
    (0..2)
        .filter(|&i| a[i].partial_cmp(&b[i]) != Some(want))
        .map(say)
        .collect()
}

/// Why a "below on both axes" comparison failed: the axes where `a` is not below `b`.
pub(super) fn not_below(a: [f64; 2], b: [f64; 2], what: &str, other: &str) -> String {
    let parts = failing_axes(a, b, std::cmp::Ordering::Less, |i| {
        format!(
            "on {} {what} is {} {other} ({} vs {})",
            AXIS[i],
            times(a[i], b[i]),
            e3(a[i]),
            e3(b[i])
        )
    });
    if parts.is_empty() {
        format!("{what} is below {other} on both axes")
    } else {
        parts.join("; ")
    }
}

/// Claim 3's measure: the proposed control's whole-run RMS against the finite-time
/// control's, and where the difference comes from (peak and last half).
fn measure3(r: &mut Reader) -> Outcome {
    let (p, q) = ("paper-sim/proposed", "paper-sim/finite-time");
    let a = r.axes(p, "rms")?;
    let b = r.axes(q, "rms")?;
    let la = r.axes(p, "rms_last_half")?;
    let lb = r.axes(q, "rms_last_half")?;
    let lower_last = la[0] < lb[0] && la[1] < lb[1];
    let last = if lower_last {
        "lower on both axes"
    } else if la[0] >= lb[0] && la[1] >= lb[1] {
        "higher on both axes"
    } else {
        "lower on one axis only"
    };
    let measured = format!(
        "whole run: RMS z11 {} (proposed) vs {} rad (finite-time), RMS z12 {} vs {} \
         rad; last half: RMS z11 {} vs {} rad, RMS z12 {} vs {} rad (proposed {last})",
        e3(a[0]),
        e3(b[0]),
        e3(a[1]),
        e3(b[1]),
        e3(la[0]),
        e3(lb[0]),
        e3(la[1]),
        e3(lb[1])
    );
    let pa = r.axes(p, "max_abs")?;
    let pb = r.axes(q, "max_abs")?;
    let sa = r.axes(p, "tv_per_s_start")?;
    let sb = r.axes(q, "tv_per_s_start")?;
    let mut why = not_below(
        a,
        b,
        "the proposed control's whole-run RMS",
        "the finite-time control's",
    );
    if pa[0] > pb[0] || pa[1] > pb[1] {
        why.push_str(&format!(
            "; the proposed control's error peaks higher at the start (max|z11| {} vs {} rad, \
             max|z12| {} vs {} rad; total variation in the first 2 s {} vs {} and {} vs {} rad/s)",
            e3(pa[0]),
            e3(pb[0]),
            e3(pa[1]),
            e3(pb[1]),
            e3(sa[0]),
            e3(sb[0]),
            e3(sa[1]),
            e3(sb[1])
        ));
    }
    if lower_last {
        why.push_str(&format!(
            "; over the last half it is {} and {} lower: the start-up transient decides the \
             whole-run RMS",
            times(lb[0], la[0]),
            times(lb[1], la[1])
        ));
    }
    Ok(Verdict {
        measured,
        holds: a[0] < b[0] && a[1] < b[1],
        why,
    })
}

/// Claim 5's measure: settling times of the paper-ic starts against T_max and their spread.
fn measure5(r: &mut Reader, rows: &Rows) -> Outcome {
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
    let mut times_s = Vec::new();
    let mut late = Vec::new();
    let mut below = true;
    for run in &runs {
        let ts = r.field(run, "settling_time")?;
        let tmax = r.num(run, "fixed_time_bound")?;
        let case = run.split('/').nth(1).unwrap_or(run);
        parts.push(format!("{case}: {}", secs(ts)));
        match ts {
            Some(t) => {
                below &= t < tmax;
                if t >= tmax {
                    late.push(format!("{case} settles at {t:.3} s ≥ T_max"));
                }
                times_s.push(t);
            }
            None => {
                below = false;
                late.push(format!("{case} never settles"));
            }
        }
    }
    let tmax = r.num(&runs[0], "fixed_time_bound")?;
    let all = times_s.len() == runs.len();
    let (spread, mean, rel) = if all {
        let max = times_s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let min = times_s.iter().copied().fold(f64::INFINITY, f64::min);
        let mean = times_s.iter().sum::<f64>() / times_s.len() as f64;
        (Some(max - min), Some(mean), Some((max - min) / mean))
    } else {
        (None, None, None)
    };
    r.derived("spread max−min (s)", spread);
    r.derived("mean (s)", mean);
    r.derived("spread/mean", rel);
    let measured = format!(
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
    let mut why = late;
    if let Some(x) = rel.filter(|&x| x > SETTLING_SPREAD_LIMIT) {
        why.push(format!(
            "the settling times spread by {x:.3} of their mean (limit {SETTLING_SPREAD_LIMIT})"
        ));
    }
    Ok(Verdict {
        measured,
        holds: all && below && rel.is_some_and(|x| x <= SETTLING_SPREAD_LIMIT),
        why: why.join("; "),
    })
}

/// Claims 1, 6 and 13: the run stays inside its constraint; why not: when it first leaves,
/// how long the motors saturate and how often the barrier was clamped.
pub(super) fn inside(r: &mut Reader, run: &str) -> Outcome {
    let v = r.num(run, "violations")?;
    let n = r.num(run, "samples")?;
    let m = r.num(run, "min_margin")?;
    let first = r.field(run, "first_violation")?;
    let sat = r.axes(run, "saturated_fraction")?;
    let clamps = r.num(run, "controller_violations")?;
    Ok(Verdict {
        measured: format!(
            "{v} of {n} samples with ‖z1‖ ≥ c{}; min margin c − ‖z1‖ = {} rad",
            when(first),
            e3(m)
        ),
        holds: v == 0.0,
        why: format!(
            "the error leaves c{} and is outside for {:.1} % of the run; the voltages are \
             saturated {:.1} % (V_f) and {:.1} % (V_d) of the time{}",
            when(first).replace(", first", ""),
            100.0 * v / n.max(1.0),
            100.0 * sat[0],
            100.0 * sat[1],
            if clamps > 0.0 {
                format!(" and the barrier was clamped {clamps} times")
            } else {
                String::new()
            }
        ),
    })
}

/// Claim 6a's why: what the feasibility map shows, its numbers recorded.
fn map_why(r: &mut Reader, map: &FeasibilityMap) -> String {
    for c in map.cells.iter().chain(&map.ideal) {
        r.cell(c, "violations");
    }
    let mut text = map.summary();
    let rest = Start::Rest;
    match (map.paper(rest), map.ideal(rest)) {
        (Some(p), Some(i)) if !p.feasible() && i.violations < p.violations => {
            r.cell(i, "min_margin");
            text.push_str(&format!(
                ". The sensor is what the constraint cannot absorb: with exact angles and rates \
                 the violations drop from {} to {}",
                p.violations, i.violations
            ));
        }
        _ => {}
    }
    if let (Some(p), Some(q)) = (map.paper(rest), map.paper(Start::Reference)) {
        if q.violations < p.violations {
            text.push_str(&format!(
                "; starting on the reference instead of at rest they drop from {} to {}",
                p.violations, q.violations
            ));
        } else {
            text.push_str(&format!(
                "; starting on the reference does not help ({} violations vs {} from rest)",
                q.violations, p.violations
            ));
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feasibility::{Cell, FeasibilityMap, Start};
    use helictl_sim::run::Summary;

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
            supervisor: None,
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
        rows[1].metrics.psi.rms = 0.2;
        rows[1].metrics.theta.rms = 0.2;
        let c = claims(&rows, &BTreeMap::new(), None);
        let get = |id: &str| c.iter().find(|c| c.id == id).unwrap().clone();
        assert!(get("1").holds, "{:?}", get("1"));
        assert!(get("2").holds);
        assert!(!get("3").holds);
        assert!(get("3").measured.contains("not measured"));
        rows[1].complete = false;
        let c = claims(&rows, &BTreeMap::new(), None);
        let two = c.iter().find(|c| c.id == "2").unwrap();
        assert!(!two.holds && two.measured.contains("incomplete"), "{two:?}");
    }

    #[test]
    fn settling_spread_rule() {
        let mut rows = Vec::new();
        for (k, t) in [1.0, 1.2, 1.4, 1.6].iter().enumerate() {
            let mut r = row(&format!("paper-ic/q{k}/proposed"), "paper-ic", "proposed");
            r.metrics.settling_time = Some(*t);
            rows.push(r);
        }
        let five = |rows: &[MetricsRow]| {
            claims(rows, &BTreeMap::new(), None)
                .into_iter()
                .find(|c| c.id == "5")
                .unwrap()
        };
        let c = five(&rows);
        assert!(c.holds, "{c:?}");
        let rel = c.numbers.iter().find(|n| n.name == "spread/mean").unwrap();
        assert!((rel.value.as_f64().unwrap() - 0.6 / 1.3).abs() < 1e-12);
        rows[3].metrics.settling_time = Some(5.5); // beyond T_max = 5
        assert!(!five(&rows).holds);
        rows[3].metrics.settling_time = None;
        assert!(!five(&rows).holds);
    }

    /// Sets `theta_{metric}` and `psi_{metric}` of a row.
    fn set(r: &mut MetricsRow, metric: &str, v: [f64; 2]) {
        match metric {
            "sign_changes_start" => {
                r.metrics.theta.sign_changes_start = v[0] as u64;
                r.metrics.psi.sign_changes_start = v[1] as u64;
            }
            "u_ripple_rms" => {
                (r.metrics.theta.u_ripple_rms, r.metrics.psi.u_ripple_rms) = (v[0], v[1])
            }
            "v_ripple_rms" => {
                (r.metrics.theta.v_ripple_rms, r.metrics.psi.v_ripple_rms) = (v[0], v[1])
            }
            "tv_per_s" => (r.metrics.theta.tv_per_s, r.metrics.psi.tv_per_s) = (v[0], v[1]),
            other => panic!("no metric {other}"),
        }
    }

    /// Every run claims 8–15 read.
    fn oscillation_rows() -> Vec<MetricsRow> {
        let mut rows = Vec::new();
        for s in ["paper-sim", "paper-exp", "paper-exp-relaxed"] {
            for c in ["proposed", "proposed-unconstrained", "finite-time"] {
                rows.push(row(&format!("{s}/{c}"), s, c));
            }
        }
        rows
    }

    fn verdict(rows: &[MetricsRow], id: &str) -> Claim {
        claims(rows, &BTreeMap::new(), None)
            .into_iter()
            .find(|c| c.id == id)
            .unwrap_or_else(|| panic!("no claim {id}"))
    }

    #[test]
    fn oscillation_verdicts_flip_when_their_inputs_are_swapped() {
        // (claim, run that should be lower, run it is compared with, metric)
        let table = [
            (
                "8",
                "paper-sim/proposed",
                "paper-sim/finite-time",
                "sign_changes_start",
            ),
            (
                "9",
                "paper-sim/proposed",
                "paper-sim/finite-time",
                "u_ripple_rms",
            ),
            (
                "10",
                "paper-sim/proposed",
                "paper-sim/finite-time",
                "v_ripple_rms",
            ),
            (
                "11a",
                "paper-exp/proposed",
                "paper-exp/proposed-unconstrained",
                "tv_per_s",
            ),
            (
                "11b",
                "paper-exp-relaxed/proposed",
                "paper-exp-relaxed/proposed-unconstrained",
                "tv_per_s",
            ),
            (
                "12a",
                "paper-exp/proposed",
                "paper-exp/proposed-unconstrained",
                "v_ripple_rms",
            ),
            (
                "12b",
                "paper-exp-relaxed/proposed",
                "paper-exp-relaxed/proposed-unconstrained",
                "v_ripple_rms",
            ),
            (
                "14a",
                "paper-exp/proposed",
                "paper-exp/finite-time",
                "tv_per_s",
            ),
            (
                "14b",
                "paper-exp-relaxed/proposed",
                "paper-exp-relaxed/finite-time",
                "tv_per_s",
            ),
            (
                "15a",
                "paper-exp/proposed",
                "paper-exp/finite-time",
                "v_ripple_rms",
            ),
            (
                "15b",
                "paper-exp-relaxed/proposed",
                "paper-exp-relaxed/finite-time",
                "v_ripple_rms",
            ),
        ];
        for (id, low, high, metric) in table {
            let mut rows = oscillation_rows();
            let idx =
                |rows: &[MetricsRow], run: &str| rows.iter().position(|r| r.run == run).unwrap();
            let (l, h) = (idx(&rows, low), idx(&rows, high));
            set(&mut rows[l], metric, [2.0, 3.0]);
            set(&mut rows[h], metric, [5.0, 7.0]);
            let c = verdict(&rows, id);
            assert!(c.holds, "{id}: {c:?}");
            assert!(c.why.is_none(), "{id}: a claim that holds has no why");
            // Every number it shows is a field of the rows it names.
            for n in c.numbers.iter().filter(|n| n.source == FROM_METRICS) {
                let r = &rows[idx(&rows, n.run.as_deref().unwrap())];
                let v = serde_json::to_value(r).unwrap();
                assert_eq!(v[n.field.as_deref().unwrap()], n.value, "{id}");
            }
            // Swapped: the verdict flips and says on which axes, with the numbers.
            set(&mut rows[l], metric, [5.0, 7.0]);
            set(&mut rows[h], metric, [2.0, 3.0]);
            let c = verdict(&rows, id);
            assert!(!c.holds, "{id}: {c:?}");
            let why = c.why.as_deref().unwrap_or_default();
            assert!(why.contains("z11") && why.contains("z12"), "{id}: {why}");
            // One axis swapped back is still not "both axes".
            set(&mut rows[h], metric, [2.0, 9.0]);
            let c = verdict(&rows, id);
            assert!(!c.holds, "{id} with one axis: {c:?}");
            let why = c.why.as_deref().unwrap_or_default();
            assert!(
                why.contains("z11") && !why.contains("on z12"),
                "{id}: {why}"
            );
        }
    }

    /// The conclusions of a why are the numbers', not fixed text: claim 9's about the
    /// quantizer follows the ripples, and a constrained run outside c names its own claim.
    #[test]
    fn why_conclusions_follow_the_numbers() {
        let mut rows = oscillation_rows();
        let at = |rows: &[MetricsRow], run: &str| rows.iter().position(|r| r.run == run).unwrap();
        let (p, f) = (
            at(&rows, "paper-sim/proposed"),
            at(&rows, "paper-sim/finite-time"),
        );
        set(&mut rows[p], "u_ripple_rms", [1.0, 1.0]);
        set(&mut rows[f], "u_ripple_rms", [0.5, 0.5]);
        set(&mut rows[f], "v_ripple_rms", [3.0, 3.0]);
        // the applied voltage ripples more than the command: nothing is held back
        set(&mut rows[p], "v_ripple_rms", [2.0, 0.1]);
        let why = verdict(&rows, "9").why.unwrap();
        assert!(
            why.contains("passes the command's fluctuations on"),
            "{why}"
        );
        assert!(!why.contains("holds its level"), "{why}");
        // smoothed, but not below the finite-time control's applied ripple
        set(&mut rows[p], "u_ripple_rms", [5.0, 5.0]);
        set(&mut rows[p], "v_ripple_rms", [0.1, 4.0]);
        let why = verdict(&rows, "9").why.unwrap();
        assert!(why.contains("but not to below"), "{why}");
        // smoothed and below: the quantizer holds its level
        set(&mut rows[p], "v_ripple_rms", [0.1, 0.1]);
        let why = verdict(&rows, "9").why.unwrap();
        assert!(why.contains("holds its level"), "{why}");

        for (claim, scenario, named) in [
            ("11a", "paper-exp", "6a"),
            ("11b", "paper-exp-relaxed", "6b"),
        ] {
            let mut rows = oscillation_rows();
            let k = at(&rows, &format!("{scenario}/proposed"));
            rows[k].metrics.violations = 5;
            let why = verdict(&rows, claim).why.unwrap();
            assert!(
                why.contains(&format!("not feasible there (claim {named})")),
                "{why}"
            );
            rows[k].metrics.violations = 0;
            let why = verdict(&rows, claim).why.unwrap();
            assert!(why.contains("it stays inside its constraint"), "{why}");
        }
    }

    #[test]
    fn finite_time_constraint_verdicts_follow_violations() {
        for (id, run) in [
            ("13a", "paper-exp/finite-time"),
            ("13b", "paper-exp-relaxed/finite-time"),
        ] {
            let mut rows = oscillation_rows();
            let k = rows.iter().position(|r| r.run == run).unwrap();
            assert!(verdict(&rows, id).holds, "{id}");
            rows[k].metrics.violations = 12;
            rows[k].metrics.first_violation = Some(0.25);
            let c = verdict(&rows, id);
            assert!(!c.holds, "{id}");
            assert!(c.why.unwrap().contains("t = 0.250 s"), "{id}");
        }
    }

    fn cell(start: Start, counts: Option<[u32; 2]>, cutoff: Option<f64>, v: u64) -> Cell {
        let mut s = Summary {
            scenario: "paper-exp".into(),
            controller: "proposed".into(),
            kind: "proposed".into(),
            complete: true,
            termination: helictl_sim::simulation::Termination::Completed,
            metrics: Default::default(),
            fixed_time_bound: Some(5.0),
            controller_violations: v,
            quantizer_switches: [0, 0],
            wall_time: 0.0,
            steps_per_second: 1.0,
            real_time_factor: 1.0,
            rhs_evals: 0,
            supervisor: None,
        };
        s.metrics.samples = 1000;
        s.metrics.violations = v;
        Cell::new(start, counts, cutoff, Vec::new(), String::new(), &s)
    }

    /// Claim 12a's why says the encoder drives the ripple only when the ideal sensor's
    /// ripple is lower on both channels.
    #[test]
    fn the_sensor_why_follows_the_feasibility_runs() {
        let paper = [4096, 8192];
        let mut rest = cell(Start::Rest, Some(paper), Some(20.0), 700);
        (rest.theta_v_ripple_rms, rest.psi_v_ripple_rms) = (2.0, 2.0);
        let mut ideal = cell(Start::Rest, None, None, 9);
        (ideal.theta_v_ripple_rms, ideal.psi_v_ripple_rms) = (1.0, 1.0);
        let mut map = FeasibilityMap {
            scenario: "paper-exp".into(),
            controller: "proposed".into(),
            constraint: "c = 0.02".into(),
            counts: vec![paper],
            cutoffs: vec![20.0],
            paper_counts: paper,
            paper_cutoff: 20.0,
            cells: vec![rest],
            ideal: vec![ideal],
        };
        let rows = oscillation_rows();
        let why = |map: &FeasibilityMap| {
            claims(&rows, &BTreeMap::new(), Some(map))
                .into_iter()
                .find(|c| c.id == "12a")
                .unwrap()
                .why
                .unwrap()
        };
        let w = why(&map);
        assert!(w.contains("falls from") && w.contains("drive it"), "{w}");
        map.ideal[0].psi_v_ripple_rms = 3.0;
        let w = why(&map);
        assert!(
            w.contains("does not fall") && w.contains("not what drives it"),
            "{w}"
        );
        assert!(!w.contains("amplified"), "{w}");
    }

    #[test]
    fn claim_6a_says_why_from_the_feasibility_map() {
        let paper = [4096, 8192];
        let fine = [65536, 131072];
        let mut map = FeasibilityMap {
            scenario: "paper-exp".into(),
            controller: "proposed".into(),
            constraint: "c = 0.02".into(),
            counts: vec![paper, fine],
            cutoffs: vec![20.0],
            paper_counts: paper,
            paper_cutoff: 20.0,
            cells: vec![
                cell(Start::Rest, Some(paper), Some(20.0), 700),
                cell(Start::Rest, Some(fine), Some(20.0), 40),
                cell(Start::Reference, Some(paper), Some(20.0), 300),
                cell(Start::Reference, Some(fine), Some(20.0), 0),
            ],
            ideal: vec![
                cell(Start::Rest, None, None, 9),
                cell(Start::Reference, None, None, 0),
            ],
        };
        let mut rows = vec![row("paper-exp/proposed", "paper-exp", "proposed")];
        rows[0].metrics.violations = 700;
        let six = |rows: &[MetricsRow], map: &FeasibilityMap| {
            claims(rows, &BTreeMap::new(), Some(map))
                .into_iter()
                .find(|c| c.id == "6a")
                .unwrap()
        };
        let c = six(&rows, &map);
        assert!(!c.holds);
        let why = c.why.clone().unwrap();
        assert!(
            why.contains("700 of 1000 samples violate at the paper's setting"),
            "{why}"
        );
        assert!(
            why.contains("the fewest violations are 40 (65536/131072 counts, 20 Hz)"),
            "{why}"
        );
        assert!(
            why.contains("feasible (0 violations) at 1 of 2 settings"),
            "{why}"
        );
        assert!(why.contains("drop from 700 to 9"), "{why}");
        assert!(why.contains("drop from 700 to 300"), "{why}");
        // Every cell's violations are among the claim's numbers, by cell id.
        for cl in map.cells.iter().chain(&map.ideal) {
            assert!(c.numbers.iter().any(|n| n.source == FROM_FEASIBILITY
                && n.run.as_deref() == Some(cl.id.as_str())
                && n.value == cl.violations));
        }
        // Other results, other text.
        map.cells[0] = cell(Start::Rest, Some(paper), Some(20.0), 0);
        map.cells[2] = cell(Start::Reference, Some(paper), Some(20.0), 800);
        let why = six(&rows, &map).why.unwrap();
        assert!(
            why.contains("feasible (0 violations) at 1 of 2 settings: 4096/8192"),
            "{why}"
        );
        assert!(
            why.contains("starting on the reference does not help"),
            "{why}"
        );
        // Holding, it has no why.
        rows[0].metrics.violations = 0;
        assert!(six(&rows, &map).why.is_none());
    }
}
