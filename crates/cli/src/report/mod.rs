//! What `helictl paper` concludes from its runs: the flat metrics rows of `metrics.json` and
//! `metrics.csv`, the table "paper's claim — measured" (`claims.json`, `claims.md`) and the
//! self-contained `report.html`.
//!
//! Every number of a claim is read back from the serialized metrics row it names (run and
//! field), so `claims.json` and `metrics.json` agree by construction and a reader can check
//! each verdict against the rows.
//!
//! Split by concern: [`rows`] (the metrics rows), [`claims`](mod@claims) (the claims and
//! their rules; claims 8–15 on oscillations in [`figure_claims`]), [`feasibility`] (the map
//! of claim 6a), [`text`] (the claims for the terminal and as Markdown) and
//! [`html`](mod@html) (`report.html`).

mod claims;
mod feasibility;
mod figure_claims;
mod html;
mod rows;
mod text;

pub use claims::{Claim, claims};
pub use feasibility::{Cell, FeasibilityMap, Start};
pub use html::{ReadingsSection, Report, ReportFigure, ReportSection, html};
pub use rows::{MetricsRow, ScenarioFacts, constraint_text};
pub use text::{claims_markdown, claims_text};

/// A number in the report's short scientific format, e.g. `6.274e-4`.
fn e3(v: f64) -> String {
    format!("{v:.3e}")
}
