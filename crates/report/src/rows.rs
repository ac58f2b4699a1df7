//! The flat metrics rows of `metrics.json` and `metrics.csv`, and the scenario facts the
//! claims need.

use helictl_sim::metrics::{AxisMetrics, Metrics};
use helictl_sim::run::Summary;
use serde::ser::{Serialize, SerializeStruct, Serializer};

/// One run's metrics, flattened: one row of `metrics.csv` and one object of `metrics.json`.
///
/// Axis fields are those of `AxisMetrics` with a `theta_` or `psi_` prefix; times are in s,
/// errors in rad, energies in V²·s.
#[derive(Debug, Clone)]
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
    /// The run's metrics: the columns `theta_NAME`, then `psi_NAME`, for every name of
    /// [`AxisMetrics::NAMES`], then those of the run as a whole (`settling_time` to `samples`).
    pub metrics: Metrics,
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
        MetricsRow {
            run,
            scenario: scenario.to_string(),
            case: case.map(str::to_string),
            controller: s.controller.clone(),
            kind: s.kind.clone(),
            complete: s.complete,
            termination: s.termination.to_string(),
            metrics: s.metrics.clone(),
            controller_violations: s.controller_violations,
            quantizer_switches_theta: s.quantizer_switches[0],
            quantizer_switches_psi: s.quantizer_switches[1],
            quantizer_switches_total: s.quantizer_switches[0] + s.quantizer_switches[1],
            fixed_time_bound: s.fixed_time_bound,
            wall_time: s.wall_time,
        }
    }
}

/// Flat, as one record of `metrics.csv` and one object of `metrics.json`: the run's
/// identification, every metric of both axes (`theta_NAME`, then `psi_NAME`, from the one
/// list of [`AxisMetrics`]), then the run-level fields.
impl Serialize for MetricsRow {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("MetricsRow", 2 * AxisMetrics::COUNT + 19)?;
        st.serialize_field("run", &self.run)?;
        st.serialize_field("scenario", &self.scenario)?;
        st.serialize_field("case", &self.case)?;
        st.serialize_field("controller", &self.controller)?;
        st.serialize_field("kind", &self.kind)?;
        st.serialize_field("complete", &self.complete)?;
        st.serialize_field("termination", &self.termination)?;
        for (names, axis) in AxisMetrics::UNDERSCORED
            .iter()
            .zip([&self.metrics.theta, &self.metrics.psi])
        {
            for (name, value) in names.iter().zip(axis.values()) {
                st.serialize_field(name, &value)?;
            }
        }
        let m = &self.metrics;
        st.serialize_field("settling_time", &m.settling_time)?;
        st.serialize_field("min_margin", &m.min_margin)?;
        st.serialize_field("violations", &m.violations)?;
        st.serialize_field("first_violation", &m.first_violation)?;
        st.serialize_field("duration", &m.duration)?;
        st.serialize_field("samples", &m.samples)?;
        st.serialize_field("controller_violations", &self.controller_violations)?;
        st.serialize_field("quantizer_switches_theta", &self.quantizer_switches_theta)?;
        st.serialize_field("quantizer_switches_psi", &self.quantizer_switches_psi)?;
        st.serialize_field("quantizer_switches_total", &self.quantizer_switches_total)?;
        st.serialize_field("fixed_time_bound", &self.fixed_time_bound)?;
        st.serialize_field("wall_time", &self.wall_time)?;
        st.end()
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

#[cfg(test)]
mod tests {
    use super::*;
    use helictl_sim::metrics::AxisMetrics;

    /// metrics.csv and metrics.json have a column for every axis metric of the one list, in
    /// its order, between the run's identification and the run-level fields; the CSV header
    /// is the JSON object's keys.
    #[test]
    fn rows_have_every_axis_metric() {
        let summary = helictl_testkit::trace::summary_of(Default::default());
        let mut row = MetricsRow::new("s/c".into(), "s", None, &summary);
        row.metrics.psi.rms = 0.25;
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(&row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let start = header.iter().position(|k| *k == "termination").unwrap() + 1;
        let axis: Vec<&str> = AxisMetrics::UNDERSCORED.iter().flatten().copied().collect();
        assert_eq!(header[start..start + axis.len()], axis[..]);
        assert_eq!(header[start + axis.len()], "settling_time");

        let json = serde_json::to_value(&row).unwrap();
        let mut keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut sorted = header.clone();
        keys.sort_unstable();
        sorted.sort_unstable();
        assert_eq!(keys, sorted, "metrics.json has the fields of metrics.csv");
        assert_eq!(json["psi_rms"], 0.25);
    }
}
