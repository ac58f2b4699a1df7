//! Scenario files (SPEC §9): parsing, `key.path=value` overrides, validation with errors
//! that name the field, and the fully resolved form written next to every run.
//!
//! A scenario is one TOML file. Unknown keys are errors (with the nearest valid key). Every
//! section but `[[controller]]` has defaults (those of `paper-sim`). Beyond SPEC §9 a file
//! may hold `[metrics] settle_band` and `[[case]]` tables — named variants of the same
//! scenario, each a set of overrides with the `--set` paths:
//!
//! ```toml
//! [[case]]
//! name = "q0=0.06"
//! set = { "initial.q1" = [0.06, 0.06], "initial.q2" = [0.06, 0.06] }
//! ```

#![warn(missing_docs)]

mod control_path;
mod controllers;
mod error;
mod overrides;
mod rig_section;
mod safety;
mod sections;

pub use controllers::{
    ControllerEntry, ControllerSpec, CustomFactory, FactoryResult, PluginSpec,
    resolve_plugin_libraries,
};
pub use error::ScenarioError;
pub use helictl_control::excitation::{Excitation, ExcitationConfig, MAX_DITHER_TERMS};
pub use overrides::{MAX_SCENARIO_BYTES, parse_value, read_capped, read_source, set_path};
pub use rig_section::{MAX_WATCHDOG_S, QuanserConfig, QuanserPacing, RigConfig};
pub use safety::SafetyConfig;
pub use sections::{
    ActuatorConfig, Case, Initial, IntegratorKind, MetricsSettings, PlantConfig, SimConfig,
    TruePlantConfig,
};

use std::path::Path;

use helictl_core::Real;
use helictl_core::Vec2;
use helictl_core::constraint::Constraint;
use helictl_core::controller::{ControllerContext, ControllerParams};
use helictl_core::quantizer::QuantizerParams;
use helictl_core::reference::Reference;
use serde::Deserialize;
use toml::{Table, Value};

use error::classify;
use helictl_control::sensor::SensorConfig;

/// Most samples (duration / sample_period) one run may have: 2 000 000, i.e. 2000 s at 1 kHz
/// (a recorded trace of that length takes about 256 MB).
pub const MAX_SAMPLES: usize = 2_000_000;

/// Most right-hand-side evaluations of the true plant one run may take: 10⁹, the work
/// budget (10–20 s of computing on one core). With `integrator = "rk4"` a run needs exactly
/// 4 · samples · substeps, checked by validation (`sim.substeps`); with `"dopri5"` the count
/// depends on the trajectory and the run stops with an integrator error once it passes the
/// budget (`helictl_sim::simulation::Simulation::rhs_budget`, from [`rhs_budget`]).
pub const MAX_RHS_EVALS: u64 = 1_000_000_000;

/// Most right-hand-side evaluations a `dopri5` run may take per sample on average: 1000
/// (a few hundred accepted steps per sample period; a run at the default tolerances takes
/// tens). The run's budget is the smaller of this times its samples and
/// [`MAX_RHS_EVALS`]: tolerances or a disturbance that make every sample costly stop the
/// run within seconds ([`rhs_budget`]) instead of hours.
pub const MAX_DOPRI5_EVALS_PER_SAMPLE: u64 = 1000;

/// The work budget of a run of `sim` in right-hand-side evaluations: [`MAX_RHS_EVALS`] for
/// `rk4` (whose count validation checks exactly), and for `dopri5`
/// [`MAX_DOPRI5_EVALS_PER_SAMPLE`] per sample, at most [`MAX_RHS_EVALS`].
pub fn rhs_budget(sim: &SimConfig) -> u64 {
    match sim.integrator {
        IntegratorKind::Rk4 => MAX_RHS_EVALS,
        IntegratorKind::Dopri5 => (sim.samples() as u64)
            .max(1)
            .saturating_mul(MAX_DOPRI5_EVALS_PER_SAMPLE)
            .min(MAX_RHS_EVALS),
    }
}

/// The largest magnitude of an initial angle (rad) or rate (rad/s) a scenario may state:
/// 10⁶, far beyond any rig, and small enough that ‖z1(0)‖ and every error derived from it
/// stay finite.
pub const MAX_INITIAL: Real = 1e6;

/// The shipped presets: name and TOML text.
pub const PRESETS: [(&str, &str); 6] = [
    (
        "paper-sim",
        include_str!("../../../scenarios/paper-sim.toml"),
    ),
    ("paper-ic", include_str!("../../../scenarios/paper-ic.toml")),
    (
        "paper-exp",
        include_str!("../../../scenarios/paper-exp.toml"),
    ),
    (
        "paper-exp-relaxed",
        include_str!("../../../scenarios/paper-exp-relaxed.toml"),
    ),
    ("quanser", include_str!("../../../scenarios/quanser.toml")),
    (
        "identify-excitation",
        include_str!("../../../scenarios/identify-excitation.toml"),
    ),
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    #[serde(default = "default_name")]
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    sim: SimConfig,
    #[serde(default)]
    plant: PlantConfig,
    #[serde(default)]
    true_plant: TruePlantConfig,
    #[serde(default)]
    initial: Initial,
    #[serde(default)]
    reference: Reference,
    #[serde(default)]
    constraint: Constraint,
    #[serde(default)]
    actuator: ActuatorConfig,
    #[serde(default)]
    quantizer: QuantizerParams,
    #[serde(default)]
    sensor: SensorConfig,
    #[serde(default)]
    metrics: MetricsSettings,
    #[serde(default)]
    safety: SafetyConfig,
    #[serde(default)]
    excitation: ExcitationConfig,
    #[serde(default)]
    rig: RigConfig,
    #[serde(default)]
    controller: Vec<ControllerParams>,
    #[serde(default)]
    case: Vec<Case>,
}

fn default_name() -> String {
    "scenario".to_string()
}

/// A parsed scenario (see the module docs). Build one with [`Scenario::load`] or
/// [`Scenario::from_toml`], then [`validate`](Scenario::validate) it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// One line saying what it shows.
    pub description: String,
    /// `[sim]`.
    pub sim: SimConfig,
    /// `[plant]` (nominal model).
    pub plant: PlantConfig,
    /// `[true_plant]`.
    pub true_plant: TruePlantConfig,
    /// `[initial]`.
    pub initial: Initial,
    /// `[reference]`.
    pub reference: Reference,
    /// `[constraint]`.
    pub constraint: Constraint,
    /// `[actuator]`.
    pub actuator: ActuatorConfig,
    /// `[quantizer]`.
    pub quantizer: QuantizerParams,
    /// `[sensor]`.
    pub sensor: SensorConfig,
    /// `[metrics]`.
    pub metrics: MetricsSettings,
    /// `[safety]` (the rig runtime's supervisor; ignored offline).
    pub safety: SafetyConfig,
    /// `[excitation]`: the dither added to `u_cmd` (none by default).
    pub excitation: ExcitationConfig,
    /// `[rig]`: settings of particular rigs (`[rig.quanser]`; ignored offline).
    pub rig: RigConfig,
    /// `[[controller]]`.
    pub controllers: Vec<ControllerEntry>,
    /// `[[case]]`.
    pub cases: Vec<Case>,
    /// The table it was parsed from (after overrides), so cases re-apply to the same text.
    table: Table,
}

/// `v` is finite and positive, or the range error naming `field`.
fn finite_positive(field: &str, v: Real) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::Range {
            field: field.to_string(),
            message: format!("{v} is out of range: must be finite and > 0"),
        })
    }
}

impl Scenario {
    /// Loads `spec` (file path or preset name) and applies `overrides` (`key.path=value`).
    /// A plugin's relative `library` in a file is relative to the file's folder; in an
    /// override, to the working directory.
    pub fn load(spec: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let (text, source) = read_source(spec)?;
        let path = std::path::Path::new(spec);
        let dir = path
            .is_file()
            .then(|| path.parent().unwrap_or(std::path::Path::new("")));
        Scenario::from_toml_in(&text, &source, dir, overrides)
    }

    /// A scenario named the way every front end names one (the command line, Python and
    /// C): an existing file or a preset name is read; any other text that looks like TOML
    /// (holds a newline, `=` or `[`) is parsed as the scenario itself (source `<text>`);
    /// anything else is a name that is neither (the "no scenario file or preset" error).
    pub fn load_spec(spec: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let named = Path::new(spec).is_file() || PRESETS.iter().any(|(n, _)| *n == spec);
        let looks_like_toml = spec.contains('\n') || spec.contains('=') || spec.contains('[');
        if named || !looks_like_toml {
            Scenario::load(spec, overrides)
        } else {
            Scenario::from_toml(spec, "<text>", overrides)
        }
    }

    /// The one run a front end asks for: `case` applied (if given), `controller` selected
    /// (if given), validated, then reduced to its first controller. A scenario that still
    /// has cases is an error naming the field `case` and listing them, the same for the
    /// command line, Python and C.
    pub fn resolve_single(
        mut self,
        case: Option<&str>,
        controller: Option<&str>,
    ) -> Result<Scenario, ScenarioError> {
        if let Some(c) = case {
            self = self.case(c)?;
        }
        if let Some(c) = controller {
            self.select_controller(c)?;
        }
        self.validate()?;
        self.no_cases_left()?;
        self.controllers.truncate(1);
        Ok(self)
    }

    /// Ok when no `[[case]]` is left to choose; else the one error every driver gives for
    /// it (CLI, C, Python): the field `case`, the scenario's name and its cases.
    pub fn no_cases_left(&self) -> Result<(), ScenarioError> {
        if self.cases.is_empty() {
            return Ok(());
        }
        Err(ScenarioError::BadOverride {
            arg: "case".into(),
            reason: format!(
                "scenario `{}` has cases ({}); choose one (`--case` on the command line, \
                 `case=` in Python) or apply one case's overrides",
                self.name,
                self.case_list()
            ),
        })
    }

    /// Parses TOML text (`source_name` is used in messages) and applies `overrides`.
    pub fn from_toml(
        text: &str,
        source_name: &str,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_in(text, source_name, None, overrides)
    }

    /// [`from_toml`](Self::from_toml) of a file in folder `dir`: a plugin's relative
    /// `library` is taken relative to it ([`resolve_plugin_libraries`]) before `overrides`
    /// apply.
    pub fn from_toml_in(
        text: &str,
        source_name: &str,
        dir: Option<&std::path::Path>,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        let mut table: Table =
            text.parse()
                .map_err(|e: toml::de::Error| ScenarioError::Syntax {
                    source_name: source_name.to_string(),
                    message: e.to_string().trim_end().to_string(),
                })?;
        if let Some(dir) = dir {
            resolve_plugin_libraries(&mut table, dir);
        }
        for o in overrides {
            let (k, v) = o
                .split_once('=')
                .ok_or_else(|| ScenarioError::BadOverride {
                    // An empty argument still gets a name the user can find.
                    arg: if o.trim().is_empty() {
                        format!("--set {o:?}")
                    } else {
                        o.clone()
                    },
                    reason: "expected key.path=value".into(),
                })?;
            set_path(&mut table, k.trim(), parse_value(v.trim()))?;
        }
        Scenario::from_table(table)
    }

    /// Deserializes a scenario table.
    pub fn from_table(table: Table) -> Result<Scenario, ScenarioError> {
        let mut t = table.clone();
        // `[reference]` without a kind is the default sine.
        if let Some(Value::Table(r)) = t.get_mut("reference") {
            r.entry("kind")
                .or_insert_with(|| Value::String("sine".into()));
        }
        // Take each controller's `name` out before the tagged deserialization, and the
        // plugins (read apart, a built-in placeholder left in their place so that the
        // built-ins keep their indices in messages).
        let mut names = Vec::new();
        let mut others = Vec::new();
        if let Some(Value::Array(list)) = t.get_mut("controller") {
            for (k, entry) in list.iter_mut().enumerate() {
                let n = match entry.as_table_mut().and_then(|e| e.remove("name")) {
                    Some(Value::String(s)) => Some(s),
                    Some(other) => {
                        return Err(ScenarioError::Invalid {
                            path: format!("controller[{k}].name"),
                            message: format!("expected a string, found {}", other.type_str()),
                        });
                    }
                    None => None,
                };
                names.push(n);
                let other = controllers::parse_non_built_in(k, entry).transpose()?;
                if other.is_some() {
                    let mut placeholder = Table::new();
                    placeholder.insert("kind".into(), Value::String("pd".into()));
                    *entry = Value::Table(placeholder);
                }
                others.push(other);
            }
        }
        let raw: RawScenario = serde_path_to_error::deserialize(Value::Table(t)).map_err(|e| {
            let path = e.path().to_string();
            classify(path, e.into_inner().to_string())
        })?;
        let controllers = raw
            .controller
            .into_iter()
            .zip(names.into_iter().chain(std::iter::repeat(None)))
            .zip(others.into_iter().chain(std::iter::repeat_with(|| None)))
            .map(|((params, name), other)| {
                let spec = other.unwrap_or(ControllerSpec::BuiltIn(params));
                let mut entry = ControllerEntry {
                    name: String::new(),
                    spec,
                };
                entry.name = name.unwrap_or_else(|| entry.kind_name().to_string());
                entry
            })
            .collect();
        Ok(Scenario {
            name: raw.name,
            description: raw.description,
            sim: raw.sim,
            plant: raw.plant,
            true_plant: raw.true_plant,
            initial: raw.initial,
            reference: raw.reference,
            constraint: raw.constraint,
            actuator: raw.actuator,
            quantizer: raw.quantizer,
            sensor: raw.sensor,
            metrics: raw.metrics,
            safety: raw.safety,
            excitation: raw.excitation,
            rig: raw.rig,
            controllers,
            cases: raw.case,
            table,
        })
    }

    /// The scenario of case `name` (its overrides applied, no cases left).
    pub fn case(&self, name: &str) -> Result<Scenario, ScenarioError> {
        let case = self.cases.iter().find(|c| c.name == name).ok_or_else(|| {
            ScenarioError::BadOverride {
                arg: name.to_string(),
                reason: format!("no case `{name}` (cases: {})", self.case_list()),
            }
        })?;
        let mut t = self.table.clone();
        t.remove("case");
        for (k, v) in &case.set {
            set_path(&mut t, k, v.clone())?;
        }
        let mut s = Scenario::from_table(t)?;
        s.name = format!("{}/{}", self.name, case.name);
        Ok(s)
    }

    /// The single-case scenarios this one expands to: itself, or one per `[[case]]`.
    pub fn expand_cases(&self) -> Result<Vec<(Option<String>, Scenario)>, ScenarioError> {
        if self.cases.is_empty() {
            return Ok(vec![(None, self.clone())]);
        }
        self.cases
            .iter()
            .map(|c| Ok((Some(c.name.clone()), self.case(&c.name)?)))
            .collect()
    }

    /// Keeps only the controller called `name`.
    pub fn select_controller(&mut self, name: &str) -> Result<(), ScenarioError> {
        let keep: Vec<_> = self
            .controllers
            .iter()
            .filter(|c| c.name == name)
            .cloned()
            .collect();
        if keep.is_empty() {
            return Err(ScenarioError::UnknownController {
                name: name.to_string(),
                scenario: self.name.clone(),
                available: self.controller_names().join(", "),
            });
        }
        self.controllers = keep;
        Ok(())
    }

    /// Controller names in order.
    pub fn controller_names(&self) -> Vec<String> {
        self.controllers.iter().map(|c| c.name.clone()).collect()
    }

    /// The names of the `[[case]]`s, comma-separated ("" without cases).
    pub fn case_list(&self) -> String {
        let names: Vec<&str> = self.cases.iter().map(|c| c.name.as_str()).collect();
        names.join(", ")
    }

    /// The Quanser card's settings: `[rig.quanser]` or its defaults, `angle_at_zero`
    /// resolved (default `initial.q1`).
    pub fn quanser(&self) -> QuanserConfig {
        self.rig
            .quanser
            .unwrap_or_default()
            .resolved(self.initial.q1)
    }

    /// The voltage limits: `[actuator] v_max`, or the plant preset's.
    pub fn v_max(&self) -> [Real; 2] {
        self.actuator.v_max.unwrap_or(self.plant.preset.v_max())
    }

    /// The controllers' context (nominal plant, constraint, Ts).
    pub fn controller_context(&self) -> ControllerContext {
        ControllerContext {
            plant: self.plant.params(),
            constraint: self.constraint,
            sample_period: self.sim.sample_period,
        }
    }

    /// Checks every value (and every case). Errors name the field with its section.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.cases.is_empty() {
            self.validate_single()
        } else {
            for (_, s) in self.expand_cases()? {
                s.validate_single()?;
            }
            Ok(())
        }
    }

    fn validate_single(&self) -> Result<(), ScenarioError> {
        self.validate_sim()?;
        self.validate_sections()?;
        self.validate_controllers()
    }

    /// `[sim]`: positive times and tolerances, substeps in range, at least one sample and
    /// at most [`MAX_SAMPLES`], the RK4 work within [`MAX_RHS_EVALS`] (SPEC §6).
    fn validate_sim(&self) -> Result<(), ScenarioError> {
        let sim = &self.sim;
        let pos = finite_positive;
        pos("sim.duration", sim.duration)?;
        pos("sim.sample_period", sim.sample_period)?;
        pos("sim.rtol", sim.rtol)?;
        pos("sim.atol", sim.atol)?;
        if sim.substeps == 0 || sim.substeps > 10_000 {
            return Err(ScenarioError::Range {
                field: "sim.substeps".into(),
                message: format!("{} is out of range: must be in 1..=10000", sim.substeps),
            });
        }
        let samples = sim.duration / sim.sample_period;
        if sim.samples() == 0 {
            return Err(ScenarioError::Range {
                field: "sim.duration".into(),
                message: format!(
                    "{} s is out of range: shorter than half a sample period (sim.sample_period = {} s), so the run would have no sample; must be ≥ {} s",
                    sim.duration,
                    sim.sample_period,
                    sim.sample_period / 2.0
                ),
            });
        }
        if samples > MAX_SAMPLES as Real {
            return Err(ScenarioError::TooManySteps {
                samples,
                cap: MAX_SAMPLES,
            });
        }
        if sim.integrator == IntegratorKind::Rk4 {
            let evals = 4 * sim.samples() as u64 * u64::from(sim.substeps);
            if evals > MAX_RHS_EVALS {
                return Err(ScenarioError::Range {
                    field: "sim.substeps".into(),
                    message: format!(
                        "{} is out of range here: {} samples × {} RK4 steps × 4 evaluations = \
                         {evals} right-hand-side evaluations exceed the work budget of \
                         {MAX_RHS_EVALS} (MAX_RHS_EVALS); lower sim.substeps, shorten \
                         sim.duration or lengthen sim.sample_period",
                        sim.substeps,
                        sim.samples(),
                        sim.substeps
                    ),
                });
            }
        }
        Ok(())
    }

    /// Every section but `[sim]` and `[[controller]]`: plant, true plant, start, reference,
    /// constraint (Eq. 28), actuator, quantizer (Eq. 8), sensor, metrics, safety, excitation.
    fn validate_sections(&self) -> Result<(), ScenarioError> {
        let range = ScenarioError::from_param;
        let pos = finite_positive;
        self.plant
            .params()
            .validate()
            .map_err(|e| range("plant", e))?;
        self.true_plant
            .scale
            .validate()
            .map_err(|e| range("true_plant.scale", e))?;
        self.true_plant
            .disturbance
            .validate()
            .map_err(|e| range("true_plant.disturbance", e))?;
        for (name, v) in [
            ("initial.q1", self.initial.q1),
            ("initial.q2", self.initial.q2),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(ScenarioError::Range {
                    field: name.into(),
                    message: format!("{v:?} is not finite"),
                });
            }
            // beyond this, errors and norms of the state overflow or lose every digit
            if let Some(x) = v.iter().find(|x| x.abs() > MAX_INITIAL) {
                return Err(ScenarioError::Range {
                    field: name.into(),
                    message: format!(
                        "{x} is out of range: each component must be within ±{MAX_INITIAL:e} (rad or rad/s)"
                    ),
                });
            }
        }
        self.reference
            .validate()
            .map_err(|e| range("reference", e))?;
        self.constraint
            .validate()
            .map_err(|e| range("constraint", e))?;
        for v in self.v_max() {
            pos("actuator.v_max", v)?;
        }
        self.quantizer
            .validate()
            .map_err(|e| range("quantizer", e))?;
        self.sensor.validate().map_err(|e| range("sensor", e))?;
        pos("metrics.settle_band", self.metrics.settle_band)?;
        self.safety.validate()?;
        if let Some(q) = &self.rig.quanser {
            q.validate(self.sim.sample_period)?;
        }
        self.excitation
            .validate()
            .map_err(|e| ScenarioError::Range {
                field: e.field,
                message: e.message,
            })?;
        Ok(())
    }

    /// The controllers: at least one, each valid in the scenario's context, a constrained
    /// one started inside its funnel.
    fn validate_controllers(&self) -> Result<(), ScenarioError> {
        let range = ScenarioError::from_param;
        if self.controllers.is_empty() {
            return Err(ScenarioError::Range {
                field: "controller".into(),
                message: format!(
                    "the scenario has no [[controller]]; add one with kind = one of {}",
                    ControllerParams::KINDS.join(", ")
                ),
            });
        }
        let ctx = self.controller_context();
        let r0 = self.reference.sample(0.0);
        let z1 = Vec2::new(self.initial.q1[0], self.initial.q1[1]) - r0.qd;
        for c in &self.controllers {
            match &c.spec {
                ControllerSpec::BuiltIn(params) => {
                    helictl_core::controller::AnyController::new(params, &ctx)
                        .map_err(|e| range(&format!("controller.{}", c.name), e))?;
                }
                // one instance made and dropped: a library that does not load or a create
                // that fails is bad input before anything runs
                ControllerSpec::Plugin(spec) => drop(self.plugin_controller(&c.name, spec)?),
                ControllerSpec::Custom(f) => drop(self.custom_controller(&c.name, f)?),
            }
            if c.is_constrained() {
                let c0 = self.constraint.c(0.0);
                if z1.norm() >= c0 {
                    return Err(ScenarioError::InfeasibleStart {
                        controller: c.name.clone(),
                        norm: z1.norm(),
                        c0,
                        excess: z1.norm() - c0,
                    });
                }
            }
        }
        Ok(())
    }

    /// The fully resolved scenario as TOML: every default written out, the plant's fields
    /// and the voltage limits explicit, so re-running it gives the same trace.
    pub fn to_resolved_toml(&self) -> String {
        let mut t = Table::new();
        let val = |v: Result<Value, toml::ser::Error>| v.expect("scenario values serialize");
        t.insert("name".into(), Value::String(self.name.clone()));
        t.insert(
            "description".into(),
            Value::String(self.description.clone()),
        );
        t.insert("sim".into(), val(Value::try_from(self.sim)));
        t.insert("plant".into(), val(Value::try_from(self.plant.resolved())));
        t.insert("true_plant".into(), val(Value::try_from(&self.true_plant)));
        t.insert("initial".into(), val(Value::try_from(self.initial)));
        t.insert("reference".into(), val(Value::try_from(&self.reference)));
        t.insert("constraint".into(), val(Value::try_from(self.constraint)));
        t.insert(
            "actuator".into(),
            val(Value::try_from(ActuatorConfig {
                v_max: Some(self.v_max()),
            })),
        );
        t.insert("quantizer".into(), val(Value::try_from(self.quantizer)));
        t.insert("sensor".into(), val(Value::try_from(self.sensor)));
        t.insert("metrics".into(), val(Value::try_from(self.metrics)));
        t.insert("safety".into(), val(Value::try_from(self.safety)));
        // written only when present, so the resolved form of a scenario without a dither
        // is what it was before the section existed
        if !self.excitation.is_none() {
            t.insert("excitation".into(), val(Value::try_from(self.excitation)));
        }
        // likewise `[rig]`, with `angle_at_zero` written out
        if self.rig.quanser.is_some() {
            let rig = RigConfig {
                quanser: Some(self.quanser()),
            };
            t.insert("rig".into(), val(Value::try_from(rig)));
        }
        let ctrl: Vec<Value> = self
            .controllers
            .iter()
            .map(ControllerEntry::to_toml)
            .collect();
        t.insert("controller".into(), Value::Array(ctrl));
        if !self.cases.is_empty() {
            t.insert("case".into(), val(Value::try_from(&self.cases)));
        }
        toml::to_string(&t).expect("scenario serializes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_is_a_file_a_preset_or_toml_text_by_one_rule() {
        let preset = Scenario::load_spec("paper-sim", &[]).unwrap();
        assert_eq!(preset.name, "paper-sim");
        let text = "name = \"t\"\n[[controller]]\nkind = \"pd\"\n";
        let inline = Scenario::load_spec(text, &[]).unwrap();
        assert_eq!(inline.name, "t");
        // neither a file, a preset nor TOML: the "no scenario file or preset" error
        let e = Scenario::load_spec("paper-sin", &[]).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("scenario"), "{e}");
    }

    #[test]
    fn resolve_single_picks_one_case_and_one_controller_or_names_the_case() {
        let ic = Scenario::load("paper-ic", &[]).unwrap();
        let e = ic.clone().resolve_single(None, None).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("case"));
        assert!(e.to_string().contains("q0=0.06"), "{e}");
        let one = ic.resolve_single(Some("q0=0.14"), None).unwrap();
        assert!(one.cases.is_empty());
        assert_eq!(one.controllers.len(), 1);
        let sim = Scenario::load("paper-sim", &[]).unwrap();
        let pd = sim.clone().resolve_single(None, Some("pd")).unwrap();
        assert_eq!(pd.controller_names(), ["pd"]);
        let e = sim.resolve_single(None, Some("nope")).unwrap_err();
        assert_eq!(e.field().as_deref(), Some("controller"));
    }

    #[test]
    fn every_preset_parses_and_validates_or_reports() {
        for (name, _) in PRESETS {
            let s = Scenario::load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            s.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!s.controllers.is_empty());
        }
    }

    #[test]
    fn resolved_form_round_trips() {
        for (name, _) in PRESETS {
            let s = Scenario::load(name, &[]).unwrap();
            let text = s.to_resolved_toml();
            let back = Scenario::from_toml(&text, "resolved", &[]).unwrap();
            assert_eq!(back.to_resolved_toml(), text, "{name}");
            assert_eq!(back.controllers, s.controllers);
            assert_eq!(back.plant.params(), s.plant.params());
        }
    }

    #[test]
    fn overrides_reach_nested_keys_and_controllers() {
        let s = Scenario::load(
            "paper-sim",
            &[
                "quantizer.kind=none".into(),
                "sim.duration=5".into(),
                "controller.proposed.k21=10".into(),
                "true_plant.scale.m=1.2".into(),
            ],
        )
        .unwrap();
        assert_eq!(s.sim.duration, 5.0);
        assert_eq!(
            s.quantizer.kind,
            helictl_core::quantizer::QuantizerKind::None
        );
        assert_eq!(s.true_plant.scale.m, 1.2);
        match &s.controllers[0].spec {
            ControllerSpec::BuiltIn(ControllerParams::Proposed(p)) => assert_eq!(p.k21, 10.0),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn each_quantizer_kinds_name_is_what_a_scenario_file_spells() {
        for kind in helictl_core::quantizer::QuantizerKind::ALL {
            let set = format!("quantizer.kind=\"{}\"", kind.name());
            let s = Scenario::load("paper-sim", std::slice::from_ref(&set)).unwrap();
            assert_eq!(s.quantizer.kind, kind, "{set}");
        }
    }

    #[test]
    fn each_plant_presets_name_is_what_a_scenario_file_spells() {
        use helictl_core::plant::PlantPreset;
        for preset in [PlantPreset::Paper, PlantPreset::Quanser] {
            let set = format!("plant.preset=\"{}\"", preset.name());
            let s = Scenario::load("paper-sim", std::slice::from_ref(&set)).unwrap();
            assert_eq!(s.plant.params(), preset.params(), "{set}");
        }
    }

    /// A parameter set written without `g` reads with standard gravity (its serde default).
    #[test]
    fn plant_parameters_without_g_read_with_standard_gravity() {
        use helictl_core::plant::{GRAVITY, PlantParams};
        let text = toml::to_string(&PlantParams::quanser()).unwrap();
        let without_g: String = text
            .lines()
            .filter(|l| !l.starts_with("g ="))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(without_g, text, "the g line was there to remove");
        let p: PlantParams = toml::from_str(&without_g).unwrap();
        assert_eq!(p.g, GRAVITY);
        assert_eq!(p, PlantParams::quanser());
    }

    /// The key, the suggestion and the table of an unknown-key error.
    fn unknown_key(e: &ScenarioError) -> (&str, Option<&str>, &str) {
        match e {
            ScenarioError::UnknownKey {
                key,
                suggestion,
                path,
                ..
            } => (key, suggestion.as_deref(), path),
            other => panic!("not an unknown key: {other:?}"),
        }
    }

    #[test]
    fn unknown_key_names_the_nearest_valid_key() {
        let e = Scenario::from_toml(
            "[sim]\ndration = 3\n[[controller]]\nkind = \"pd\"\n",
            "t",
            &[],
        )
        .unwrap_err();
        assert_eq!(unknown_key(&e), ("dration", Some("duration"), "sim"));
        let e = Scenario::from_toml("[[controller]]\nkind = \"proposed\"\nk13 = 3\n", "t", &[])
            .unwrap_err();
        assert!(e.to_string().contains("k13"), "{e}");
        let e = Scenario::from_toml("nmae = \"x\"\n", "t", &[]).unwrap_err();
        assert_eq!(unknown_key(&e), ("nmae", Some("name"), "(top level)"));
        let e = Scenario::from_toml(
            "[true_plant.scale]\nmm = 2\n[[controller]]\nkind = \"pd\"\n",
            "t",
            &[],
        )
        .unwrap_err();
        assert!(e.to_string().contains("at `true_plant.scale`"), "{e}");
        let e = Scenario::from_toml("[[controller]]\nkind = \"propsed\"\n", "t", &[]).unwrap_err();
        assert!(e.to_string().contains("did you mean `proposed`"), "{e}");
    }

    /// The error of validating paper-sim with the one override `set`, which must fail.
    fn invalid_paper_sim(set: &str) -> ScenarioError {
        Scenario::load("paper-sim", &[set.into()])
            .unwrap()
            .validate()
            .unwrap_err()
    }

    #[test]
    fn range_errors_name_field_value_and_range() {
        let e = invalid_paper_sim("quantizer.epsilon=1.5");
        let m = e.to_string();
        assert!(
            m.contains("quantizer.epsilon") && m.contains("1.5") && m.contains("[1e-9, 1)"),
            "{m}"
        );
        let e = invalid_paper_sim("controller.proposed.k11=nan");
        assert!(e.to_string().contains("controller.proposed.k11"), "{e}");
    }

    #[test]
    fn infeasible_start_says_by_how_much() {
        let e = invalid_paper_sim("initial.q1=[0.05, 0.0]");
        match e {
            ScenarioError::InfeasibleStart {
                norm, c0, excess, ..
            } => {
                assert!((norm - 0.05).abs() < 1e-12);
                assert_eq!(c0, 0.02);
                assert!((excess - 0.03).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    /// Found by fuzzing: a key with a backtick and NULs in it broke the unknown-key message
    /// apart into an error that named nothing.
    #[test]
    fn a_key_with_a_backtick_is_still_located() {
        for o in ["`\0\0\0ocnation=0.05", "sim.`x=1"] {
            let e = Scenario::load("paper-sim", &[o.to_string()]).unwrap_err();
            match &e {
                ScenarioError::Invalid { path, .. } => assert!(!path.is_empty(), "{e}"),
                ScenarioError::UnknownKey { key, .. } => assert!(!key.is_empty(), "{e}"),
                other => panic!("{other}"),
            }
        }
    }

    #[test]
    fn an_empty_override_is_named() {
        for o in ["", "   "] {
            let e = Scenario::load("paper-sim", &[o.to_string()]).unwrap_err();
            let ScenarioError::BadOverride { arg, .. } = &e else {
                panic!("{e}")
            };
            assert!(arg.starts_with("--set \""), "{e}");
            assert!(e.to_string().contains("key.path=value"), "{e}");
        }
    }

    #[test]
    fn too_many_steps_is_rejected() {
        let e = invalid_paper_sim("sim.duration=1e9");
        assert!(matches!(e, ScenarioError::TooManySteps { .. }), "{e}");
    }

    #[test]
    fn rk4_work_beyond_the_budget_is_rejected_naming_substeps() {
        // 2e6 samples (the MAX_SAMPLES cap) × 10 000 substeps: 8e10 evaluations, hours of
        // computing, every value inside its own range.
        let sets = ["sim.duration=2000".to_string(), "sim.substeps=10000".into()];
        let e = Scenario::load("paper-sim", &sets)
            .unwrap()
            .validate()
            .unwrap_err();
        let ScenarioError::Range { field, message } = &e else {
            panic!("{e}")
        };
        assert_eq!(field, "sim.substeps");
        assert!(message.contains("80000000000"), "{message}");
        assert!(message.contains("work budget"), "{message}");
        // the largest RK4 run inside the budget is accepted: 2e6 samples × 125 substeps
        let sets = ["sim.duration=2000".to_string(), "sim.substeps=125".into()];
        Scenario::load("paper-sim", &sets)
            .unwrap()
            .validate()
            .unwrap();
        let sets = ["sim.duration=2000".to_string(), "sim.substeps=126".into()];
        assert!(
            Scenario::load("paper-sim", &sets)
                .unwrap()
                .validate()
                .is_err()
        );
        // Dormand–Prince ignores substeps: its work is bounded while it runs
        let sets = [
            "sim.duration=2000".to_string(),
            "sim.substeps=10000".into(),
            "sim.integrator=\"dopri5\"".into(),
        ];
        Scenario::load("paper-sim", &sets)
            .unwrap()
            .validate()
            .unwrap();
    }

    #[test]
    fn syntax_error_gives_line_and_column() {
        let e =
            Scenario::from_toml("name = \"x\"\n[sim\nduration = 1\n", "t.toml", &[]).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("line 2"), "{m}");
        assert!(m.contains("column"), "{m}");
    }

    #[test]
    fn cases_expand_with_their_overrides() {
        let s = Scenario::load("paper-ic", &[]).unwrap();
        let cases = s.expand_cases().unwrap();
        assert_eq!(cases.len(), 4);
        assert_eq!(cases[3].1.initial.q1, [0.30, 0.30]);
    }
}
