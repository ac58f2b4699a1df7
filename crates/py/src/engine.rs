//! The binding logic without Python: scenario resolution, one run laid out as columns, the
//! plant, the controller and sweeps. Each function calls the code the command line calls, so
//! the numbers are the command line's.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use helictl_control::path::{ControlPath, Unchanged};
use helictl_control::trace::{DIAGNOSTIC_HEADER, TRACE_HEADER, Trace};
use helictl_control::uncertainty::{Disturbance, TruePlant};
use helictl_core::Real;
use helictl_core::Vec2;
use helictl_core::plant::{PlantParams, PlantScale, State};
use helictl_core::reference::RefSample;
use helictl_plugin::boundary::panic_message;
use helictl_scenario::{
    ControllerEntry, PRESETS, PlantConfig, Scenario, ScenarioError, parse_value, read_source,
    set_path,
};
use helictl_sim::run;
use helictl_study::sweep::{
    self, METRIC_COLUMNS, RunList, RunRecord, Selection, Sweep, SweepError,
};
use toml::{Table, Value};

/// The trace columns of [`SimOutput::columns`], in order: `trace.csv`'s header
/// (`t,theta,…,qu2`) then its diagnostic columns (`theta_hat_norm,delta_hat`).
pub fn column_names() -> Vec<&'static str> {
    TRACE_HEADER
        .iter()
        .chain(&DIAGNOSTIC_HEADER)
        .copied()
        .collect()
}

/// Number of trace columns (16).
pub const COLUMNS: usize = TRACE_HEADER.len() + DIAGNOSTIC_HEADER.len();

/// An error for the caller: bad input (a scenario or sweep that does not load or validate,
/// with the field it names) or a run that could not be completed.
#[derive(Debug, Clone, PartialEq)]
pub enum BindError {
    /// Bad input; `message` is the command line's message.
    Scenario {
        /// The dotted path of the field at fault (`quantizer.epsilon`), when there is one.
        field: Option<String>,
        /// The message, exactly as `helictl` prints it after `error: `.
        message: String,
    },
    /// A run or a step that could not be completed (a non-finite value, a failed worker).
    Run {
        /// What happened.
        message: String,
    },
    /// The caller asked the run to stop (a Ctrl-C in Python) before it ended.
    Interrupted,
}

impl std::fmt::Display for BindError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BindError::Scenario { message, .. } | BindError::Run { message } => {
                f.write_str(message)
            }
            BindError::Interrupted => f.write_str("interrupted"),
        }
    }
}

impl std::error::Error for BindError {}

impl From<ScenarioError> for BindError {
    fn from(e: ScenarioError) -> Self {
        BindError::Scenario {
            field: e.field(),
            message: e.to_string(),
        }
    }
}

impl From<SweepError> for BindError {
    fn from(e: SweepError) -> Self {
        let field = match &e {
            SweepError::Invalid { field, .. } => Some(field.clone()),
            SweepError::Scenario { error, .. } => error.field(),
            SweepError::RunId { .. } => Some("run_id".into()),
            SweepError::Io { .. } | SweepError::Format { .. } | SweepError::Output { .. } => None,
        };
        match e {
            SweepError::Output { .. } => BindError::Run {
                message: e.to_string(),
            },
            _ => BindError::Scenario {
                field,
                message: e.to_string(),
            },
        }
    }
}

/// A bad-input error about `field`.
pub fn bad_input(field: &str, message: String) -> BindError {
    BindError::Scenario {
        field: Some(field.to_string()),
        message,
    }
}

/// Where a scenario comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A preset name, a file path or TOML text (told apart by [`Source::from_text`]).
    Text(String),
    /// A scenario table (a Python dict).
    Table(Table),
}

impl Source {
    /// A string argument: an existing file or a preset name as the command line reads it,
    /// otherwise TOML text when it looks like TOML (has a newline, `=` or `[`), otherwise
    /// a name that is neither (the command line's "no scenario file or preset" error).
    pub fn from_text(s: &str) -> Source {
        Source::Text(s.to_string())
    }

    /// The scenario with `set` applied (`key.path`, value) in order, as `--set` does.
    pub fn load(&self, set: &[(String, Value)]) -> Result<Scenario, ScenarioError> {
        let (mut table, name) = match self {
            Source::Table(t) => (t.clone(), "<dict>".to_string()),
            Source::Text(s) => {
                let looks_like_toml = s.contains('\n') || s.contains('=') || s.contains('[');
                let named = Path::new(s).is_file() || PRESETS.iter().any(|(n, _)| n == s);
                // The one rule of `Scenario::load_spec`: a file or preset is read, other
                // TOML-looking text is the scenario itself.
                let (text, name) = if named || !looks_like_toml {
                    read_source(s)?
                } else {
                    (s.clone(), "<text>".to_string())
                };
                let table = text.parse::<Table>().map_err(|e| ScenarioError::Syntax {
                    source_name: name.clone(),
                    message: e.to_string().trim_end().to_string(),
                })?;
                (table, name)
            }
        };
        let _ = name;
        for (k, v) in set {
            set_path(&mut table, k.trim(), v.clone())?;
        }
        Scenario::from_table(table)
    }
}

/// A `set` value given as text is read as `--set` reads it (`"none"`, `"5"`,
/// `"[0.1, 0.2]"`); any other value is taken as it is.
pub fn override_value(v: Value) -> Value {
    match v {
        Value::String(s) => parse_value(s.trim()),
        other => other,
    }
}

/// The single-case, single-controller scenario `helictl run SCENARIO [--case C]
/// [--controller K] --set …` runs, validated as the command line validates it (every
/// controller that is kept, then the first is run).
pub fn resolve(
    source: &Source,
    controller: Option<&str>,
    case: Option<&str>,
    set: &[(String, Value)],
) -> Result<Scenario, ScenarioError> {
    source.load(set)?.resolve_single(case, controller)
}

/// [`resolve`] with `entry` (a user's controller) in place of the scenario's controllers:
/// the scenario `simulate(scenario, controller=obj)` runs.
pub fn resolve_with(
    source: &Source,
    entry: ControllerEntry,
    case: Option<&str>,
    set: &[(String, Value)],
) -> Result<Scenario, ScenarioError> {
    let mut s = source.load(set)?;
    if let Some(c) = case {
        s = s.case(c)?;
    }
    s.controllers = vec![entry];
    s.resolve_single(None, None)
}

/// One run, laid out for NumPy.
#[derive(Debug, Clone)]
pub struct SimOutput {
    /// The [`column_names`] columns one after the other (`COLUMNS × n`, row-major): column
    /// `j` is `columns[j·n .. (j+1)·n]`.
    pub columns: Vec<Real>,
    /// Samples.
    pub n: usize,
    /// `summary.json` as the command line writes it (SPEC §8).
    pub summary_json: String,
    /// The resolved scenario (`scenario.toml`).
    pub scenario_toml: String,
    /// Whether every sample was computed.
    pub complete: bool,
    /// Why the run ended (`completed`, or the non-finite variable and time).
    pub message: String,
    /// The scenario's time base, integrator and initial state.
    pub setup: crate::runs::RunSetup,
}

/// The columns of a trace, `COLUMNS × n` row-major, in [`column_names`] order.
pub fn trace_columns(trace: &Trace) -> Vec<Real> {
    let n = trace.samples.len();
    let mut out = vec![0.0; COLUMNS * n];
    for (k, s) in trace.samples.iter().enumerate() {
        let row = s.columns();
        for (j, v) in row.into_iter().enumerate() {
            out[j * n + k] = v;
        }
    }
    out
}

/// Runs the (resolved) scenario's controller, as `helictl run` does.
pub fn simulate(scenario: &Scenario) -> Result<SimOutput, BindError> {
    let entry = scenario
        .controllers
        .first()
        .ok_or_else(|| bad_input("controller", "the scenario has no [[controller]]".into()))?;
    let result = run::run(scenario, entry, None)?;
    sim_output(scenario, result)
}

/// What [`simulate`] returns of a finished run of `scenario`.
pub fn sim_output(scenario: &Scenario, result: run::RunResult) -> Result<SimOutput, BindError> {
    let summary_json = serde_json::to_string(&result.summary).map_err(|e| BindError::Run {
        message: format!("summary does not serialize: {e}"),
    })?;
    Ok(SimOutput {
        columns: trace_columns(&result.trace),
        n: result.trace.samples.len(),
        summary_json,
        scenario_toml: scenario.to_resolved_toml(),
        complete: result.summary.complete,
        message: result.summary.termination.to_string(),
        setup: crate::runs::RunSetup::of(scenario),
    })
}

/// `helictl paper --out OUT [--set S]… [--force]` in this process: the runs, figures, tables
/// and HTML report of the command line, bit for bit; abandoned once `stop` is set
/// ([`BindError::Interrupted`]). Bad input (a `--set` that does not fit every scenario, a
/// folder holding another output) is [`BindError::Scenario`] with the command line's message.
pub fn paper(
    out: &Path,
    sets: &[String],
    force: bool,
    quiet: bool,
    stop: &AtomicBool,
) -> Result<(), BindError> {
    use helictl_commands::errors::CliError;
    let args =
        helictl_commands::paper_cmd::PaperArgs::report(out.to_path_buf(), sets.to_vec(), force);
    helictl_commands::paper_cmd::paper_until(&args, quiet, stop).map_err(|e| match e {
        _ if stop.load(Ordering::Relaxed) => BindError::Interrupted,
        CliError::Input(e) => BindError::Scenario {
            field: None,
            message: format!("{e:#}"),
        },
        CliError::Failed(e) | CliError::Stopped(e) => BindError::Run {
            message: format!("{e:#}"),
        },
    })
}

/// A plant whose derivative the caller integrates: the true plant of a scenario (nominal
/// parameters × `[true_plant]` scale, plus its disturbance) or a bare parameter set.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The plant of `helictl-sim`.
    pub plant: TruePlant,
}

impl Plant {
    /// Plant preset `paper` or `quanser` (SPEC §1), no uncertainty.
    pub fn preset(name: &str) -> Result<Plant, BindError> {
        let mut t = Table::new();
        t.insert("preset".into(), Value::String(name.to_string()));
        Plant::params(t)
    }

    /// A `[plant]` table: `preset` (default `paper`) and any of `J_f, J_d, l, m, D_f, D_d,
    /// K_pp, K_py, K_yp, K_yy, g`, as in a scenario file. Errors name `plant.<key>`.
    pub fn params(table: Table) -> Result<Plant, BindError> {
        let mut wrapped = Table::new();
        wrapped.insert("plant".into(), Value::Table(table));
        let s = Scenario::from_table(wrapped)?;
        s.plant
            .params()
            .validate()
            .map_err(|e| ScenarioError::from_param("plant", e))?;
        Ok(Plant::from_params(&s.plant))
    }

    fn from_params(config: &PlantConfig) -> Plant {
        Plant {
            plant: TruePlant::new(&config.params(), &PlantScale::default(), &Disturbance::None),
        }
    }

    /// The true plant of a scenario (what `simulate` integrates).
    pub fn of_scenario(scenario: &Scenario) -> Plant {
        Plant {
            plant: scenario.true_plant(),
        }
    }

    /// The parameters in use.
    pub fn parameters(&self) -> PlantParams {
        self.plant.params
    }

    /// `ẋ = f(t, x, v)`: `[θ̇, ψ̇, θ̈, ψ̈]` for state `x = [θ, ψ, θ̇, ψ̇]` and applied voltages
    /// `v = [V_f, V_d]` at time `t` (the disturbance, if any, depends on `t`).
    pub fn derivative(&self, t: Real, x: &[Real; 4], v: &[Real; 2]) -> [Real; 4] {
        self.plant.derivative(t, x, &Vec2::new(v[0], v[1]))
    }
}

/// One scenario's controller behind the control path every driver uses
/// ([`ControlPath`]): reference, controller and actuator chain.
#[derive(Debug)]
pub struct Controller {
    /// The control path.
    pub path: ControlPath,
    /// The scenario it was made from (resolved, one controller).
    pub scenario: Scenario,
}

/// What one controller step returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// `u_cmd` (V), before the actuator chain.
    pub u_cmd: [Real; 2],
    /// `v_app = clamp(Q(clamp(u_cmd)))` (V), the voltages to apply.
    pub v_app: [Real; 2],
    /// The reference sample used.
    pub reference: RefSample,
}

impl Controller {
    /// The controller of a resolved scenario ([`resolve`]).
    pub fn new(scenario: Scenario) -> Result<Controller, BindError> {
        let entry = scenario
            .controllers
            .first()
            .ok_or_else(|| bad_input("controller", "the scenario has no [[controller]]".into()))?;
        let path = scenario.control_path(entry)?;
        Ok(Controller { path, scenario })
    }

    /// The scenario's sensor model applied to the true state `x` (the identity for
    /// `sensor.kind = "ideal"`): what `simulate` hands the controller.
    pub fn measure(&mut self, x: &[Real; 4]) -> [Real; 4] {
        self.path.measure_true(x).to_array()
    }

    /// One sample at `t` with measurement `y = [θ, ψ, θ̇, ψ̇]`: the reference (the
    /// scenario's at `t`, or `reference`), `u_cmd` and the applied voltages. The adaptive
    /// states advance by one sample period.
    pub fn step(
        &mut self,
        t: Real,
        y: &[Real; 4],
        reference: Option<&RefSample>,
    ) -> Result<StepOutput, BindError> {
        if !t.is_finite() {
            return Err(bad_input("t", format!("t = {t} is not finite")));
        }
        let state = State::from_array(*y);
        let step = self
            .path
            .step(t, &state, reference, &mut Unchanged)
            .map_err(|e| BindError::Run {
                message: e.to_string(),
            })?;
        Ok(StepOutput {
            u_cmd: step.u_cmd(),
            v_app: step.v_app(),
            reference: *step.reference(),
        })
    }

    /// Every internal state back to its start.
    pub fn reset(&mut self) {
        self.path.reset();
    }

    /// The sample period Ts (s) the adaptive laws advance by per step.
    pub fn sample_period(&self) -> Real {
        self.scenario.sim.sample_period
    }
}

/// A reference sample from `q_d` and its first three derivatives (missing ones are 0).
pub fn ref_sample(qd: [Real; 2], d1: [Real; 2], d2: [Real; 2], d3: [Real; 2]) -> RefSample {
    let v = |a: [Real; 2]| Vec2::new(a[0], a[1]);
    RefSample {
        qd: v(qd),
        qd_dot: v(d1),
        qd_ddot: v(d2),
        qd_dddot: v(d3),
    }
}

/// One column of a sweep table.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Integers (run id, shard).
    Int(Vec<i64>),
    /// Numbers; an empty cell (no settling time, a run that failed) is NaN.
    Float(Vec<Real>),
    /// Text (controller, status, message, string-valued swept keys).
    Text(Vec<String>),
}

/// The rows of a sweep as columns, in `sweep.csv`'s column order.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepTable {
    /// Column names (`run_id, shard, controller`, swept keys, metrics, `status, message`).
    pub names: Vec<String>,
    /// The columns, one per name.
    pub columns: Vec<Column>,
    /// The metric columns that are counts (switches, sign changes, violations): every
    /// non-empty cell an integer. Their empty cells (a failed run) are NaN in `columns`.
    pub counts: Vec<String>,
}

/// A sweep given as a file path or a table (a Python dict; a relative scenario path is
/// looked up in the working directory).
pub fn load_sweep(path: Option<&str>, table: Option<Table>) -> Result<Sweep, BindError> {
    let sw = match (path, table) {
        (Some(p), _) => Sweep::load(Path::new(p))?,
        (None, Some(t)) => {
            let text = toml::to_string(&t)
                .map_err(|e| bad_input("sweep", format!("the sweep does not serialize: {e}")))?;
            Sweep::from_toml(&text, "<dict>", Path::new("."))?
        }
        (None, None) => return Err(bad_input("sweep", "no sweep given".into())),
    };
    sw.check()?;
    Ok(sw)
}

/// The runs of shard `(index, count)` of `sw` (all of them when `None`) and the shard index.
fn shard_selection(sw: &Sweep, shard: Option<(u64, u64)>) -> Result<(Selection, u64), BindError> {
    let total = sw.total_runs();
    match shard {
        None => Ok((Selection::all(total), 0)),
        Some((i, n)) => {
            if n == 0 || i >= n {
                return Err(bad_input(
                    "shard",
                    format!("shard ({i}, {n}): need 0 <= index < count"),
                ));
            }
            Ok((Selection::shard(total, i, n), i))
        }
    }
}

/// Runs a sweep (all of it, or shard `index` of `count`) on `jobs` threads (all cores when
/// `None` or 0), as `helictl sweep` does, and returns its rows in run-id order.
///
/// No run starts once `stop` is set and the runs in flight are abandoned within a sample;
/// the result is then [`BindError::Interrupted`]; `done` counts the runs finished, for a progress bar.
pub fn run_sweep(
    sw: &Sweep,
    jobs: Option<usize>,
    shard: Option<(u64, u64)>,
    stop: &AtomicBool,
    done: &AtomicU64,
) -> Result<SweepTable, BindError> {
    let (selection, shard_index) = shard_selection(sw, shard)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| BindError::Run {
            message: format!("cannot start the worker threads: {e}"),
        })?;
    let mut records: Vec<RunRecord> = Vec::with_capacity(selection.len as usize);
    let count = |_: &RunRecord| {
        done.fetch_add(1, Ordering::Relaxed);
    };
    let list = RunList::Selection(selection);
    let stop = sweep::Stop::abandoning(stop);
    let finished = sweep::execute_list(sw, &list, &pool, None, Some(&count), stop, |rec| {
        records.push(rec);
        Ok(())
    })?;
    if finished < list.len() {
        return Err(BindError::Interrupted);
    }
    Ok(sweep_table(sw, &records, shard_index))
}

/// [`run_sweep`] one run at a time, in run-id order, on the calling thread: `run(id)` runs
/// run `id` (`Sweep::run_until`, wherever the caller wants it to run) and returns its
/// record, or `None` when the sweep was stopped (the result is then
/// [`BindError::Interrupted`]). The rows are [`run_sweep`]'s: each run is a pure function of
/// the sweep and its id.
pub fn run_sweep_each<E: From<BindError>>(
    sw: &Sweep,
    shard: Option<(u64, u64)>,
    mut run: impl FnMut(u64) -> Result<Option<RunRecord>, E>,
) -> Result<SweepTable, E> {
    let (selection, shard_index) = shard_selection(sw, shard)?;
    let mut records: Vec<RunRecord> = Vec::with_capacity(selection.len as usize);
    for id in selection.iter() {
        match run(id)? {
            Some(rec) => records.push(rec),
            None => return Err(BindError::Interrupted.into()),
        }
    }
    Ok(sweep_table(sw, &records, shard_index))
}

/// The rows of `records` (in run-id order) as `sweep.csv`'s columns.
fn sweep_table(sw: &Sweep, records: &[RunRecord], shard_index: u64) -> SweepTable {
    let names = sw.columns();
    let cells: Vec<Vec<String>> = records.iter().map(|r| sw.cells(r, shard_index)).collect();
    let metric_set: std::collections::HashSet<&str> = METRIC_COLUMNS.into_iter().collect();
    let columns = names
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let col = cells.iter().map(|row| row[j].as_str());
            match name.as_str() {
                "run_id" | "shard" => Column::Int(col.map(|c| c.parse().unwrap_or(-1)).collect()),
                "controller" | "status" | "message" => {
                    Column::Text(col.map(str::to_string).collect())
                }
                _ => {
                    let nums: Option<Vec<Real>> = col
                        .clone()
                        .map(|c| {
                            if c.is_empty() {
                                Some(Real::NAN)
                            } else {
                                c.parse::<Real>().ok()
                            }
                        })
                        .collect();
                    match nums {
                        Some(v) => Column::Float(v),
                        None if metric_set.contains(name.as_str()) => {
                            Column::Float(col.map(|c| c.parse().unwrap_or(Real::NAN)).collect())
                        }
                        None => Column::Text(col.map(str::to_string).collect()),
                    }
                }
            }
        })
        .collect();
    let counts = names
        .iter()
        .enumerate()
        .filter(|(j, name)| {
            metric_set.contains(name.as_str())
                && cells.iter().any(|row| !row[*j].is_empty())
                && cells
                    .iter()
                    .all(|row| row[*j].is_empty() || row[*j].parse::<i64>().is_ok())
        })
        .map(|(_, name)| name.clone())
        .collect();
    SweepTable {
        names,
        columns,
        counts,
    }
}

/// Runs `f`, turning a panic into a [`BindError::Run`] so that none crosses into Python.
pub fn no_panic<T>(f: impl FnOnce() -> Result<T, BindError>) -> Result<T, BindError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => Err(BindError::Run {
            message: panic_message(p.as_ref()),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quick() -> Vec<(String, Value)> {
        vec![(
            "sim.duration".into(),
            override_value(Value::String("0.5".into())),
        )]
    }

    #[test]
    fn a_run_is_the_command_lines_run() {
        let s = resolve(&Source::from_text("paper-sim"), Some("pd"), None, &quick()).unwrap();
        let out = simulate(&s).unwrap();
        let direct = run::run(&s, &s.controllers[0], None).unwrap();
        assert_eq!(out.n, 500);
        assert_eq!(out.columns, trace_columns(&direct.trace));
        assert!(out.complete);
        assert!(out.scenario_toml.contains("kind = \"pd\""));
        // Column j, sample k.
        let n = out.n;
        assert_eq!(out.columns[n + 3], direct.trace.samples[3].x[0]);
        assert_eq!(out.columns[13 * n + 7], direct.trace.samples[7].v_app[1]);
    }

    #[test]
    fn toml_text_and_tables_load_like_files() {
        let text = PRESETS[0].1;
        let a = resolve(&Source::from_text(text), None, None, &quick()).unwrap();
        let b = resolve(&Source::from_text("paper-sim"), None, None, &quick()).unwrap();
        assert_eq!(a.to_resolved_toml(), b.to_resolved_toml());
        let table: Table = text.parse().unwrap();
        let c = resolve(&Source::Table(table), None, None, &quick()).unwrap();
        assert_eq!(c.to_resolved_toml(), b.to_resolved_toml());
    }

    #[test]
    fn errors_name_the_field() {
        let set = vec![("quantizer.epsilon".to_string(), Value::Float(1.5))];
        let e = resolve(&Source::from_text("paper-sim"), None, None, &set).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("quantizer.epsilon"));
        let e = resolve(&Source::from_text("no-such-preset"), None, None, &[]).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("scenario"));
        let e = resolve(&Source::from_text("[sim]\ndration = 1\n"), None, None, &[]).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("sim.dration"));
        let e = resolve(&Source::from_text("paper-ic"), None, None, &[]).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("case"));
        let e = resolve(&Source::from_text("paper-sim"), Some("nope"), None, &[]).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("controller"));
    }

    #[test]
    fn controller_and_plant_reproduce_the_loop_for_a_few_samples() {
        let s = resolve(&Source::from_text("paper-sim"), None, None, &quick()).unwrap();
        let out = simulate(&s).unwrap();
        let mut c = Controller::new(s.clone()).unwrap();
        let n = out.n;
        for k in 0..5 {
            let x = [1, 2, 3, 4].map(|j| out.columns[j * n + k]);
            let y = c.measure(&x);
            let step = c.step(k as Real * 0.001, &y, None).unwrap();
            assert_eq!(
                step.u_cmd,
                [out.columns[10 * n + k], out.columns[11 * n + k]]
            );
            assert_eq!(
                step.v_app,
                [out.columns[12 * n + k], out.columns[13 * n + k]]
            );
        }
        c.reset();
        let x0 = [1, 2, 3, 4].map(|j| out.columns[j * n]);
        let again = c.step(0.0, &x0, None).unwrap();
        assert_eq!(again.u_cmd, [out.columns[10 * n], out.columns[11 * n]]);
        let p = Plant::of_scenario(&s);
        let d = p.derivative(0.0, &x0, &again.v_app);
        assert_eq!(d[0], x0[2]);
        let bad = Plant::params(
            [("m".to_string(), Value::Float(-1.0))]
                .into_iter()
                .collect(),
        );
        match bad.unwrap_err() {
            BindError::Scenario { field, .. } => assert_eq!(field.as_deref(), Some("plant.m")),
            other => panic!("{other:?}"),
        }
        assert!(Plant::preset("quanser").is_ok());
        assert!(Plant::preset("nope").is_err());
    }

    /// With an `[excitation]` section the binding's step adds the dither as `simulate`
    /// does: the applied voltages of a whole short record agree sample by sample.
    #[test]
    fn controller_steps_apply_the_excitation_dither_as_simulate() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/identify-excitation.toml"
        );
        let s = resolve(&Source::from_text(path), None, None, &quick()).unwrap();
        let out = simulate(&s).unwrap();
        let mut c = Controller::new(s.clone()).unwrap();
        let n = out.n;
        assert!(n > 100);
        for k in 0..n {
            let x = [1, 2, 3, 4].map(|j| out.columns[j * n + k]);
            let y = c.measure(&x);
            let step = c.step(out.columns[k], &y, None).unwrap();
            let cmd = [out.columns[10 * n + k], out.columns[11 * n + k]];
            let applied = [out.columns[12 * n + k], out.columns[13 * n + k]];
            assert_eq!(step.u_cmd, cmd, "sample {k}");
            assert_eq!(step.v_app, applied, "sample {k}");
        }
    }

    #[test]
    fn sweep_rows_come_back_in_order() {
        let text = "scenario = \"paper-sim\"\nset = [\"sim.duration=0.2\"]\n\
                    controllers = [\"pd\", \"proposed\"]\n[monte_carlo]\ndraws = 3\n\
                    [[random]]\nkey = \"initial.q1\"\ndist = \"uniform\"\nlow = -0.005\nhigh = 0.005\n";
        let sw = load_sweep(None, Some(text.parse().unwrap())).unwrap();
        let (go, done) = (AtomicBool::new(false), AtomicU64::new(0));
        let t = run_sweep(&sw, Some(2), None, &go, &done).unwrap();
        assert_eq!(done.load(Ordering::Relaxed), 6);
        assert_eq!(t.names[0], "run_id");
        assert_eq!(t.columns[0], Column::Int((0..6).collect()));
        assert!(
            t.counts.iter().any(|c| c == "theta.switches"),
            "{:?}",
            t.counts
        );
        assert!(!t.counts.iter().any(|c| c == "theta.rms"));
        let half = run_sweep(&sw, Some(1), Some((1, 2)), &go, &done).unwrap();
        assert_eq!(half.columns[0], Column::Int(vec![1, 3, 5]));
        let e = run_sweep(&sw, None, Some((2, 2)), &go, &done).unwrap_err();
        assert!(matches!(e, BindError::Scenario { .. }));
        let stopped = AtomicBool::new(true);
        let e = run_sweep(&sw, Some(1), None, &stopped, &done).unwrap_err();
        assert_eq!(e, BindError::Interrupted);
    }

    /// The PD of Eq. 62 with paper-sim's gains, written as a user's controller.
    struct UserPd;

    impl helictl_core::controller::Controller for UserPd {
        fn step(&mut self, _t: Real, y: &State, r: &RefSample) -> Vec2 {
            let z1 = y.q1 - r.qd;
            let z1_dot = y.q2 - r.qd_dot;
            Vec2::new(
                -36.0 * z1[0] - 40.0 * z1_dot[0],
                -36.0 * z1[1] - 40.0 * z1_dot[1],
            )
        }
        fn reset(&mut self) {}
    }

    fn user_pd() -> ControllerEntry {
        ControllerEntry::custom("mine", |_| Ok(Box::new(UserPd)))
    }

    #[test]
    fn a_users_controller_runs_as_the_built_in_does() {
        let src = Source::from_text("paper-sim");
        let s = resolve_with(&src, user_pd(), None, &quick()).unwrap();
        assert_eq!(s.controllers.len(), 1);
        let mine = simulate(&s).unwrap();
        let pd = simulate(&resolve(&src, Some("pd"), None, &quick()).unwrap()).unwrap();
        let diag = TRACE_HEADER.len() * pd.n;
        assert_eq!(mine.columns[..diag], pd.columns[..diag]);
        assert!(mine.columns[diag..].iter().all(|v| v.is_nan()));
        assert!(resolve_with(&Source::from_text("paper-ic"), user_pd(), None, &[]).is_err());
    }

    #[test]
    fn a_sweep_one_run_at_a_time_has_the_parallel_sweeps_rows() {
        let text = "scenario = \"paper-sim\"\nset = [\"sim.duration=0.2\"]\n\
                    controllers = [\"pd\"]\n[monte_carlo]\ndraws = 2\n\
                    [[random]]\nkey = \"initial.q1\"\ndist = \"uniform\"\nlow = -0.005\nhigh = 0.005\n";
        let sw = load_sweep(None, Some(text.parse().unwrap()))
            .unwrap()
            .with_controller(user_pd())
            .unwrap();
        let (go, done) = (AtomicBool::new(false), AtomicU64::new(0));
        let parallel = run_sweep(&sw, Some(2), None, &go, &done).unwrap();
        let one = |id| sw.run(id, false).map(|(rec, _)| Some(rec));
        let each = run_sweep_each::<BindError>(&sw, None, |id| Ok(one(id)?)).unwrap();
        // (NaN cells, no settling time, are equal in their printed form)
        assert_eq!(format!("{each:?}"), format!("{parallel:?}"));
        // the user's PD and the built-in PD: the same metrics, row for row
        let rms = each.names.iter().position(|n| n == "theta.rms").unwrap();
        let Column::Float(v) = &each.columns[rms] else {
            panic!("{:?}", each.columns[rms])
        };
        assert_eq!(v.len(), 4);
        assert_eq!((v[0], v[2]), (v[1], v[3]));
        let stopped = run_sweep_each::<BindError>(&sw, Some((1, 2)), |_| Ok(None));
        assert_eq!(stopped.unwrap_err(), BindError::Interrupted);
    }

    #[test]
    fn panics_become_errors() {
        let r: Result<(), BindError> = no_panic(|| panic!("boom"));
        assert!(matches!(r, Err(BindError::Run { message }) if message.contains("boom")));
    }
}
