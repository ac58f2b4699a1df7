//! What a `[[controller]]` is: a built-in kind with its gains, a C plugin
//! (`kind = "plugin"`, a shared library and a `params` table), or a user's Rust controller
//! made by a factory (programmatic only: a scenario file cannot name code).
//!
//! ```toml
//! [[controller]]
//! kind = "plugin"
//! name = "my-pd"
//! library = "plugins/libmypd.so"     # relative to the scenario file, or absolute
//! params = { kp = [36.0, 36.0], kd = [40.0, 40.0] }
//! ```
//!
//! Every key of a plugin's `params` is a `--set` and sweep path
//! (`controller.my-pd.params.kp`). The plugin's `create` receives the configuration JSON
//! `{"params": {…}, "sample_period": Ts, "plant": {…the nominal [plant]…},
//! "constraint": {"k": …, "rho": …, "h": …}}` ([`Scenario::plugin_config_json`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use helictl_core::controller::{Controller, ControllerContext, ControllerParams};
use helictl_plugin::{Plugin, PluginController};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::{Scenario, ScenarioError};

/// One `[[controller]]` entry: its name and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerEntry {
    /// Display and directory name (default: the kind).
    pub name: String,
    /// A built-in with its gains, a plugin, or a user's factory.
    pub spec: ControllerSpec,
}

/// What a controller is.
// The built-in's gains are inline, as `ControllerEntry` has always held them (an entry is
// built once per run, not moved in a loop).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerSpec {
    /// One of the built-in kinds with its gains.
    BuiltIn(ControllerParams),
    /// A C plugin (`kind = "plugin"`).
    Plugin(PluginSpec),
    /// A user's controller made by a factory (Rust, or a binding's object).
    Custom(CustomFactory),
}

/// `kind = "plugin"`: the library and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PluginSpec {
    /// The shared library: absolute, or (in a file) relative to the scenario file, resolved
    /// when the file is loaded.
    pub library: PathBuf,
    /// The plugin's parameters, handed to its `create` as `config_json.params`.
    #[serde(default)]
    pub params: Table,
}

/// What a factory returns: a fresh controller, or why none could be made.
pub type FactoryResult = Result<Box<dyn Controller + Send>, String>;

/// A factory of a user's controller: called once per run (every run of a sweep gets a
/// fresh controller) with the scenario's controller context (nominal plant, constraint,
/// sample period).
#[derive(Clone)]
pub struct CustomFactory(Arc<dyn Fn(&ControllerContext) -> FactoryResult + Send + Sync>);

impl CustomFactory {
    /// A factory from a closure.
    pub fn new(f: impl Fn(&ControllerContext) -> FactoryResult + Send + Sync + 'static) -> Self {
        CustomFactory(Arc::new(f))
    }

    /// A fresh controller for context `ctx`.
    pub fn build(&self, ctx: &ControllerContext) -> FactoryResult {
        (self.0)(ctx)
    }
}

impl core::fmt::Debug for CustomFactory {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("CustomFactory")
    }
}

/// Two factories are equal when they are the same factory (clones of one).
impl PartialEq for CustomFactory {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl ControllerEntry {
    /// A built-in controller.
    pub fn built_in(name: impl Into<String>, params: ControllerParams) -> Self {
        ControllerEntry {
            name: name.into(),
            spec: ControllerSpec::BuiltIn(params),
        }
    }

    /// A C plugin.
    pub fn plugin(name: impl Into<String>, library: impl Into<PathBuf>, params: Table) -> Self {
        ControllerEntry {
            name: name.into(),
            spec: ControllerSpec::Plugin(PluginSpec {
                library: library.into(),
                params,
            }),
        }
    }

    /// A user's controller: `factory` makes a fresh one for every run.
    pub fn custom(
        name: impl Into<String>,
        factory: impl Fn(&ControllerContext) -> FactoryResult + Send + Sync + 'static,
    ) -> Self {
        ControllerEntry {
            name: name.into(),
            spec: ControllerSpec::Custom(CustomFactory::new(factory)),
        }
    }

    /// The built-in's kind and gains, if it is one.
    pub fn params(&self) -> Option<&ControllerParams> {
        match &self.spec {
            ControllerSpec::BuiltIn(p) => Some(p),
            _ => None,
        }
    }

    /// The kind as `summary.json` writes it: a built-in's, `plugin` or `custom`.
    pub fn kind_name(&self) -> &'static str {
        match &self.spec {
            ControllerSpec::BuiltIn(p) => p.kind_name(),
            ControllerSpec::Plugin(_) => "plugin",
            ControllerSpec::Custom(_) => "custom",
        }
    }

    /// Whether the controller enforces the output constraint (a built-in `proposed`).
    pub fn is_constrained(&self) -> bool {
        self.params().is_some_and(ControllerParams::is_constrained)
    }

    /// The entry as a resolved `[[controller]]` table: a built-in's every gain, a plugin's
    /// library and params; a custom controller as `kind = "custom"` (which a scenario file
    /// cannot load: it names code).
    pub fn to_toml(&self) -> Value {
        let mut t = match &self.spec {
            ControllerSpec::BuiltIn(p) => match Value::try_from(p) {
                Ok(Value::Table(t)) => t,
                _ => Table::new(),
            },
            ControllerSpec::Plugin(p) => {
                let mut t = Table::new();
                t.insert("kind".into(), Value::String("plugin".into()));
                t.insert(
                    "library".into(),
                    Value::String(p.library.display().to_string()),
                );
                t.insert("params".into(), Value::Table(p.params.clone()));
                t
            }
            ControllerSpec::Custom(_) => {
                let mut t = Table::new();
                t.insert("kind".into(), Value::String("custom".into()));
                t
            }
        };
        t.insert("name".into(), Value::String(self.name.clone()));
        Value::Table(t)
    }
}

/// A `[[controller]]` table of kind `plugin` or `custom`, read apart from the built-ins:
/// `Some` for those kinds (`index` locates it in messages), `None` for any other.
pub(crate) fn parse_non_built_in(
    index: usize,
    entry: &Value,
) -> Option<Result<ControllerSpec, ScenarioError>> {
    let table = entry.as_table()?;
    let at = |key: &str| format!("controller[{index}].{key}");
    match table.get("kind").and_then(Value::as_str)? {
        "plugin" => {
            let mut t = table.clone();
            t.remove("kind");
            Some(
                serde_path_to_error::deserialize::<_, PluginSpec>(Value::Table(t))
                    .map(ControllerSpec::Plugin)
                    .map_err(|e| {
                        let inner = e.path().to_string();
                        let path = if inner == "." {
                            format!("controller[{index}]")
                        } else {
                            at(&inner)
                        };
                        crate::error::classify(path, e.into_inner().to_string())
                    }),
            )
        }
        "custom" => Some(Err(ScenarioError::Invalid {
            path: at("kind"),
            message: "\"custom\" is a controller made by a program (a Rust factory, a Python \
                      object) and cannot be read from a scenario file; use a built-in kind or \
                      kind = \"plugin\" with a library"
                .into(),
        })),
        _ => None,
    }
}

/// Makes every relative `library` of a `kind = "plugin"` controller in `table` relative to
/// `dir` (the scenario file's folder), and absolute, so that the scenario means the same
/// from any working directory and its resolved form names the file itself.
pub fn resolve_plugin_libraries(table: &mut Table, dir: &Path) {
    let Some(Value::Array(list)) = table.get_mut("controller") else {
        return;
    };
    for entry in list.iter_mut().filter_map(Value::as_table_mut) {
        if entry.get("kind").and_then(Value::as_str) != Some("plugin") {
            continue;
        }
        if let Some(Value::String(lib)) = entry.get_mut("library") {
            let p = Path::new(lib.as_str());
            if p.is_relative() {
                let joined = dir.join(p);
                let abs = std::path::absolute(&joined).unwrap_or(joined);
                *lib = abs.display().to_string();
            }
        }
    }
}

/// A TOML value as JSON; a non-finite float is an error naming `path`.
fn toml_to_json(path: &str, v: &Value) -> Result<serde_json::Value, ScenarioError> {
    use serde_json::Value as J;
    Ok(match v {
        Value::String(s) => J::String(s.clone()),
        Value::Integer(i) => J::from(*i),
        Value::Float(f) => serde_json::Number::from_f64(*f)
            .map(J::Number)
            .ok_or_else(|| ScenarioError::Range {
                field: path.to_string(),
                message: format!(
                    "{f} cannot be passed to a plugin: config_json holds finite numbers only"
                ),
            })?,
        Value::Boolean(b) => J::Bool(*b),
        Value::Datetime(d) => J::String(d.to_string()),
        Value::Array(a) => J::Array(
            a.iter()
                .enumerate()
                .map(|(i, x)| toml_to_json(&format!("{path}[{i}]"), x))
                .collect::<Result<_, _>>()?,
        ),
        Value::Table(t) => J::Object(
            t.iter()
                .map(|(k, x)| Ok((k.clone(), toml_to_json(&format!("{path}.{k}"), x)?)))
                .collect::<Result<_, ScenarioError>>()?,
        ),
    })
}

impl Scenario {
    /// The `config_json` a plugin's `create` receives for controller `name` with `spec`:
    /// `{"params": {…}, "sample_period": Ts, "plant": {…}, "constraint": {"k", "rho", "h"}}`,
    /// the plant being the nominal `[plant]` parameters under their scenario names.
    pub fn plugin_config_json(
        &self,
        name: &str,
        spec: &PluginSpec,
    ) -> Result<String, ScenarioError> {
        let params = toml_to_json(
            &format!("controller.{name}.params"),
            &Value::Table(spec.params.clone()),
        )?;
        let number = |field: &str, v| {
            serde_json::Number::from_f64(v)
                .map(serde_json::Value::Number)
                .ok_or_else(|| ScenarioError::Range {
                    field: field.to_string(),
                    message: format!("{v} is not finite"),
                })
        };
        let as_json = |field: &str, v: Result<serde_json::Value, serde_json::Error>| {
            v.map_err(|e| ScenarioError::Range {
                field: field.to_string(),
                message: e.to_string(),
            })
        };
        let config = serde_json::json!({
            "params": params,
            "sample_period": number("sim.sample_period", self.sim.sample_period)?,
            "plant": as_json("plant", serde_json::to_value(self.plant.params()))?,
            "constraint": as_json("constraint", serde_json::to_value(self.constraint))?,
        });
        Ok(config.to_string())
    }

    /// Loads the plugin of controller `name` and makes one instance: the controller and
    /// the label errors name it by.
    pub fn plugin_controller(
        &self,
        name: &str,
        spec: &PluginSpec,
    ) -> Result<(PluginController, String), ScenarioError> {
        let error = |e: helictl_plugin::PluginError| ScenarioError::Plugin {
            controller: name.to_string(),
            message: e.to_string(),
        };
        let config = self.plugin_config_json(name, spec)?;
        let plugin = Plugin::open(&spec.library).map_err(error)?;
        let instance = plugin.create(&config).map_err(error)?;
        let label = format!(
            "`{name}` (plugin {}, {})",
            plugin.name(),
            plugin.path().display()
        );
        Ok((instance, label))
    }

    /// A fresh controller from `factory` for controller `name`, with its label.
    pub fn custom_controller(
        &self,
        name: &str,
        factory: &CustomFactory,
    ) -> Result<(Box<dyn Controller + Send>, String), ScenarioError> {
        factory
            .build(&self.controller_context())
            .map(|c| (c, format!("`{name}` (custom)")))
            .map_err(|message| ScenarioError::Custom {
                controller: name.to_string(),
                message,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLUGIN: &str = "[[controller]]\nkind = \"plugin\"\nname = \"my-pd\"\n\
                          library = \"plugins/libmypd.so\"\n\
                          params = { kp = [36.0, 36.0], kd = [40.0, 40.0] }\n\
                          [[controller]]\nkind = \"pd\"\n";

    #[test]
    fn a_plugin_entry_parses_resolves_and_round_trips() {
        let dir = Path::new("/srv/scenarios");
        let s = Scenario::from_toml_in(PLUGIN, "t", Some(dir), &[]).unwrap();
        let ControllerSpec::Plugin(p) = &s.controllers[0].spec else {
            panic!("{:?}", s.controllers[0])
        };
        assert_eq!(s.controllers[0].name, "my-pd");
        assert_eq!(p.library, Path::new("/srv/scenarios/plugins/libmypd.so"));
        assert_eq!(s.controllers[1].kind_name(), "pd");
        let text = s.to_resolved_toml();
        let back = Scenario::from_toml(&text, "resolved", &[]).unwrap();
        assert_eq!(back.controllers, s.controllers);
        assert_eq!(back.to_resolved_toml(), text);
        // every params key is a --set path
        let set = ["controller.my-pd.params.kp=[1.0, 2.0]".to_string()];
        let s = Scenario::from_toml_in(PLUGIN, "t", Some(dir), &set).unwrap();
        let ControllerSpec::Plugin(p) = &s.controllers[0].spec else {
            panic!()
        };
        assert_eq!(p.params["kp"], toml::Value::try_from([1.0, 2.0]).unwrap());
    }

    #[test]
    fn config_json_holds_params_sample_period_plant_and_constraint() {
        let s = Scenario::from_toml(PLUGIN, "t", &[]).unwrap();
        let ControllerSpec::Plugin(p) = &s.controllers[0].spec else {
            panic!()
        };
        let json: serde_json::Value =
            serde_json::from_str(&s.plugin_config_json("my-pd", p).unwrap()).unwrap();
        assert_eq!(json["params"]["kp"], serde_json::json!([36.0, 36.0]));
        assert_eq!(json["sample_period"], serde_json::json!(0.001));
        assert_eq!(json["plant"]["J_f"], serde_json::json!(0.0215));
        assert_eq!(
            json["constraint"],
            serde_json::json!({"k": 0.0, "rho": 0.0, "h": 0.02})
        );
    }

    #[test]
    fn plugin_and_custom_entries_that_cannot_be_read_are_named() {
        let e = Scenario::from_toml(&PLUGIN.replace("library =", "librar ="), "t", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("librar") && e.contains("controller[0]") && e.contains("library"),
            "{e}"
        );
        let e = Scenario::from_toml("[[controller]]\nkind = \"custom\"\n", "t", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("controller[0].kind") && e.contains("cannot be read"),
            "{e}"
        );
        // a built-in after a plugin keeps its index in messages
        let e = Scenario::from_toml(&format!("{PLUGIN}k13 = 1\n"), "t", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("controller[1]") && e.contains("k13"), "{e}");
    }
}
