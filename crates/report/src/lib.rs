//! The report of `helictl paper` and the figures of `helictl`: what the paper's runs are
//! measured to show, and the charts that show it. A library, so the command-line tool and
//! the Python package draw the same report in-process.
//!
//! The report: the flat metrics rows of `metrics.json` and `metrics.csv`, the table "paper's
//! claim — measured" (`claims.json`, `claims.md`) and the self-contained `report.html`.
//! Every number of a claim is read back from the serialized metrics row it names (run and
//! field), so `claims.json` and `metrics.json` agree by construction and a reader can check
//! each verdict against the rows.
//!
//! Split by concern: [`rows`](MetricsRow) (the metrics rows), [`claims`](fn@claims) (the
//! claims and their rules; claims 8–15 on oscillations in their own module), the
//! feasibility map of claim 6a ([`FeasibilityMap`]), the claims for the terminal and as
//! Markdown ([`claims_text`], [`claims_markdown`]) and [`html`](fn@html) (`report.html`).
//!
//! The figures: [`plot`] (the paper's Figs. 3–10 from recorded traces, PNG and SVG, with the
//! bundled font), [`feasibility_plot`] (the map of claim 6a), [`identify_plot`] (`helictl
//! identify`'s fit) and [`tune_plot`] (`helictl tune`'s search). Every file is written with
//! [`atomic`], never left truncated.

#![warn(missing_docs)]

pub mod atomic;
mod claims;
mod feasibility;
pub mod feasibility_plot;
mod figure_claims;
mod html;
pub mod identify_plot;
pub mod plot;
mod rows;
mod text;
pub mod tune_plot;

pub use claims::{Claim, claims};
pub use feasibility::{Cell, FeasibilityMap, Start};
pub use html::{ReadingsSection, Report, ReportFigure, ReportSection, html};
pub use rows::{MetricsRow, ScenarioFacts, constraint_text};
pub use text::{claims_markdown, claims_text};

/// A number in the report's short scientific format, e.g. `6.274e-4`.
fn e3(v: f64) -> String {
    format!("{v:.3e}")
}
