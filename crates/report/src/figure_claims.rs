//! Claims 8–15: what the paper's text says about oscillations and fluctuations in Figs. 4, 8,
//! 9 and 10, one data row per claim, measured with the metrics of SPEC §8 (total variation
//! of z1, sign changes of z1 in the first 2 s, ripple of u and of the applied voltage about a
//! 0.1 s moving mean).

use crate::claims::{
    AXIS, ClaimDef, INSIDE_RULE, Outcome, Reader, Verdict, failing_axes, inside, not_below, times,
};
use crate::e3;
use crate::feasibility::Start;

/// A claim that one run's metric is below (or above) another run's on both axes.
#[derive(Clone)]
struct Compare {
    /// Row number.
    id: &'static str,
    /// What the paper claims.
    claim: String,
    /// The run that should be below (or above).
    a: String,
    /// The run it is compared with.
    b: String,
    /// How the text names `a` and `b`, e.g. `the proposed control`.
    names: [&'static str; 2],
    /// The metric, a field suffix of `metrics.json` (`theta_…`, `psi_…`).
    metric: &'static str,
    /// What the metric is, for the rule and the text.
    what: &'static str,
    /// Its unit (empty for a count).
    unit: &'static str,
    /// A second metric shown alongside (field suffix, what, unit).
    shown: Option<(&'static str, &'static str, &'static str)>,
    /// `false`: holds if `a` is below `b` on both axes; `true`: above.
    above: bool,
    /// Further measured context for why it fails.
    context: fn(&mut Reader, &Compare) -> Result<String, String>,
}

impl Compare {
    /// A row with nothing set: a caller of [`per_experiment`] gives the fields both
    /// experiments share and takes the rest from here, which [`per_experiment`] then sets
    /// (the id, the claim and the runs).
    const TEMPLATE: Compare = Compare {
        id: "",
        claim: String::new(),
        a: String::new(),
        b: String::new(),
        names: ["", ""],
        metric: "",
        what: "",
        unit: "",
        shown: None,
        above: false,
        context: nothing,
    };
}

/// A number as the table prints it: counts whole, the rest in short scientific form.
fn fmt(v: f64, unit: &str) -> String {
    if unit.is_empty() {
        format!("{v}")
    } else {
        e3(v)
    }
}

fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

impl Compare {
    fn rule(&self) -> String {
        let side = if self.above { "above" } else { "below" };
        let mut s = format!(
            "holds if {}'s {} is {side} {}'s on both axes (z11 and z12)",
            self.names[0], self.what, self.names[1]
        );
        if let Some((_, what, _)) = self.shown {
            s.push_str(&format!("; {what} is shown"));
        }
        s
    }

    /// `what: z11 x (a) vs y (b), z12 x vs y unit`.
    fn pair_text(&self, what: &str, unit: &str, a: [f64; 2], b: [f64; 2]) -> String {
        format!(
            "{what}: z11 {} ({}) vs {} ({}), z12 {} vs {}{}",
            fmt(a[0], unit),
            self.names[0],
            fmt(b[0], unit),
            self.names[1],
            fmt(a[1], unit),
            fmt(b[1], unit),
            unit_suffix(unit)
        )
    }

    fn measure(&self, r: &mut Reader) -> Outcome {
        let a = r.axes(&self.a, self.metric)?;
        let b = r.axes(&self.b, self.metric)?;
        let mut measured = self.pair_text(self.what, self.unit, a, b);
        if let Some((metric, what, unit)) = self.shown {
            let (x, y) = (r.axes(&self.a, metric)?, r.axes(&self.b, metric)?);
            measured.push_str(&format!("; {}", self.pair_text(what, unit, x, y)));
        }
        let holds = if self.above {
            a[0] > b[0] && a[1] > b[1]
        } else {
            a[0] < b[0] && a[1] < b[1]
        };
        let mut why = if self.above {
            not_above(a, b, self)
        } else {
            not_below(
                a,
                b,
                &format!("{}'s {}", self.names[0], self.what),
                &format!("{}'s", self.names[1]),
            )
        };
        let context = (self.context)(r, self)?;
        if !context.is_empty() {
            why.push_str("; ");
            why.push_str(&context);
        }
        Ok(Verdict {
            measured,
            holds,
            why,
        })
    }
}

/// Why an "above on both axes" comparison failed: the axes where `a` is not above `b`.
fn not_above(a: [f64; 2], b: [f64; 2], c: &Compare) -> String {
    let parts = failing_axes(a, b, std::cmp::Ordering::Greater, |i| {
        format!(
            "on {} {}'s {} is only {} {}'s ({} vs {}{})",
            AXIS[i],
            c.names[0],
            c.what,
            times(a[i], b[i]),
            c.names[1],
            fmt(a[i], c.unit),
            fmt(b[i], c.unit),
            unit_suffix(c.unit)
        )
    });
    parts.join("; ")
}

/// No further context.
fn nothing(_: &mut Reader, _: &Compare) -> Result<String, String> {
    Ok(String::new())
}

/// The scenario of a run key `scenario/…`.
fn scenario_of(run: &str) -> &str {
    run.split('/').next().unwrap_or(run)
}

/// Claim 9: how much of the command's fluctuation reaches the applied voltage.
fn through_quantizer(r: &mut Reader, c: &Compare) -> Result<String, String> {
    let (ua, ub) = (r.axes(&c.a, "u_ripple_rms")?, r.axes(&c.b, "u_ripple_rms")?);
    let (va, vb) = (r.axes(&c.a, "v_ripple_rms")?, r.axes(&c.b, "v_ripple_rms")?);
    let below = va[0] < vb[0] && va[1] < vb[1];
    let passes = if below {
        "yet the applied voltage's ripple is below the finite-time control's on both axes"
    } else {
        "and the applied voltage's ripple is not below the finite-time control's on both axes"
    };
    // What the numbers say the quantizer does with the command's fluctuations.
    let smooths = ua[0] > va[0] && ua[1] > va[1];
    let conclusion = match (smooths, below) {
        (true, true) => {
            "the hysteresis quantizer holds its level through the command's fast small \
             fluctuations"
        }
        (true, false) => {
            "the quantizer smooths the command, but not to below the finite-time control's \
             applied ripple"
        }
        (false, _) => {
            "the quantizer passes the command's fluctuations on: on at least one axis the \
             applied voltage ripples as much as the command"
        }
    };
    Ok(format!(
        "{}'s command fluctuates {} and {} as much as its applied voltage (ripple of u {} and {} \
         V, of V_f, V_d {} and {} V; {}: {} and {}); {passes} ({} and {} vs {} and {} V): \
         {conclusion}",
        c.names[0],
        times(ua[0], va[0]),
        times(ua[1], va[1]),
        e3(ua[0]),
        e3(ua[1]),
        e3(va[0]),
        e3(va[1]),
        c.names[1],
        times(ub[0], vb[0]),
        times(ub[1], vb[1]),
        e3(va[0]),
        e3(va[1]),
        e3(vb[0]),
        e3(vb[1])
    ))
}

/// Claims 11, 14, 15: what the constrained proposed control does on the scenario.
fn constrained(r: &mut Reader, c: &Compare) -> Result<String, String> {
    let run = format!("{}/proposed", scenario_of(&c.a));
    let v = r.num(&run, "violations")?;
    let n = r.num(&run, "samples")?;
    let clamps = r.num(&run, "controller_violations")?;
    let sat = r.axes(&run, "saturated_fraction")?;
    let state = if v > 0.0 {
        // The claim that measures this run's constraint: 6a on paper-exp, 6b on the relaxed one.
        let claim = match scenario_of(&c.a) {
            "paper-exp" => " (claim 6a)",
            "paper-exp-relaxed" => " (claim 6b)",
            _ => "",
        };
        format!("its constraint is not feasible there{claim}")
    } else {
        "it stays inside its constraint".to_string()
    };
    Ok(format!(
        "the constrained control ({run}) has {v} of {n} samples outside c, its barrier was \
         clamped {clamps} times and its voltages are saturated {:.1} % and {:.1} % of the time: \
         {state}",
        100.0 * sat[0],
        100.0 * sat[1]
    ))
}

/// Claims 12 and 15: the constrained control's voltage ripple with the paper's encoder and
/// with the ideal sensor, from the feasibility runs.
fn sensor(r: &mut Reader, _: &Compare) -> Result<String, String> {
    let Some(map) = r.map else {
        return Ok(String::new());
    };
    let (Some(p), Some(i)) = (map.paper(Start::Rest), map.ideal(Start::Rest)) else {
        return Ok(String::new());
    };
    let pv = [
        r.cell(p, "theta_v_ripple_rms"),
        r.cell(p, "psi_v_ripple_rms"),
    ];
    let iv = [
        r.cell(i, "theta_v_ripple_rms"),
        r.cell(i, "psi_v_ripple_rms"),
    ];
    let (verb, cause) = if iv[0] < pv[0] && iv[1] < pv[1] {
        (
            "falls",
            "the encoder-derived rates, amplified by the barrier's gain, drive it",
        )
    } else {
        ("does not fall", "the encoder is not what drives it")
    };
    Ok(format!(
        "on {} the constrained control's voltage ripple (V_f, V_d) {verb} from {} and {} V with \
         the paper's encoder ({}) to {} and {} V with exact angles and rates (feasibility runs \
         {} and {}): {cause}",
        map.scenario,
        e3(pv[0]),
        e3(pv[1]),
        p.setting(),
        e3(iv[0]),
        e3(iv[1]),
        p.id,
        i.id
    ))
}

/// Claims 15: both contexts.
fn constrained_and_sensor(r: &mut Reader, c: &Compare) -> Result<String, String> {
    let a = constrained(r, c)?;
    let b = sensor(r, c)?;
    Ok(if b.is_empty() { a } else { format!("{a}; {b}") })
}

const PROPOSED: &str = "the proposed control";
const FINITE: &str = "the finite-time control";
const UNCONSTRAINED: &str = "the unconstrained control";
const CONSTRAINED: &str = "the constrained control";
/// The experiment scenarios, each claim's `a` and `b` rows.
const EXP: [(&str, &str); 2] = [("a", "paper-exp"), ("b", "paper-exp-relaxed")];

/// Claims 8–10: the proposed against the finite-time control in simulation (Fig. 4).
fn simulation_comparisons() -> Vec<Compare> {
    let sim = |c: &str| format!("paper-sim/{c}");
    vec![
        Compare {
            id: "8",
            claim: "Compared with the finite-time control, the proposed control exhibits fewer \
                    oscillations at the beginning (paper-sim, Fig. 4(c)–(d))"
                .into(),
            a: sim("proposed"),
            b: sim("finite-time"),
            names: [PROPOSED, FINITE],
            metric: "sign_changes_start",
            what: "number of sign changes of z1 in the first 2 s",
            unit: "",
            shown: Some((
                "tv_per_s_start",
                "total variation of z1 per second in the first 2 s",
                "rad/s",
            )),
            above: false,
            context: nothing,
        },
        Compare {
            id: "9",
            claim: "The proposed control offers superior input responses to the finite-time \
                    control (paper-sim, Fig. 4(e))"
                .into(),
            a: sim("proposed"),
            b: sim("finite-time"),
            names: [PROPOSED, FINITE],
            metric: "u_ripple_rms",
            what: "ripple of the control input u about its 0.1 s moving mean (RMS)",
            unit: "V",
            shown: None,
            above: false,
            context: through_quantizer,
        },
        Compare {
            id: "10",
            claim: "The proposed control's quantized signals have smaller fluctuations than the \
                    finite-time control's (paper-sim, Fig. 4(f))"
                .into(),
            a: sim("proposed"),
            b: sim("finite-time"),
            names: [PROPOSED, FINITE],
            metric: "v_ripple_rms",
            what: "ripple of the quantized voltage about its 0.1 s moving mean (RMS)",
            unit: "V",
            shown: Some((
                "v_tv_per_s",
                "total variation of the quantized voltage per second",
                "V/s",
            )),
            above: false,
            context: nothing,
        },
    ]
}

/// Claims 11–12: the proposed control without against with the output constraint in the
/// experiments (Fig. 8); `c_of` gives a scenario's constraint as text.
fn constraint_comparisons(c_of: &dyn Fn(&str) -> String) -> Vec<Compare> {
    let runs = ["proposed-unconstrained", "proposed"];
    let mut rows = per_experiment(
        ["11a", "11b"],
        "Without the output constraint the errors exhibit significant oscillations",
        ("8(c)", runs),
        c_of,
        Compare {
            names: [UNCONSTRAINED, CONSTRAINED],
            metric: "tv_per_s",
            what: "total variation of z1 per second",
            unit: "rad/s",
            shown: None,
            above: true,
            context: constrained,
            ..Compare::TEMPLATE
        },
    );
    rows.extend(per_experiment(
        ["12a", "12b"],
        "Without the output constraint the input voltage falls short of the expected \
         results, read as: it fluctuates more than with the constraint",
        ("8(d)", runs),
        c_of,
        Compare {
            names: [UNCONSTRAINED, CONSTRAINED],
            metric: "v_ripple_rms",
            what: "ripple of the applied voltage about its 0.1 s moving mean (RMS)",
            unit: "V",
            shown: None,
            above: true,
            context: sensor,
            ..Compare::TEMPLATE
        },
    ));
    rows
}

/// `row` once per experiment of [`EXP`], with the id from `ids`: the claim `said` followed
/// by the scenario, its constraint and the figure panel of `(figure, runs)`, comparing the
/// scenario's runs of the controllers `runs` (`a`, `b`).
fn per_experiment(
    ids: [&'static str; 2],
    said: &str,
    (figure, runs): (&str, [&str; 2]),
    c_of: &dyn Fn(&str) -> String,
    row: Compare,
) -> Vec<Compare> {
    ids.into_iter()
        .zip(EXP)
        .map(|(id, (_, s))| Compare {
            id,
            claim: format!("{said} ({s}, {}, Fig. {figure})", c_of(s)),
            a: format!("{s}/{}", runs[0]),
            b: format!("{s}/{}", runs[1]),
            ..row.clone()
        })
        .collect()
}

/// Claims 13: the finite-time control's errors inside the constraint in the experiments
/// (Fig. 9).
fn finite_time_inside<'a>(c_of: &dyn Fn(&str) -> String) -> Vec<ClaimDef<'a>> {
    let mut defs = Vec::new();
    for (x, s) in EXP {
        let run = format!("{s}/finite-time");
        defs.push(ClaimDef {
            id: format!("13{x}"),
            claim: format!(
                "The finite-time control's errors stay within the constraint range ({s}, {}, \
                 Fig. 9(c))",
                c_of(s)
            ),
            rule: INSIDE_RULE.into(),
            measure: Box::new(move |r| inside(r, &run)),
        });
    }
    defs
}

/// Claims 14–15: the proposed against the finite-time control in the experiments
/// (Fig. 10).
fn experiment_comparisons(c_of: &dyn Fn(&str) -> String) -> Vec<Compare> {
    let runs = ["proposed", "finite-time"];
    let mut later = per_experiment(
        ["14a", "14b"],
        "The proposed control exhibits less volatility in the system errors than the \
         finite-time control",
        ("10(a)", runs),
        c_of,
        Compare {
            names: [PROPOSED, FINITE],
            metric: "tv_per_s",
            what: "total variation of z1 per second",
            unit: "rad/s",
            shown: None,
            above: false,
            context: constrained,
            ..Compare::TEMPLATE
        },
    );
    later.extend(per_experiment(
        ["15a", "15b"],
        "The proposed control has smaller input oscillations than the finite-time control",
        ("10(b)", runs),
        c_of,
        Compare {
            names: [PROPOSED, FINITE],
            metric: "v_ripple_rms",
            what: "ripple of the applied voltage about its 0.1 s moving mean (RMS)",
            unit: "V",
            shown: Some((
                "v_tv_per_s",
                "total variation of the applied voltage per second",
                "V/s",
            )),
            above: false,
            context: constrained_and_sensor,
            ..Compare::TEMPLATE
        },
    ));
    later
}

/// The rows of claims 8–15.
pub(super) fn claims<'a>(c_of: &dyn Fn(&str) -> String) -> Vec<ClaimDef<'a>> {
    let mut rows = simulation_comparisons();
    rows.extend(constraint_comparisons(c_of));
    let mut defs: Vec<ClaimDef<'a>> = rows.into_iter().map(def).collect();
    defs.extend(finite_time_inside(c_of));
    defs.extend(experiment_comparisons(c_of).into_iter().map(def));
    defs
}

/// The claim row of a comparison.
fn def<'a>(c: Compare) -> ClaimDef<'a> {
    ClaimDef {
        id: c.id.to_string(),
        claim: c.claim.clone(),
        rule: c.rule(),
        measure: Box::new(move |r| c.measure(r)),
    }
}
