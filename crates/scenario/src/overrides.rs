//! Where a scenario comes from (a file or a preset) and the `key.path=value` overrides of
//! `--set` and `[[case]]` tables.

use std::path::Path;

use toml::{Table, Value};

use super::{PRESETS, ScenarioError};

/// Largest scenario file [`read_source`] reads: 16 MiB (the shipped scenarios are a few
/// kB; a larger file is a mistake, and reading it whole would allocate without bound).
pub const MAX_SCENARIO_BYTES: u64 = 16 << 20;

/// Reads a scenario given as a file path or a preset name, returning its TOML text and a
/// display name. Only regular files are read, at most [`MAX_SCENARIO_BYTES`]: a device or a
/// FIFO (`/dev/zero`, a pipe) is refused without reading it, so it can neither hang nor
/// fill memory.
pub fn read_source(spec: &str) -> Result<(String, String), ScenarioError> {
    let path = Path::new(spec);
    let io = |message: String| ScenarioError::Io {
        path: spec.to_string(),
        message,
    };
    if path.is_file() {
        return read_capped(path).map(|t| (t, spec.to_string())).map_err(io);
    }
    if let Some((name, text)) = PRESETS.iter().find(|(n, _)| *n == spec) {
        return Ok((text.to_string(), format!("preset {name}")));
    }
    if path.exists() || spec.contains('/') || spec.ends_with(".toml") {
        let message = match std::fs::metadata(path) {
            Err(e) => e.to_string(),
            Ok(_) => "not a regular file".into(),
        };
        return Err(io(message));
    }
    Err(ScenarioError::NotFound {
        name: spec.to_string(),
        presets: PRESETS
            .iter()
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// The text of a regular file of at most [`MAX_SCENARIO_BYTES`] (scenario and sweep files):
/// anything else (a device, a FIFO, a directory, a larger file) is an error in words,
/// without reading it.
pub fn read_capped(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let too_big = |n: u64| {
        format!(
            "the file has {n} bytes or more, above the limit of {MAX_SCENARIO_BYTES} bytes (16 MiB) for a scenario or sweep file"
        )
    };
    if !path.is_file() {
        return Err(match std::fs::metadata(path) {
            Err(e) => e.to_string(),
            Ok(_) => "not a regular file".into(),
        });
    }
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    if len > MAX_SCENARIO_BYTES {
        return Err(too_big(len));
    }
    let mut text = String::new();
    f.take(MAX_SCENARIO_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| e.to_string())?;
    if text.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(too_big(text.len() as u64));
    }
    Ok(text)
}

/// Parses a `--set` value: a TOML value (`10`, `"none"`, `[0.1, 0.2]`, `{ m = 1.1 }`), or a
/// bare word taken as a string (`quantizer.kind=none`).
pub fn parse_value(text: &str) -> Value {
    let doc = format!("v = {text}");
    match doc.parse::<Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(Value::String(text.to_string())),
        Err(_) => Value::String(text.to_string()),
    }
}

/// Applies `key.path = value` to a scenario table. `controller.NAME.key` (or
/// `controller.INDEX.key`) addresses one `[[controller]]` by its name, kind or index.
pub fn set_path(table: &mut Table, path: &str, value: Value) -> Result<(), ScenarioError> {
    let bad = |reason: String| ScenarioError::BadOverride {
        arg: path.to_string(),
        reason,
    };
    if path.trim().is_empty() {
        // named by its value, the only part there is (an empty arg named nothing)
        return Err(ScenarioError::BadOverride {
            arg: format!("={value}"),
            reason: "the key is empty: expected key.path=value, e.g. quantizer.epsilon=0.1".into(),
        });
    }
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty path segment".into()));
    }
    let mut cur = table;
    let mut i = 0;
    while i + 1 < parts.len() {
        let key = parts[i];
        if key == "controller" {
            let sel = parts[i + 1];
            let list = cur
                .get_mut("controller")
                .and_then(|v| v.as_array_mut())
                .ok_or_else(|| bad("the scenario has no [[controller]]".into()))?;
            let names: Vec<String> = list
                .iter()
                .enumerate()
                .map(|(k, v)| entry_name(v, k))
                .collect();
            let idx = names
                .iter()
                .position(|n| n == sel)
                .or_else(|| sel.parse::<usize>().ok().filter(|&k| k < names.len()))
                .ok_or_else(|| {
                    bad(format!(
                        "no controller `{sel}` (controllers: {})",
                        names.join(", ")
                    ))
                })?;
            if i + 2 >= parts.len() {
                return Err(bad(
                    "a controller override needs a key after the controller name".into(),
                ));
            }
            cur = list[idx]
                .as_table_mut()
                .ok_or_else(|| bad("[[controller]] entry is not a table".into()))?;
            i += 2;
            continue;
        }
        let entry = cur
            .entry(key.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        cur = entry.as_table_mut().ok_or_else(|| {
            bad(format!(
                "`{}` is a value, not a section",
                parts[..=i].join(".")
            ))
        })?;
        i += 1;
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn entry_name(v: &Value, index: usize) -> String {
    let t = v.as_table();
    t.and_then(|t| t.get("name"))
        .and_then(|v| v.as_str())
        .or_else(|| t.and_then(|t| t.get("kind")).and_then(|v| v.as_str()))
        .map(str::to_string)
        .unwrap_or_else(|| index.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: a path that exists but is not a regular file was read whole to phrase
    /// the error, so `/dev/zero` (or a sweep file naming it) read forever and filled memory.
    #[test]
    fn a_device_is_refused_without_being_read() {
        if Path::new("/dev/zero").exists() {
            let e = read_source("/dev/zero").unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
        }
    }

    /// Regression (fuzzer, target set_override): `--set =1e-9` was rejected as
    /// "bad override ``", naming nothing.
    #[test]
    fn an_empty_key_is_named_by_its_value() {
        let mut t = Table::new();
        let e = set_path(&mut t, "", parse_value("0.5")).unwrap_err();
        assert!(
            e.to_string().contains("=0.5") && e.to_string().contains("key is empty"),
            "{e}"
        );
    }

    #[test]
    fn a_file_above_the_limit_is_refused_with_its_size() {
        let dir = std::env::temp_dir().join(format!("helictl-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("big.toml");
        let f = std::fs::File::create(&p).unwrap();
        f.set_len(MAX_SCENARIO_BYTES + 1).unwrap();
        let e = read_source(p.to_str().unwrap()).unwrap_err();
        std::fs::remove_dir_all(&dir).ok();
        assert!(e.to_string().contains("16 MiB"), "{e}");
    }
}
