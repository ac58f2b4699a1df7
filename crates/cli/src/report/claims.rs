//! The table "paper's claim — measured": one rule per claim, every number read back from the
//! serialized metrics row it names.

use std::collections::BTreeMap;

use helictl_sim::run::T_MAX_EPSILON;
use serde::Serialize;
use serde_json::{Map, Value};

use super::e3;
use super::rows::{MetricsRow, ScenarioFacts};

/// Largest relative spread (max − min) / mean of the paper-ic settling times that still
/// counts as "nearly independent of the initial condition" (claim 5).
pub const SETTLING_SPREAD_LIMIT: f64 = 0.5;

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

#[cfg(test)]
mod tests {
    use super::*;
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
