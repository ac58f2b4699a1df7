//! The flat metrics rows of `metrics.json` and `metrics.csv`, and the scenario facts the
//! claims need.

use helictl_sim::run::Summary;
use serde::Serialize;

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
    pub theta_command_energy: f64,
    pub theta_switches: u64,
    pub theta_switches_per_s: f64,
    pub theta_saturated_fraction: f64,
    pub theta_tv_per_s: f64,
    pub theta_tv_per_s_start: f64,
    pub theta_sign_changes_start: u64,
    pub theta_u_ripple_rms: f64,
    pub theta_v_ripple_rms: f64,
    pub theta_v_tv_per_s: f64,
    pub psi_rms: f64,
    pub psi_iae: f64,
    pub psi_ise: f64,
    pub psi_itae: f64,
    pub psi_max_abs: f64,
    pub psi_rms_last_half: f64,
    pub psi_settling_time: Option<f64>,
    pub psi_control_energy: f64,
    pub psi_command_energy: f64,
    pub psi_switches: u64,
    pub psi_switches_per_s: f64,
    pub psi_saturated_fraction: f64,
    pub psi_tv_per_s: f64,
    pub psi_tv_per_s_start: f64,
    pub psi_sign_changes_start: u64,
    pub psi_u_ripple_rms: f64,
    pub psi_v_ripple_rms: f64,
    pub psi_v_tv_per_s: f64,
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
            theta_command_energy: t.command_energy,
            theta_switches: t.switches,
            theta_switches_per_s: t.switches_per_s,
            theta_saturated_fraction: t.saturated_fraction,
            theta_tv_per_s: t.tv_per_s,
            theta_tv_per_s_start: t.tv_per_s_start,
            theta_sign_changes_start: t.sign_changes_start,
            theta_u_ripple_rms: t.u_ripple_rms,
            theta_v_ripple_rms: t.v_ripple_rms,
            theta_v_tv_per_s: t.v_tv_per_s,
            psi_rms: p.rms,
            psi_iae: p.iae,
            psi_ise: p.ise,
            psi_itae: p.itae,
            psi_max_abs: p.max_abs,
            psi_rms_last_half: p.rms_last_half,
            psi_settling_time: p.settling_time,
            psi_control_energy: p.control_energy,
            psi_command_energy: p.command_energy,
            psi_switches: p.switches,
            psi_switches_per_s: p.switches_per_s,
            psi_saturated_fraction: p.saturated_fraction,
            psi_tv_per_s: p.tv_per_s,
            psi_tv_per_s_start: p.tv_per_s_start,
            psi_sign_changes_start: p.sign_changes_start,
            psi_u_ripple_rms: p.u_ripple_rms,
            psi_v_ripple_rms: p.v_ripple_rms,
            psi_v_tv_per_s: p.v_tv_per_s,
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
