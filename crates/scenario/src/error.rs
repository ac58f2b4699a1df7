//! What can be wrong with a scenario, and the mapping from serde's and the core's errors to
//! messages that name the field.

use helictl_core::{ParamError, Real};

/// Everything that can be wrong with a scenario. All of these are the user's input: the
/// command line exits with code 2 on them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {message}")]
    Io {
        /// The path given.
        path: String,
        /// The OS error.
        message: String,
    },
    /// Neither a file nor a preset name.
    #[error("no scenario file or preset named `{name}` (presets: {presets})")]
    NotFound {
        /// What was asked for.
        name: String,
        /// The preset names.
        presets: String,
    },
    /// TOML syntax error; the message gives line and column.
    #[error("TOML syntax error in {source_name}: {message}")]
    Syntax {
        /// File or preset name.
        source_name: String,
        /// The parser's message with line and column.
        message: String,
    },
    /// A key that is not part of the format.
    #[error("unknown key `{key}` at `{path}`{}; valid keys here: {valid}", suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    UnknownKey {
        /// Where (dotted path of the enclosing table).
        path: String,
        /// The key.
        key: String,
        /// The nearest valid key, if one is close.
        suggestion: Option<String>,
        /// All valid keys there.
        valid: String,
    },
    /// A value of the wrong type or an unknown variant.
    #[error("invalid value at `{path}`: {message}")]
    Invalid {
        /// Dotted path of the field.
        path: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A value outside its valid range, or non-finite.
    #[error("{field}: {message}")]
    Range {
        /// Dotted path of the field, e.g. `quantizer.epsilon`.
        field: String,
        /// The value and the valid range.
        message: String,
    },
    /// A constrained controller starting outside its constraint.
    #[error(
        "controller `{controller}` enforces ‖z1‖ < c(t), but the start violates it: ‖z1(0)‖ = {norm} ≥ c(0) = {c0} (by {excess}); widen the funnel (constraint.k, constraint.h) or move initial.q1 closer to the reference"
    )]
    InfeasibleStart {
        /// The controller's name.
        controller: String,
        /// ‖q1(0) − q_d(0)‖.
        norm: Real,
        /// c(0).
        c0: Real,
        /// norm − c0.
        excess: Real,
    },
    /// duration / sample_period exceeds [`MAX_SAMPLES`](super::MAX_SAMPLES).
    #[error(
        "sim.duration / sim.sample_period = {samples} samples exceeds the cap of {cap} (MAX_SAMPLES); shorten sim.duration or lengthen sim.sample_period"
    )]
    TooManySteps {
        /// Requested samples.
        samples: Real,
        /// The cap.
        cap: usize,
    },
    /// A malformed `--set` argument or case override.
    #[error("bad override `{arg}`: {reason}")]
    BadOverride {
        /// The argument.
        arg: String,
        /// Why.
        reason: String,
    },
    /// A plugin controller's library could not be loaded, or its `create` failed.
    #[error("controller.{controller}: {message}")]
    Plugin {
        /// The controller's name.
        controller: String,
        /// What the loader or the plugin said (the library, and `create`'s `err` text).
        message: String,
    },
    /// A user's controller factory failed.
    #[error("controller.{controller}: the custom controller's factory failed: {message}")]
    Custom {
        /// The controller's name.
        controller: String,
        /// The factory's message.
        message: String,
    },
    /// No such controller in the scenario.
    #[error("no controller named `{name}` in scenario `{scenario}` (it has: {available})")]
    UnknownController {
        /// The name asked for.
        name: String,
        /// The scenario.
        scenario: String,
        /// The names it has.
        available: String,
    },
}

/// Turns a serde message about an unknown field or variant into a helpful error.
pub(super) fn classify(path: String, message: String) -> ScenarioError {
    // toml appends "\nin `section`"; the path already says where.
    let message = message.lines().next().unwrap_or("").trim().to_string();
    for (marker, is_field) in [("unknown field `", true), ("unknown variant `", false)] {
        if let Some(rest) = message
            .strip_prefix(marker)
            .or_else(|| message.find(marker).map(|p| &message[p + marker.len()..]))
        {
            let key = rest.split('`').next().unwrap_or("").to_string();
            if key.is_empty() {
                // A key with a backtick (or nothing) in it: the message cannot be taken
                // apart, so it is passed on whole, with where it happened.
                return ScenarioError::Invalid {
                    path: if path.is_empty() {
                        "(top level)".into()
                    } else {
                        path
                    },
                    message: message.escape_debug().to_string(),
                };
            }
            let valid: Vec<String> = rest
                .split('`')
                .skip(1)
                .collect::<Vec<_>>()
                .chunks(2)
                .filter_map(|c| c.get(1).map(|s| s.to_string()))
                .collect();
            let suggestion = valid
                .iter()
                .map(|v| (strsim::levenshtein(&key, v), v))
                .filter(|(d, v)| *d <= 3.max(v.len() / 3))
                .min_by_key(|(d, _)| *d)
                .map(|(_, v)| v.clone());
            if is_field {
                // The path ends with the unknown key itself: the table is what precedes it.
                let parent = path
                    .strip_suffix(key.as_str())
                    .map_or(path.as_str(), |p| p.trim_end_matches('.'));
                return ScenarioError::UnknownKey {
                    path: if parent.is_empty() || parent == "." {
                        "(top level)".into()
                    } else {
                        parent.to_string()
                    },
                    key,
                    suggestion,
                    valid: if valid.is_empty() {
                        "(none)".into()
                    } else {
                        valid.join(", ")
                    },
                };
            }
            let hint = suggestion
                .map(|s| format!(" (did you mean `{s}`?)"))
                .unwrap_or_default();
            return ScenarioError::Invalid {
                path,
                message: format!("{message}{hint}"),
            };
        }
    }
    ScenarioError::Invalid {
        path: if path.is_empty() {
            "(top level)".into()
        } else {
            path
        },
        message,
    }
}

impl ScenarioError {
    /// The field this error is about, as every front end reports it: the dotted path of
    /// the value at fault (`quantizer.epsilon`, `controller.proposed.k11`), `scenario` when
    /// the scenario itself could not be found or read, the override or argument at fault,
    /// and `None` for a syntax error (its message gives line and column).
    pub fn field(&self) -> Option<String> {
        Some(match self {
            ScenarioError::Io { .. } | ScenarioError::NotFound { .. } => "scenario".into(),
            ScenarioError::Syntax { .. } => return None,
            ScenarioError::UnknownKey { path, key, .. } => {
                if path == "(top level)" {
                    key.clone()
                } else {
                    format!("{path}.{key}")
                }
            }
            ScenarioError::Invalid { path, .. } => path.clone(),
            ScenarioError::Range { field, .. } => field.clone(),
            ScenarioError::InfeasibleStart { .. } => "initial.q1".into(),
            ScenarioError::TooManySteps { .. } => "sim.duration".into(),
            ScenarioError::BadOverride { arg, .. } => arg.clone(),
            ScenarioError::UnknownController { .. } => "controller".into(),
            ScenarioError::Plugin { controller, .. } | ScenarioError::Custom { controller, .. } => {
                format!("controller.{controller}")
            }
        })
    }

    /// A core parameter error of scenario section `section` (e.g. `quantizer`), with the
    /// field named by its full path (`quantizer.epsilon`).
    pub fn from_param(section: &str, e: ParamError) -> ScenarioError {
        ScenarioError::Range {
            field: format!("{section}.{}", e.field()),
            message: e.to_string(),
        }
    }
}
