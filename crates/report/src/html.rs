//! `report.html`: one self-contained page with the claims, the figures, the metrics and the
//! resolved scenarios.

use std::fmt::Write as _;

use helictl_sim::metrics::AxisMetrics;
use helictl_sim::run::T_MAX_EPSILON;

use crate::claims::Claim;
use crate::e3;
use crate::rows::MetricsRow;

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
    /// The feasibility map of claim 6a, when it was drawn.
    pub feasibility: Option<&'a ReportFigure>,
    /// The claims over the readings of the paper (`helictl paper --readings`).
    pub readings: Option<&'a ReadingsSection>,
}

/// The section "How much each verdict depends on the reading" (`helictl paper --readings`):
/// generated text, a table, one line per claim, the axes and the figure.
pub struct ReadingsSection {
    /// The summary paragraph.
    pub summary: String,
    /// The table's column headings.
    pub head: Vec<String>,
    /// The table's rows, one per claim.
    pub rows: Vec<Vec<String>>,
    /// One generated line per claim.
    pub lines: Vec<String>,
    /// One line per axis of the readings file: label, today's value, SPEC section, reason.
    pub axes: Vec<String>,
    /// The figure.
    pub figure: ReportFigure,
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

/// One column of [`metrics_table`] (or two, one per axis: θ's then ψ's).
enum Column {
    /// A column of the run.
    Run(&'static str, fn(&MetricsRow) -> String),
    /// A column per axis, headed `[θ's, ψ's]`.
    Axes([&'static str; 2], fn(&AxisMetrics) -> String),
}

fn fixed3(x: f64) -> String {
    format!("{x:.3}")
}

fn or_dash(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), fixed3)
}

/// The columns of [`metrics_table`], in order; headings and cells both come from here.
const METRICS_COLUMNS: &[Column] = &[
    Column::Run("run", |r| r.run.clone()),
    Column::Run("kind", |r| r.kind.clone()),
    Column::Run("complete", |r| {
        if r.complete {
            "yes".into()
        } else {
            format!("NO: {}", r.termination)
        }
    }),
    Column::Axes(["RMS z11", "RMS z12"], |a| e3(a.rms)),
    Column::Axes(["RMS z11 2nd half", "RMS z12 2nd half"], |a| {
        e3(a.rms_last_half)
    }),
    Column::Axes(["max|z11|", "max|z12|"], |a| e3(a.max_abs)),
    Column::Axes(["IAE z11", "IAE z12"], |a| e3(a.iae)),
    Column::Axes(["ITAE z11", "ITAE z12"], |a| e3(a.itae)),
    Column::Axes(["settle θ (s)", "settle ψ (s)"], |a| {
        opt(a.settling_time, 3)
    }),
    Column::Run("settle (s)", |r| opt(r.metrics.settling_time, 3)),
    Column::Run("T_max (s)", |r| or_dash(r.fixed_time_bound)),
    Column::Run("min margin", |r| e3(r.metrics.min_margin)),
    Column::Run("violations", |r| r.metrics.violations.to_string()),
    Column::Run("first violation (s)", |r| {
        or_dash(r.metrics.first_violation)
    }),
    Column::Axes(
        ["applied energy θ (V²s)", "applied energy ψ (V²s)"],
        |a| e3(a.control_energy),
    ),
    Column::Axes(["saturated u1", "saturated u2"], |a| {
        fixed3(a.saturated_fraction)
    }),
    Column::Run("quantizer switches", |r| {
        r.quantizer_switches_total.to_string()
    }),
    Column::Axes(["TV z11 (rad/s)", "TV z12 (rad/s)"], |a| e3(a.tv_per_s)),
    Column::Axes(["TV z11 0–2 s", "TV z12 0–2 s"], |a| {
        e3(a.tv_per_s_start)
    }),
    Column::Axes(
        ["sign changes z11 0–2 s", "sign changes z12 0–2 s"],
        |a| a.sign_changes_start.to_string(),
    ),
    Column::Axes(["ripple u1 (V)", "ripple u2 (V)"], |a| e3(a.u_ripple_rms)),
    Column::Axes(["ripple V_f (V)", "ripple V_d (V)"], |a| e3(a.v_ripple_rms)),
    Column::Axes(["TV V_f (V/s)", "TV V_d (V/s)"], |a| e3(a.v_tv_per_s)),
    Column::Run("barrier clamps", |r| r.controller_violations.to_string()),
    Column::Run("wall (s)", |r| fixed3(r.wall_time)),
];

/// The headings of [`metrics_table`].
fn metrics_head() -> Vec<&'static str> {
    let mut h = Vec::new();
    for c in METRICS_COLUMNS {
        match c {
            Column::Run(name, _) => h.push(*name),
            Column::Axes(names, _) => h.extend(names),
        }
    }
    h
}

/// One run's row of [`metrics_table`], as text, in the order of [`metrics_head`].
fn metrics_cells(r: &MetricsRow) -> Vec<String> {
    let mut cells = Vec::new();
    for c in METRICS_COLUMNS {
        match c {
            Column::Run(_, cell) => cells.push(cell(r)),
            Column::Axes(_, cell) => cells.extend([cell(&r.metrics.theta), cell(&r.metrics.psi)]),
        }
    }
    cells
}

/// The metrics table of some runs.
fn metrics_table(html: &mut String, rows: &[&MetricsRow]) {
    html.push_str("<div class=\"wide\"><table>\n<tr>");
    for (i, h) in metrics_head().iter().enumerate() {
        let class = if i < 2 { " class=\"l\"" } else { "" };
        let _ = write!(html, "<th{class}>{}</th>", esc(h));
    }
    html.push_str("</tr>\n");
    for r in rows {
        let cells = metrics_cells(r);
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
    intro(&mut h, rep);
    claims_table(&mut h, rep.claims);
    failing_claims(&mut h, rep.claims);
    if let Some(f) = rep.feasibility {
        feasibility_figure(&mut h, f);
    }
    if let Some(r) = rep.readings {
        readings_section(&mut h, r);
    }
    fixed_time_table(&mut h, rep);
    initial_conditions_table(&mut h, rep.rows);
    for s in rep.sections {
        section(&mut h, s, rep.rows);
    }
    h.push_str("</body>\n</html>\n");
    h
}

/// The page head and the introduction: what the report reruns and the command that made it.
fn intro(h: &mut String, rep: &Report) {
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
}

/// The table "paper's claim — measured", one row per claim with its verdict.
fn claims_table(h: &mut String, claims: &[Claim]) {
    h.push_str(
        "<h2>The paper's claims — measured</h2>\n<table>\n<tr><th>#</th>\
        <th class=\"l\">paper's claim</th><th class=\"l\">rule</th>\
        <th class=\"l\">measured</th><th class=\"l\">verdict</th></tr>\n",
    );
    for c in claims {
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
}

/// Why each claim that does not hold fails (nothing when every claim holds).
fn failing_claims(h: &mut String, claims: &[Claim]) {
    let failing: Vec<&Claim> = claims.iter().filter(|c| c.why.is_some()).collect();
    if !failing.is_empty() {
        h.push_str(
            "<h3 id=\"why\">Why the claims that do not hold fail</h3>\n<p>Generated from the \
             runs' numbers (each is in <code>claims.json</code> with its source).</p>\n<ul>\n",
        );
        for c in failing {
            let _ = writeln!(
                h,
                "<li><b>{}.</b> {}</li>",
                esc(&c.id),
                esc(c.why.as_deref().unwrap_or_default())
            );
        }
        h.push_str("</ul>\n");
    }
}

/// The readings section: summary, table, figure, one line per claim and the axes.
fn readings_section(h: &mut String, r: &ReadingsSection) {
    h.push_str(
        "<h2 id=\"readings\">How much each verdict depends on the reading of the paper</h2>\n",
    );
    let _ = writeln!(h, "<p>{}</p>", esc(&r.summary));
    h.push_str("<table>\n<tr>");
    for (i, c) in r.head.iter().enumerate() {
        let class = if i == 0 || i >= 5 { " class=\"l\"" } else { "" };
        let _ = write!(h, "<th{class}>{}</th>", esc(c));
    }
    h.push_str("</tr>\n");
    for row in &r.rows {
        h.push_str("<tr>");
        for (i, c) in row.iter().enumerate() {
            let class = match (i, c.as_str()) {
                (4, "holds") => " class=\"ok\"",
                (4, _) => " class=\"no\"",
                (0, _) | (5.., _) => " class=\"l\"",
                _ => "",
            };
            let _ = write!(h, "<td{class}>{}</td>", esc(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    let _ = writeln!(
        h,
        "<figure id=\"{}\"><img alt=\"{}\" src=\"data:image/png;base64,{}\">\
         <figcaption>{} ({}.png, {}.svg; every reading in {}.json)</figcaption></figure>",
        esc(&r.figure.stem),
        esc(&r.figure.caption),
        base64(&r.figure.png),
        esc(&r.figure.caption),
        esc(&r.figure.stem),
        esc(&r.figure.stem),
        esc(&r.figure.stem)
    );
    for (title, items) in [
        ("Per claim", &r.lines),
        ("The choices (axes of the readings file)", &r.axes),
    ] {
        let _ = writeln!(h, "<h3>{}</h3>\n<ul>", esc(title));
        for l in items {
            let _ = writeln!(h, "<li>{}</li>", esc(l));
        }
        h.push_str("</ul>\n");
    }
}

/// The feasibility map of claim 6a, inlined.
fn feasibility_figure(h: &mut String, f: &ReportFigure) {
    figure(
        h,
        f,
        "; every cell in feasibility.json with the <code>helictl run</code> command that repeats it",
    );
}

/// Figure `f` inlined, its caption naming its files and then `more` (HTML).
fn figure(h: &mut String, f: &ReportFigure, more: &str) {
    let stem = esc(&f.stem);
    let _ = writeln!(
        h,
        "<figure id=\"{stem}\"><img alt=\"{caption}\" src=\"data:image/png;base64,{png}\">\
         <figcaption>{caption} ({stem}.png, {stem}.svg{more})</figcaption></figure>",
        caption = esc(&f.caption),
        png = base64(&f.png),
    );
}

/// The fixed-time bound T_max of Eq. 57 against the measured settling times, per proposed
/// run.
fn fixed_time_table(h: &mut String, rep: &Report) {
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
        let below = match r.metrics.settling_time {
            Some(t) if t < tmax => "yes",
            Some(_) => "no",
            None => "no (never settles)",
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{tmax:.3}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"l\">{below}</td></tr>",
            esc(&r.run),
            opt(r.metrics.theta.settling_time, 3),
            opt(r.metrics.psi.settling_time, 3),
            opt(r.metrics.settling_time, 3)
        );
    }
    h.push_str("</table>\n");
}

/// The settling time per initial condition of paper-ic.
fn initial_conditions_table(h: &mut String, rows: &[MetricsRow]) {
    h.push_str(
        "<h2>Settling time per initial condition (paper-ic)</h2>\n<table>\n\
         <tr><th class=\"l\">start</th><th>max|z11| (rad)</th><th>max|z12| (rad)</th>\
         <th>settle θ (s)</th><th>settle ψ (s)</th><th>settle both (s)</th><th>T_max (s)</th>\
         <th class=\"l\">below T_max</th></tr>\n",
    );
    for r in rows.iter().filter(|r| r.scenario == "paper-ic") {
        let below = match (r.metrics.settling_time, r.fixed_time_bound) {
            (Some(t), Some(b)) if t < b => "yes",
            _ => "no",
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td class=\"l\">{below}</td></tr>",
            esc(r.case.as_deref().unwrap_or("")),
            e3(r.metrics.theta.max_abs),
            e3(r.metrics.psi.max_abs),
            opt(r.metrics.theta.settling_time, 3),
            opt(r.metrics.psi.settling_time, 3),
            opt(r.metrics.settling_time, 3),
            opt(r.fixed_time_bound, 3)
        );
    }
    h.push_str("</table>\n");
}

/// One scenario's section: its description, figures, metrics table and resolved TOML.
fn section(h: &mut String, s: &ReportSection, rows: &[MetricsRow]) {
    let _ = writeln!(
        h,
        "<h2 id=\"{0}\">{0}</h2>\n<p>{1}</p>\n<p>Constraint: {2}.</p>",
        esc(&s.name),
        esc(&s.description),
        esc(&s.constraint)
    );
    for f in &s.figures {
        figure(h, f, "");
    }
    let runs: Vec<&MetricsRow> = rows.iter().filter(|r| r.scenario == s.name).collect();
    metrics_table(h, &runs);
    let _ = writeln!(
        h,
        "<details><summary>Parameters: the resolved scenario</summary><pre>{}</pre></details>",
        esc(&s.toml)
    );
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
    }
}
