//! The readings in words: the section of `report.html`, the terminal lines and the
//! Markdown table of `docs/claims.md`, generated from the results so they change when the
//! results do.

use helictl_report::{ReadingsSection, ReportFigure};

use super::STEM;
use super::output::{ClaimSummary, Results};
use super::stats::Deciding;

/// Below this upper interval bound a claim counts as failing whatever the reading; above
/// [`ROBUST_HOLDS`] as holding.
const ROBUST_FAILS: f64 = 0.2;
/// The lower interval bound above which a claim holds whatever the reading.
const ROBUST_HOLDS: f64 = 0.8;

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn today(c: &ClaimSummary) -> &'static str {
    if c.today { "holds" } else { "does not hold" }
}

/// What the deciding choice does, e.g. "`key`: 0 % with ≤ 4.9, 80 % with > 4.9".
fn deciding_text(d: &Deciding) -> String {
    let [a, b] = &d.groups;
    format!(
        "`{}` ({}): it holds in {} of readings with {} ({} of {}) and in {} with {} ({} of {})",
        d.key,
        if d.split == "median" {
            "split at its median"
        } else {
            "per value"
        },
        pct(a.hold_fraction),
        a.label,
        a.holds,
        a.readings,
        pct(b.hold_fraction),
        b.label,
        b.holds,
        b.readings
    )
}

/// The kind of a claim over the readings: holds or fails whatever the reading, or depends.
fn kind(c: &ClaimSummary) -> &'static str {
    if c.interval[0] >= ROBUST_HOLDS {
        "holds in (nearly) every reading"
    } else if c.interval[1] <= ROBUST_FAILS {
        "fails in (nearly) every reading"
    } else {
        "depends on the reading"
    }
}

/// One generated line per claim.
pub fn claim_line(c: &ClaimSummary) -> String {
    let mut s = format!(
        "{}. holds in {} of {} readings ({}, 95 % interval {}–{}); today it {}; it {}",
        c.id,
        c.holds,
        c.readings,
        pct(c.hold_fraction),
        pct(c.interval[0]),
        pct(c.interval[1]),
        today(c),
        kind(c)
    );
    match &c.deciding {
        Some(d) => s.push_str(&format!(
            "; the choice that decides it most is {}",
            deciding_text(d)
        )),
        None => s.push_str("; no choice changes it"),
    }
    s
}

/// The summary paragraph: how many claims hold or fail whatever the reading, and which
/// of today's verdicts are not what most readings give.
fn summary(claims: &[ClaimSummary], count: u64) -> String {
    let of = |k: &str| -> Vec<&str> {
        claims
            .iter()
            .filter(|c| kind(c) == k)
            .map(|c| c.id.as_str())
            .collect()
    };
    let list = |v: &[&str]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let (holds, fails, depends) = (
        of("holds in (nearly) every reading"),
        of("fails in (nearly) every reading"),
        of("depends on the reading"),
    );
    let minority: Vec<&str> = claims
        .iter()
        .filter(|c| c.today != (c.hold_fraction >= 0.5))
        .map(|c| c.id.as_str())
        .collect();
    format!(
        "Over {count} readings of the paper's unstated choices (sweeps/paper-readings.toml), {} \
         claims hold whatever the reading (95 % interval above {}): {}; {} fail whatever the \
         reading (interval below {}): {}; {} depend on the reading: {}. Today's verdict is the \
         minority verdict over the readings for: {}.",
        holds.len(),
        pct(ROBUST_HOLDS),
        list(&holds),
        fails.len(),
        pct(ROBUST_FAILS),
        list(&fails),
        depends.len(),
        list(&depends),
        list(&minority)
    )
}

/// The section of `report.html`.
pub fn section(results: &Results, claims: &[ClaimSummary], png: Vec<u8>) -> ReadingsSection {
    let count = results.readings.len() as u64;
    let rows = claims
        .iter()
        .map(|c| {
            vec![
                c.id.clone(),
                format!("{} / {}", c.holds, c.readings),
                format!("{:.3}", c.hold_fraction),
                format!("{:.3}–{:.3}", c.interval[0], c.interval[1]),
                today(c).to_string(),
                c.deciding.as_ref().map_or("—".into(), |d| d.key.clone()),
                c.deciding.as_ref().map_or("—".into(), Deciding::split_text),
            ]
        })
        .collect();
    ReadingsSection {
        summary: summary(claims, count),
        head: [
            "claim",
            "holds",
            "fraction",
            "95 % interval",
            "today",
            "deciding choice",
            "fractions (split)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
        lines: claims.iter().map(claim_line).collect(),
        axes: results
            .plan
            .axes
            .iter()
            .map(|a| {
                format!(
                    "{}: today {} ({}); {}",
                    a.label,
                    helictl_study::sweep::toml_inline(&a.today),
                    a.scope.spec.as_deref().unwrap_or("—"),
                    a.scope.reason.as_deref().unwrap_or("")
                )
            })
            .collect(),
        figure: ReportFigure {
            stem: STEM.to_string(),
            caption: format!(
                "Fraction of {count} readings in which each claim holds, with 95 % Wilson \
                 intervals; above each bar today's verdict (● holds, ✕ does not)."
            ),
            png,
        },
    }
}

/// The terminal lines: the summary and one line per claim.
pub fn terminal(claims: &[ClaimSummary], count: u64) -> String {
    let mut s = format!("{}\n", summary(claims, count));
    for c in claims {
        s.push_str(&format!("  {}\n", claim_line(c)));
    }
    s
}

/// The Markdown table of the readings (for `docs/claims.md`).
pub fn markdown(claims: &[ClaimSummary]) -> String {
    let mut s = String::from(
        "| # | holds | fraction | 95 % interval | today | deciding choice | fractions (split) |\n|---|---|---|---|---|---|---|\n",
    );
    for c in claims {
        let (key, split) = c
            .deciding
            .as_ref()
            .map_or(("—".to_string(), "—".to_string()), |d| {
                (format!("`{}`", d.key), d.split_text())
            });
        s.push_str(&format!(
            "| {} | {} / {} | {:.3} | {:.3}–{:.3} | {} | {key} | {split} |\n",
            c.id,
            c.holds,
            c.readings,
            c.hold_fraction,
            c.interval[0],
            c.interval[1],
            today(c)
        ));
    }
    s
}
