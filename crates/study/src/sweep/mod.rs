//! Parameter sweeps: a grid of values and/or Monte Carlo draws over any scenario key, every
//! run one controller of one scenario, executed in parallel and streamed in run-id order.
//!
//! # Sweep files
//!
//! A sweep is one TOML file. Unknown keys are errors (the message names the key, its line
//! and the valid keys). Every key path is a `--set` path of the scenario format (SPEC §9):
//! `initial.q1`, `true_plant.scale.m`, `controller.proposed.k21`, `quantizer.epsilon`, …
//!
//! ```toml
//! description = "what the sweep shows"        # optional
//! scenario = "paper-sim"       # preset name, or a scenario file relative to this file
//! # case = "q0=0.30"           # required when the scenario has [[case]] tables
//! set = ["sim.duration=10", "constraint.k=0.5"]  # base overrides, as `--set` (optional)
//! controllers = ["proposed", "finite-time"]     # default: every controller of the scenario
//! seed = 42                    # master seed of the random draws (default 0)
//! settle_band = 0.005          # metrics.settle_band of every run (optional)
//!
//! [[grid]]                     # any number; the runs cover their cartesian product
//! key = "controller.proposed.k21"
//! values = [4, 8, 12]          # any TOML values: numbers, vectors, strings, tables
//!
//! [monte_carlo]
//! draws = 200                  # draws per grid point (default 1 without this table)
//!
//! [[random]]                   # any number; drawn afresh for every draw
//! key = "initial.q1"
//! dist = "uniform"             # low + (high − low)·U[0, 1)
//! low = [-0.3, -0.3]           # scalar or vector (a scalar broadcasts)
//! high = [0.3, 0.3]
//!
//! [[random]]
//! key = "true_plant.disturbance.amplitude"
//! dist = "normal"              # mean + std·N(0, 1)
//! mean = [0.05, 0.05]
//! std = 0.01
//!
//! [[random]]
//! key = "true_plant.scale.m"
//! dist = "scale"               # base·(1 + rel·U[−1, 1)), base = the scenario's value
//! rel = 0.3
//! ```
//!
//! A value is a vector when `low`/`high` (`mean`/`std`, `rel`) is, or when the base
//! scenario's value at the key is an array (scalar parameters then apply to every component,
//! each drawn independently); it is written as an array override (`initial.q1=[a, b]`), a
//! scalar otherwise.
//!
//! # Runs
//!
//! With `P` grid points (the product of the grids' lengths, 1 without grids), `D` draws and
//! `C` controllers there are `N = P·D·C` runs, numbered
//!
//! ```text
//! run_id = (point·D + draw)·C + controller
//! ```
//!
//! so the controller varies fastest, then the draw, then the grid point; grid points are in
//! odometer order (the last `[[grid]]` varies fastest), controllers in the order of
//! `controllers`. The overrides of a run are applied in this order: the base `set`, then
//! `settle_band`, then the grid values, then the random values (file order); a `case` is
//! applied last, as `helictl run --case` does, so no swept key may be one the case sets.
//!
//! # Random numbers
//!
//! The random values of draw `m = (run_id / C) mod D` come from ChaCha8 keyed by the master
//! seed and `m` alone ([`draw_rng`]), taken in file order, components in order. A run is
//! therefore reproducible from the sweep file and its run id, whatever the shard, the thread
//! count or the order in which runs finish; and every controller and grid point sees the same
//! draws (common random numbers), so their distributions compare pair by pair.
//!
//! # Failures
//!
//! [`Sweep::check`] runs before anything else: a sweep file whose base scenario does not load
//! or validate, or whose run 0 (or any single grid value) does not parse, is bad input. A
//! run whose values fail validation (e.g. an infeasible start for the constrained controller,
//! [`ScenarioError::InfeasibleStart`]) is a row with status `error` and its message; a run
//! that stops early (a non-finite state) has status `incomplete`. Either way the sweep goes
//! on.

mod axes;
mod execute;
mod file;

/// Every environment variable the sweep's shard selection reads (`helictl sweep` without
/// `--shard-index`): Slurm arrays, Kubernetes indexed jobs, AWS Batch arrays and helictl's
/// own. A process that must not shard (a test, a nested run) removes them all.
pub const SCHEDULER_VARIABLES: [&str; 9] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "JOB_COMPLETION_INDEX",
    "AWS_BATCH_JOB_ARRAY_INDEX",
    "AWS_BATCH_JOB_ARRAY_SIZE",
    "HELICTL_SHARD_INDEX",
    "HELICTL_SHARD_COUNT",
];

pub mod journal;
mod row;

use std::sync::Arc;

use toml::{Table, Value};

use helictl_scenario::{Scenario, ScenarioError, set_path};

pub use axes::{AxisScope, Distribution, GridAxis, RandomAxis, draw_rng, get_path};
pub use execute::{
    DoneHook, REORDER_WINDOW, RunList, Selection, Stop, TraceSink, execute, execute_list,
};
use helictl_sim::run::Summary;
pub use row::{
    BadCell, METRIC_COLUMNS, RUN_METRICS, fmt_real, metric_cells, toml_inline, value_cell,
};

/// Everything that can be wrong with a sweep file, or with writing its rows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// The sweep file could not be read.
    #[error("cannot read sweep file {path}: {message}")]
    Io {
        /// The path given.
        path: String,
        /// The OS error.
        message: String,
    },
    /// TOML syntax error, unknown key or wrong type; the message gives key, line and column.
    #[error("sweep file {source_name}: {message}")]
    Format {
        /// The file.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A value of the sweep file that is out of range or inconsistent.
    #[error("sweep file: {field}: {message}")]
    Invalid {
        /// The key, e.g. `random[1].std` or `grid[0].values`.
        field: String,
        /// What is wrong and what would be valid.
        message: String,
    },
    /// The base scenario, or one run's scenario, is rejected.
    #[error("{context}: {error}")]
    Scenario {
        /// Which scenario: `base scenario`, `run 0 (controller proposed)`, ….
        context: String,
        /// The scenario's error.
        error: ScenarioError,
    },
    /// A run id outside `0..N`.
    #[error("run id {run_id} is out of range: the sweep has {total} runs (0..={last})", last = total.saturating_sub(1))]
    RunId {
        /// The id asked for.
        run_id: u64,
        /// Number of runs.
        total: u64,
    },
    /// Writing a row or a trace failed.
    #[error("run {run_id}: {error}")]
    Output {
        /// The run being written.
        run_id: u64,
        /// What the sink reported.
        error: SinkError,
    },
}

/// Why a sink of [`execute`] failed: the writer of a kept trace ([`TraceSink`]) or the
/// receiver of the rows. It keeps the writer's own error (shared, so that a [`SweepError`]
/// stays `Clone`); its message is that error's.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SinkError {
    /// Writing the run's kept trace failed.
    #[error("{0}")]
    Trace(Arc<dyn std::error::Error + Send + Sync>),
    /// Handing on the run's row failed (its journal entry, its CSV row, or the caller's own
    /// use of it).
    #[error("{0}")]
    Row(Arc<dyn std::error::Error + Send + Sync>),
}

impl SinkError {
    /// A failed trace writer.
    pub fn trace(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        SinkError::Trace(Arc::from(e.into()))
    }

    /// A failed row receiver.
    pub fn row(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        SinkError::Row(Arc::from(e.into()))
    }

    /// The writer's error.
    pub fn error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        match self {
            SinkError::Trace(e) | SinkError::Row(e) => e.as_ref(),
        }
    }
}

/// Two sink errors are equal when they are of the same sink and say the same.
impl PartialEq for SinkError {
    fn eq(&self, other: &Self) -> bool {
        core::mem::discriminant(self) == core::mem::discriminant(other)
            && self.to_string() == other.to_string()
    }
}

/// What one run is: its position in the sweep and its overrides.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Run id, `0..N`.
    pub run_id: u64,
    /// Grid point, `0..P`.
    pub point: u64,
    /// Monte Carlo draw, `0..D`.
    pub draw: u64,
    /// Controller name.
    pub controller: String,
    /// The swept keys and their values for this run: grid axes, then random axes.
    pub values: Vec<(String, Value)>,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunStatus {
    /// Every sample computed.
    Ok,
    /// Stopped early (non-finite state, integrator failure); metrics of the samples so far.
    Incomplete,
    /// The run's scenario was rejected; no metrics.
    Error,
}

impl RunStatus {
    /// `ok`, `incomplete` or `error`, as in the `status` column.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Incomplete => "incomplete",
            RunStatus::Error => "error",
        }
    }

    /// The status a `status` cell writes ([`as_str`](RunStatus::as_str)'s inverse); `None`
    /// for any other text.
    pub fn parse(cell: &str) -> Option<RunStatus> {
        RunStatus::ALL.into_iter().find(|s| s.as_str() == cell)
    }

    /// Every status, in the order of the `(ok, incomplete, error)` counts.
    pub const ALL: [RunStatus; 3] = [RunStatus::Ok, RunStatus::Incomplete, RunStatus::Error];
}

/// The result of one run: one row of `sweep.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// What was run.
    pub spec: RunSpec,
    /// How it ended.
    pub status: RunStatus,
    /// The error or the termination reason; empty when ok.
    pub message: String,
    /// The run's summary (none when the scenario was rejected).
    pub summary: Option<Summary>,
}

/// A parsed, consistent sweep file (see the module docs). Build one with [`Sweep::load`],
/// then [`check`](Sweep::check) it.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file as given (for messages and reproduction commands).
    pub source: String,
    /// One line saying what it shows.
    pub description: String,
    /// The base scenario: a preset name, or the file path (joined to the sweep file's folder).
    pub scenario: String,
    /// The `[[case]]` of the base scenario, if it has cases.
    pub case: Option<String>,
    /// Base overrides (`key=value`), `settle_band` appended as `metrics.settle_band=…`.
    pub set: Vec<String>,
    /// Controllers, in run order.
    pub controllers: Vec<String>,
    /// Master seed.
    pub seed: u64,
    /// Grid axes.
    pub grid: Vec<GridAxis>,
    /// Monte Carlo draws per grid point (1 without `[monte_carlo]`).
    pub draws: u64,
    /// Random axes.
    pub random: Vec<RandomAxis>,
    /// SHA-256 (hex) of the sweep file's bytes.
    pub file_sha256: String,
    /// SHA-256 (hex) of the base scenario's text.
    pub scenario_sha256: String,
    /// Base scenario table with `set` applied.
    base: Table,
    /// Controllers added by a program ([`with_controller`](Self::with_controller)), added
    /// to every run's scenario.
    custom: Vec<helictl_scenario::ControllerEntry>,
    total: u64,
    points: u64,
}

impl Sweep {
    /// Number of runs `N = P·D·C`.
    pub fn total_runs(&self) -> u64 {
        self.total
    }

    /// Number of grid points `P`.
    pub fn grid_points(&self) -> u64 {
        self.points
    }

    /// Adds a controller the scenario file cannot hold (a user's Rust controller made by a
    /// factory, a binding's object) to every run, after the file's `controllers`: each of
    /// its runs gets a fresh controller from the factory. Its name must not be one the
    /// sweep runs already.
    pub fn with_controller(
        mut self,
        entry: helictl_scenario::ControllerEntry,
    ) -> Result<Sweep, SweepError> {
        if self.controllers.contains(&entry.name) {
            return Err(SweepError::Invalid {
                field: "controllers".into(),
                message: format!(
                    "the sweep runs a controller named `{}` already (controllers: {}); give the added one another name",
                    entry.name,
                    self.controllers.join(", ")
                ),
            });
        }
        self.controllers.push(entry.name.clone());
        self.custom.push(entry);
        let (points, total) = file::run_counts(&self.grid, self.draws, self.controllers.len())?;
        (self.points, self.total) = (points, total);
        Ok(self)
    }

    /// What run `run_id` is.
    pub fn spec(&self, run_id: u64) -> Result<RunSpec, SweepError> {
        if run_id >= self.total {
            return Err(SweepError::RunId {
                run_id,
                total: self.total,
            });
        }
        let c = self.controllers.len() as u64;
        let controller = self.controllers[(run_id % c) as usize].clone();
        let sample = run_id / c;
        let (point, draw) = (sample / self.draws, sample % self.draws);
        let mut values = self.point_values(point);
        values.extend(self.draw_values(draw));
        Ok(RunSpec {
            run_id,
            point,
            draw,
            controller,
            values,
        })
    }

    /// The `key=value` overrides that turn the base scenario into this run's (base `set`,
    /// then the run's values): `Scenario::load(scenario, &overrides)`, then the case and the
    /// controller, is this run.
    pub fn overrides(&self, spec: &RunSpec) -> Vec<String> {
        let mut o = self.set.clone();
        o.extend(
            spec.values
                .iter()
                .map(|(k, v)| format!("{k}={}", toml_inline(v))),
        );
        o
    }

    /// The single-controller scenario of a run (not yet validated).
    pub fn scenario_for(&self, spec: &RunSpec) -> Result<Scenario, ScenarioError> {
        let mut t = self.base.clone();
        for (k, v) in &spec.values {
            set_path(&mut t, k, v.clone())?;
        }
        let mut s = Scenario::from_table(t)?;
        if let Some(c) = &self.case {
            s = s.case(c)?;
        }
        s.controllers.extend(self.custom.iter().cloned());
        s.select_controller(&spec.controller)?;
        Ok(s)
    }

    /// Every axis applies to the one scenario a sweep runs (`name`): an axis whose
    /// `scenarios` leaves it out is an error (such lists are for `helictl paper --readings`).
    fn check_scopes(&self, name: &str) -> Result<(), SweepError> {
        let scopes = self
            .grid
            .iter()
            .map(|a| ("grid", &a.scope))
            .enumerate()
            .chain(self.random.iter().map(|a| ("random", &a.scope)).enumerate());
        for (i, (kind, scope)) in scopes {
            if let Some(list) = scope.scenarios.as_ref().filter(|_| !scope.applies_to(name)) {
                return Err(SweepError::Invalid {
                    field: format!("{kind}[{i}].scenarios"),
                    message: format!(
                        "[{}] leaves out `{name}`, the one scenario this sweep runs; list it or \
                         drop the axis (several scenarios are for `helictl paper --readings`)",
                        list.join(", ")
                    ),
                });
            }
        }
        Ok(())
    }

    /// The pre-flight check: the base scenario validates (an infeasible start is let through,
    /// since the swept values may move it), run 0 and every single grid value parse.
    pub fn check(&self) -> Result<(), SweepError> {
        let ctx = |context: String| move |error| SweepError::Scenario { context, error };
        let mut base =
            Scenario::from_table(self.base.clone()).map_err(ctx("base scenario".into()))?;
        if let Some(c) = &self.case {
            base = base.case(c).map_err(ctx("base scenario".into()))?;
        }
        base.controllers.extend(self.custom.iter().cloned());
        base.controllers
            .retain(|c| self.controllers.contains(&c.name));
        match base.validate() {
            Ok(()) | Err(ScenarioError::InfeasibleStart { .. }) => {}
            Err(e) => return Err(ctx("base scenario".into())(e)),
        }
        self.check_scopes(&base.name)?;
        if self.total == 0 {
            return Ok(());
        }
        let first = self.spec(0)?;
        self.scenario_for(&first)
            .map_err(ctx(format!("run 0 (controller {})", first.controller)))?;
        for (i, g) in self.grid.iter().enumerate() {
            for (j, v) in g.values.iter().enumerate().skip(1) {
                let mut spec = first.clone();
                spec.values[i].1 = v.clone();
                self.scenario_for(&spec).map_err(ctx(format!(
                    "grid[{i}] `{}` value {j} ({})",
                    g.key,
                    toml_inline(v)
                )))?;
            }
        }
        Ok(())
    }
}
