//! Runs a caller can stop (a Ctrl-C in Python), comparisons, a saved run read back, and the
//! SPEC §8 metrics of any trace. Plain Rust like [`engine`](crate::engine): the numbers
//! are the command line's.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use helictl_core::Real;
use helictl_scenario::{ControllerEntry, IntegratorKind, Scenario, ScenarioError};
use helictl_sim::run;
use helictl_tracefile::anytrace::{self, AnyTraceError, MetricsContext, Origin};
use helictl_tracefile::{csvio, parquetio};
use serde_json::Value;

use crate::engine::{BindError, SimOutput, Source, bad_input, trace_columns};

/// The time base, integrator and initial state of a run's scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSetup {
    /// `sim.sample_period` Ts (s).
    pub sample_period: Real,
    /// `sim.duration` (s).
    pub duration: Real,
    /// `sim.integrator`: `rk4` or `dopri5`.
    pub integrator: &'static str,
    /// `sim.substeps`: RK4 steps per sample period.
    pub substeps: u32,
    /// The initial state `[θ, ψ, θ̇, ψ̇]` (rad, rad/s) of `[initial]`.
    pub initial_state: [Real; 4],
}

impl RunSetup {
    /// The setup of a scenario.
    pub fn of(s: &Scenario) -> RunSetup {
        RunSetup {
            sample_period: s.sim.sample_period,
            duration: s.sim.duration,
            integrator: match s.sim.integrator {
                IntegratorKind::Rk4 => "rk4",
                IntegratorKind::Dopri5 => "dopri5",
            },
            substeps: s.sim.substeps,
            initial_state: s.initial.to_array(),
        }
    }
}

/// Runs the (resolved, one-controller) scenario as `helictl run` does, looking at `stop`
/// after every sample (`run::run_until`): once it is set the run is abandoned with
/// [`BindError::Interrupted`]. The output is `engine::simulate`'s bit for bit (the wall
/// time aside).
pub fn simulate_until(scenario: &Scenario, stop: &AtomicBool) -> Result<SimOutput, BindError> {
    let entry = scenario
        .controllers
        .first()
        .ok_or_else(|| bad_input("controller", "the scenario has no [[controller]]".into()))?;
    match run::run_until(scenario, entry, None, stop)? {
        Some(result) => crate::engine::sim_output(scenario, result),
        None => Err(BindError::Interrupted),
    }
}

/// One controller of a comparison: a controller of the scenario by name, or a user's.
#[derive(Debug, Clone)]
pub enum Pick {
    /// A `[[controller]]` of the scenario, by its name.
    Name(String),
    /// A controller the scenario cannot hold (a binding's object).
    Entry(Box<ControllerEntry>),
}

/// The scenario `helictl compare` runs, one case: every controller, or those named in
/// `controllers` (in that order), validated.
pub fn resolve_compare(
    source: &Source,
    controllers: Option<&[String]>,
    case: Option<&str>,
    set: &[(String, toml::Value)],
) -> Result<Scenario, ScenarioError> {
    let picks: Option<Vec<Pick>> =
        controllers.map(|names| names.iter().cloned().map(Pick::Name).collect());
    resolve_picks(source, picks.as_deref(), case, set)
}

/// [`resolve_compare`] with the controllers picked by name or given ([`Pick`]), in order;
/// two with one name are an error naming `controllers`.
pub fn resolve_picks(
    source: &Source,
    picks: Option<&[Pick]>,
    case: Option<&str>,
    set: &[(String, toml::Value)],
) -> Result<Scenario, ScenarioError> {
    let mut s = source.load(set)?;
    if let Some(c) = case {
        s = s.case(c)?;
    }
    if let Some(picks) = picks {
        let mut keep: Vec<ControllerEntry> = Vec::with_capacity(picks.len());
        for p in picks {
            match p {
                Pick::Name(n) => {
                    let mut one = s.clone();
                    one.select_controller(n)?;
                    keep.extend(one.controllers);
                }
                Pick::Entry(e) => keep.push((**e).clone()),
            }
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = keep.iter().find(|e| !seen.insert(e.name.as_str())) {
            return Err(ScenarioError::BadOverride {
                arg: "controllers".into(),
                reason: format!(
                    "two controllers are named `{}`; give each its own name",
                    dup.name
                ),
            });
        }
        s.controllers = keep;
    }
    s.validate()?;
    s.no_cases_left()?;
    Ok(s)
}

/// Controller `index` of a comparison's scenario alone: the scenario `helictl run
/// --controller NAME` would write.
pub fn one_controller(scenario: &Scenario, index: usize) -> Scenario {
    let mut one = scenario.clone();
    one.controllers = scenario
        .controllers
        .get(index)
        .cloned()
        .into_iter()
        .collect();
    one
}

/// Every controller of `scenario` run in turn ([`simulate_until`]), each with the scenario
/// `helictl run --controller NAME` would write.
pub fn compare(scenario: &Scenario, stop: &AtomicBool) -> Result<Vec<SimOutput>, BindError> {
    (0..scenario.controllers.len())
        .map(|i| simulate_until(&one_controller(scenario, i), stop))
        .collect()
}

fn read_error(path: &Path, e: impl std::fmt::Display) -> BindError {
    bad_input("dir", format!("{}: {e}", path.display()))
}

/// A run's output folder (`helictl run --out DIR`, `compare`'s per-controller folders, a
/// sweep's kept trace beside its scenario) read back: `trace.csv` or `trace.parquet`,
/// `summary.json` and `scenario.toml`.
pub fn load_run(dir: &Path) -> Result<SimOutput, BindError> {
    let trace_path = anytrace::trace_file(dir).map_err(|e| bad_input("dir", e.to_string()))?;
    let base = trace_path.parent().unwrap_or(Path::new("."));
    let bytes = std::fs::read(&trace_path).map_err(|e| read_error(&trace_path, e))?;
    let trace = if bytes.starts_with(b"PAR1") {
        parquetio::read_trace_bytes(bytes).map_err(|e| read_error(&trace_path, e))?
    } else {
        csvio::read_trace(bytes.as_slice()).map_err(|e| read_error(&trace_path, e))?
    };
    let summary_path = base.join("summary.json");
    let summary_json =
        std::fs::read_to_string(&summary_path).map_err(|e| read_error(&summary_path, e))?;
    let summary: Value =
        serde_json::from_str(&summary_json).map_err(|e| read_error(&summary_path, e))?;
    let scenario_path = base.join("scenario.toml");
    let scenario = Scenario::load(&scenario_path.display().to_string(), &[])?;
    let complete = summary["complete"].as_bool().unwrap_or(false);
    let message = match &summary["termination"] {
        Value::Object(o) if o.get("reason").and_then(Value::as_str) == Some("completed") => {
            "completed".to_string()
        }
        other => other.to_string(),
    };
    Ok(SimOutput {
        columns: trace_columns(&trace),
        n: trace.samples.len(),
        summary_json,
        scenario_toml: scenario.to_resolved_toml(),
        complete,
        message,
        setup: RunSetup::of(&scenario),
    })
}

impl From<AnyTraceError> for BindError {
    fn from(e: AnyTraceError) -> Self {
        let field = match &e {
            AnyTraceError::MissingColumn { column, .. }
            | AnyTraceError::BadNumber { column, .. }
            | AnyTraceError::Length { column, .. } => Some(column.clone()),
            AnyTraceError::Time { .. } => Some("t".into()),
            AnyTraceError::TooShort { .. } => Some("sample_period".into()),
            AnyTraceError::Read { .. } | AnyTraceError::Parquet { .. } => Some("trace".into()),
        };
        BindError::Scenario {
            field,
            message: e.to_string(),
        }
    }
}

/// Where the metrics' columns come from.
#[derive(Debug, Clone, Copy)]
pub enum TraceInput<'a> {
    /// Named columns in memory (a DataFrame's, a Python loop's arrays).
    Columns(&'a [(String, Vec<Real>)]),
    /// A trace file (CSV or Parquet) or a run's folder; its `scenario.toml` is used when
    /// no scenario is given.
    File(&'a Path),
}

/// The SPEC §8 metrics (`summary.json`'s `metrics`) of a trace, as JSON text. The scenario
/// gives the sample period, c(t), the settling band and `v_max`; `sample_period` overrides
/// its period (see [`anytrace`] for the columns and the fallbacks).
pub fn metrics_json(
    input: TraceInput<'_>,
    scenario: Option<&Scenario>,
    sample_period: Option<Real>,
) -> Result<String, BindError> {
    let beside;
    let scenario = match (scenario, input) {
        (Some(s), _) => Some(s),
        (None, TraceInput::File(p)) => {
            let trace = anytrace::trace_file(p)?;
            let toml = trace.with_file_name("scenario.toml");
            beside = toml
                .is_file()
                .then(|| Scenario::load(&toml.display().to_string(), &[]))
                .transpose()?;
            beside.as_ref()
        }
        (None, TraceInput::Columns(_)) => None,
    };
    let mut ctx = scenario.map_or_else(MetricsContext::default, MetricsContext::of_scenario);
    if let Some(ts) = sample_period {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(bad_input(
                "sample_period",
                format!("sample_period = {ts}: must be a positive number of seconds"),
            ));
        }
        ctx.sample_period = Some(ts);
    }
    let m = match input {
        TraceInput::Columns(cols) => {
            let get = |n: &str| cols.iter().find(|(k, _)| k == n).map(|(_, v)| v.as_slice());
            let origin = Origin {
                name: "<columns>".into(),
                lines: Vec::new(),
            };
            anytrace::metrics(get, &ctx, &origin)?
        }
        TraceInput::File(p) => anytrace::metrics_of_file(p, &ctx)?,
    };
    serde_json::to_string(&m).map_err(|e| BindError::Run {
        message: format!("metrics do not serialize: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{COLUMNS, column_names, override_value, resolve, simulate};

    fn quick() -> Vec<(String, toml::Value)> {
        vec![(
            "sim.duration".into(),
            override_value(toml::Value::String("0.7".into())),
        )]
    }

    #[test]
    fn a_stoppable_run_is_the_run_and_stops() {
        let s = resolve(&Source::from_text("paper-sim"), None, None, &quick()).unwrap();
        let a = simulate(&s).unwrap();
        let b = simulate_until(&s, &AtomicBool::new(false)).unwrap();
        assert_eq!(a.columns, b.columns);
        let strip = |j: &str| {
            let mut v: Value = serde_json::from_str(j).unwrap();
            for k in ["wall_time", "steps_per_second", "real_time_factor"] {
                v[k] = Value::Null;
            }
            v
        };
        assert_eq!(strip(&a.summary_json), strip(&b.summary_json));
        assert_eq!(b.setup.substeps, s.sim.substeps);
        assert_eq!(b.setup.sample_period, 0.001);
        let e = simulate_until(&s, &AtomicBool::new(true)).unwrap_err();
        assert_eq!(e, BindError::Interrupted);
    }

    #[test]
    fn a_comparison_runs_the_named_controllers_in_order() {
        let names = vec!["pd".to_string(), "proposed".to_string()];
        let src = Source::from_text("paper-sim");
        let s = resolve_compare(&src, Some(&names), None, &quick()).unwrap();
        let out = compare(&s, &AtomicBool::new(false)).unwrap();
        assert_eq!(out.len(), 2);
        let one = resolve(&src, Some("pd"), None, &quick()).unwrap();
        assert_eq!(out[0].columns, simulate(&one).unwrap().columns);
        assert_eq!(out[0].scenario_toml, one.to_resolved_toml());
        let bad = vec!["nope".to_string()];
        assert!(resolve_compare(&src, Some(&bad), None, &[]).is_err());
    }

    /// A user's controller that commands nothing.
    struct Zero;

    impl helictl_core::controller::Controller for Zero {
        fn step(
            &mut self,
            _t: Real,
            _y: &helictl_core::plant::State,
            _r: &helictl_core::reference::RefSample,
        ) -> helictl_core::Vec2 {
            helictl_core::Vec2::zeros()
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn a_comparison_mixes_names_and_entries() {
        let src = Source::from_text("paper-sim");
        let zero = || {
            Pick::Entry(Box::new(ControllerEntry::custom("zero", |_| {
                Ok(Box::new(Zero))
            })))
        };
        let picks = [Pick::Name("pd".into()), zero()];
        let s = resolve_picks(&src, Some(&picks), None, &quick()).unwrap();
        assert_eq!(s.controller_names(), ["pd", "zero"]);
        let out = compare(&s, &AtomicBool::new(false)).unwrap();
        let n = out[1].n;
        assert!(out[1].columns[10 * n..12 * n].iter().all(|u| *u == 0.0));
        assert_eq!(one_controller(&s, 1).controllers.len(), 1);
        let twice = [zero(), Pick::Name("pd".into()), zero()];
        let e = resolve_picks(&src, Some(&twice), None, &quick()).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("controllers"));
        assert!(e.to_string().contains("`zero`"), "{e}");
    }

    #[test]
    fn metrics_of_columns_are_the_summarys() {
        let s = resolve(&Source::from_text("paper-exp"), None, None, &quick()).unwrap();
        let out = simulate(&s).unwrap();
        let n = out.n;
        let cols: Vec<(String, Vec<Real>)> = column_names()
            .iter()
            .enumerate()
            .map(|(j, name)| (name.to_string(), out.columns[j * n..(j + 1) * n].to_vec()))
            .collect();
        assert_eq!(cols.len(), COLUMNS);
        let got: Value = serde_json::from_str(
            &metrics_json(TraceInput::Columns(&cols), Some(&s), None).unwrap(),
        )
        .unwrap();
        let summary: Value = serde_json::from_str(&out.summary_json).unwrap();
        assert_eq!(got, summary["metrics"]);
        let no_u1: Vec<(String, Vec<Real>)> =
            cols.iter().filter(|(k, _)| k != "u1").cloned().collect();
        let e = metrics_json(TraceInput::Columns(&no_u1), Some(&s), None).unwrap_err();
        assert!(
            matches!(&e, BindError::Scenario { field: Some(f), .. } if f == "u1"),
            "{e:?}"
        );
        let e = metrics_json(TraceInput::Columns(&cols), None, Some(-1.0)).unwrap_err();
        assert!(e.to_string().contains("sample_period = -1"), "{e}");
    }
}
