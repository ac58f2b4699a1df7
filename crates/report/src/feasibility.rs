//! The feasibility map of claim 6a: the constrained proposed control on `paper-exp`
//! (c = 0.02) rerun over a small grid of encoder resolutions and rate-filter cut-offs, from
//! rest and started on the reference, plus the ideal sensor; `feasibility.json` and the
//! figure `feasibility` show the constraint violations of every setting.
//!
//! Every cell is one `helictl run` of `paper-exp` with the overrides it lists, so each can be
//! repeated alone.

use helictl_sim::run::Summary;
use serde::Serialize;

use crate::e3;

/// Where a feasibility run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// At rest at the origin, as `paper-exp` does (q1(0) = q2(0) = 0 while q̇_d(0) ≠ 0).
    Rest,
    /// On the reference: q1(0) = q_d(0), q2(0) = q̇_d(0).
    Reference,
}

impl Start {
    /// Both starts, in the map's panel order.
    pub const ALL: [Start; 2] = [Start::Rest, Start::Reference];

    /// The start as the map's text says it.
    pub fn label(self) -> &'static str {
        match self {
            Start::Rest => "from rest",
            Start::Reference => "started on the reference",
        }
    }

    /// The short name used in cell ids.
    pub fn key(self) -> &'static str {
        match self {
            Start::Rest => "rest",
            Start::Reference => "reference",
        }
    }
}

/// One run of the map.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// `start/counts/cut-off`, e.g. `rest/4096x8192/20Hz`, or `start/ideal`.
    pub id: String,
    /// Where the run starts.
    pub start: Start,
    /// Encoder counts per revolution (pitch, yaw); `None`: the ideal sensor.
    pub counts_per_rev: Option<[u32; 2]>,
    /// Cut-off of the rate filter (Hz); `None`: the ideal sensor.
    pub rate_cutoff_hz: Option<f64>,
    /// The `--set` overrides on the scenario that make this run (after the user's own).
    pub sets: Vec<String>,
    /// The command that repeats this run alone.
    pub command: String,
    /// Whether every sample was computed.
    pub complete: bool,
    /// Number of samples.
    pub samples: usize,
    /// Samples with ‖z1‖ ≥ c.
    pub violations: u64,
    /// min over samples of c − ‖z1‖ (rad).
    pub min_margin: f64,
    /// Time of the first violation (s).
    pub first_violation: Option<f64>,
    /// Barrier clamps counted by the controller.
    pub controller_violations: u64,
    /// Ripple RMS of the pitch voltage about its moving mean (V).
    pub theta_v_ripple_rms: f64,
    /// Ripple RMS of the yaw voltage about its moving mean (V).
    pub psi_v_ripple_rms: f64,
    /// Fraction of the run the pitch command is saturated.
    pub theta_saturated_fraction: f64,
    /// Fraction of the run the yaw command is saturated.
    pub psi_saturated_fraction: f64,
}

impl Cell {
    /// The cell of a finished run.
    pub fn new(
        start: Start,
        counts_per_rev: Option<[u32; 2]>,
        rate_cutoff_hz: Option<f64>,
        sets: Vec<String>,
        command: String,
        s: &Summary,
    ) -> Self {
        let setting = match (counts_per_rev, rate_cutoff_hz) {
            (Some([a, b]), Some(f)) => format!("{a}x{b}/{f}Hz"),
            _ => "ideal".to_string(),
        };
        let m = &s.metrics;
        Cell {
            id: format!("{}/{setting}", start.key()),
            start,
            counts_per_rev,
            rate_cutoff_hz,
            sets,
            command,
            complete: s.complete,
            samples: m.samples,
            violations: m.violations,
            min_margin: m.min_margin,
            first_violation: m.first_violation,
            controller_violations: s.controller_violations,
            theta_v_ripple_rms: m.theta.v_ripple_rms,
            psi_v_ripple_rms: m.psi.v_ripple_rms,
            theta_saturated_fraction: m.theta.saturated_fraction,
            psi_saturated_fraction: m.psi.saturated_fraction,
        }
    }

    /// Whether the run kept ‖z1‖ < c throughout.
    pub fn feasible(&self) -> bool {
        self.complete && self.violations == 0
    }

    /// The sensor setting as text, e.g. `4096/8192 counts, 20 Hz` or `ideal sensor`.
    pub fn setting(&self) -> String {
        match (self.counts_per_rev, self.rate_cutoff_hz) {
            (Some([a, b]), Some(f)) => format!("{a}/{b} counts, {f} Hz"),
            _ => "ideal sensor".to_string(),
        }
    }
}

/// The grid, its cells and the paper's setting (`feasibility.json`).
#[derive(Debug, Clone, Serialize)]
pub struct FeasibilityMap {
    /// The scenario rerun (`paper-exp`).
    pub scenario: String,
    /// The controller rerun (`proposed`).
    pub controller: String,
    /// The constraint as text.
    pub constraint: String,
    /// Encoder resolutions of the grid (counts per revolution, pitch and yaw).
    pub counts: Vec<[u32; 2]>,
    /// Rate-filter cut-offs of the grid (Hz).
    pub cutoffs: Vec<f64>,
    /// The scenario's own encoder resolution.
    pub paper_counts: [u32; 2],
    /// The scenario's own cut-off (Hz).
    pub paper_cutoff: f64,
    /// The grid's cells, start by start, cut-off by cut-off, resolution by resolution.
    pub cells: Vec<Cell>,
    /// The ideal sensor, one cell per start.
    pub ideal: Vec<Cell>,
}

impl FeasibilityMap {
    /// The grid cell of a start and setting.
    pub fn cell(&self, start: Start, counts: [u32; 2], cutoff: f64) -> Option<&Cell> {
        self.cells.iter().find(|c| {
            c.start == start && c.counts_per_rev == Some(counts) && c.rate_cutoff_hz == Some(cutoff)
        })
    }

    /// The ideal-sensor cell of a start.
    pub fn ideal(&self, start: Start) -> Option<&Cell> {
        self.ideal.iter().find(|c| c.start == start)
    }

    /// The cell with the paper's setting for a start.
    pub fn paper(&self, start: Start) -> Option<&Cell> {
        self.cell(start, self.paper_counts, self.paper_cutoff)
    }

    /// What the map shows, as sentences generated from its cells: the violations at the
    /// paper's setting, the fewest on the grid, which settings are feasible, and the ideal
    /// sensor, for each start.
    pub fn summary(&self) -> String {
        let mut parts = Vec::new();
        for start in Start::ALL {
            let cells: Vec<&Cell> = self.cells.iter().filter(|c| c.start == start).collect();
            if cells.is_empty() {
                continue;
            }
            let mut s = format!("{}:", start.label());
            if let Some(p) = self.paper(start) {
                s.push_str(&format!(
                    " {} of {} samples violate at the paper's setting ({}; min margin {} rad)",
                    p.violations,
                    p.samples,
                    p.setting(),
                    e3(p.min_margin)
                ));
            }
            let feasible: Vec<String> = cells
                .iter()
                .filter(|c| c.feasible())
                .map(|c| c.setting())
                .collect();
            if feasible.is_empty() {
                if let Some(best) = cells.iter().min_by_key(|c| c.violations) {
                    s.push_str(&format!(
                        "; no grid setting is feasible, the fewest violations are {} ({})",
                        best.violations,
                        best.setting()
                    ));
                }
            } else {
                s.push_str(&format!(
                    "; feasible (0 violations) at {} of {} settings: {}",
                    feasible.len(),
                    cells.len(),
                    feasible.join("; ")
                ));
            }
            if let Some(i) = self.ideal(start) {
                s.push_str(&format!(
                    "; ideal sensor: {} violations (min margin {} rad)",
                    i.violations,
                    e3(i.min_margin)
                ));
            }
            parts.push(s);
        }
        if parts.is_empty() {
            return "the feasibility map was not made".to_string();
        }
        format!(
            "feasibility map ({} on {}, violations of {} per sensor setting): {}",
            self.controller,
            self.scenario,
            self.constraint,
            parts.join(". ")
        )
    }
}
