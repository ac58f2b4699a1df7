//! The files of the readings: `claims-readings.json` (the contract: every reading, its
//! values and every claim's verdict, and per claim the hold fraction, its interval, today's
//! verdict and the deciding choice), a shard's partial file, and the merge of partial files
//! into the `claims-readings.json` of the unsharded run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use serde::ser::{Serialize, SerializeMap, Serializer};
use serde::{Deserialize, Serialize as DeriveSerialize};
use toml::Value;

use super::plan::{Axis, Domain, Plan};
use super::stats::{Deciding, deciding, wilson};

/// A map serialized in the order of its entries (JSON objects in file and table order).
#[derive(Debug, Clone, PartialEq)]
pub struct Ordered<T>(pub Vec<(String, T)>);

impl<T: Serialize> Serialize for Ordered<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// A TOML value as JSON (a non-finite float as `null`).
pub fn json_of(v: &Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        Value::Float(x) => serde_json::Number::from_f64(*x).map_or(J::Null, J::Number),
        Value::Integer(i) => J::from(*i),
        Value::String(s) => J::from(s.clone()),
        Value::Boolean(b) => J::from(*b),
        Value::Datetime(d) => J::from(d.to_string()),
        Value::Array(a) => J::Array(a.iter().map(json_of).collect()),
        Value::Table(t) => J::Object(t.iter().map(|(k, v)| (k.clone(), json_of(v))).collect()),
    }
}

/// A JSON value read back as the TOML value it was written from.
fn toml_of(v: &serde_json::Value) -> Value {
    use serde_json::Value as J;
    match v {
        J::Number(n) if n.is_i64() => Value::Integer(n.as_i64().unwrap_or_default()),
        J::Number(n) => Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        J::String(s) => Value::String(s.clone()),
        J::Bool(b) => Value::Boolean(*b),
        J::Array(a) => Value::Array(a.iter().map(toml_of).collect()),
        J::Object(o) => Value::Table(o.iter().map(|(k, v)| (k.clone(), toml_of(v))).collect()),
        J::Null => Value::Float(f64::NAN),
    }
}

/// One reading: its values and every claim's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// Reading id, `0..count` (`None` for today's reading).
    pub id: Option<u64>,
    /// One value per axis, in the plan's order.
    pub values: Vec<Value>,
    /// `(claim id, holds)` in the table's order.
    pub verdicts: Vec<(String, bool)>,
}

/// A reading as JSON: `{"id", "values": {label: value}, "verdicts": {id: bool}}`.
#[derive(DeriveSerialize)]
struct ReadingJson {
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<u64>,
    values: Ordered<serde_json::Value>,
    verdicts: Ordered<bool>,
}

impl Reading {
    fn json(&self, axes: &[Axis]) -> ReadingJson {
        ReadingJson {
            id: self.id,
            values: Ordered(
                axes.iter()
                    .zip(&self.values)
                    .map(|(a, v)| (a.label.clone(), json_of(v)))
                    .collect(),
            ),
            verdicts: Ordered(self.verdicts.clone()),
        }
    }
}

/// An axis as `claims-readings.json` describes it.
#[derive(DeriveSerialize)]
struct AxisJson {
    label: String,
    key: String,
    scenarios: Option<Vec<String>>,
    reason: Option<String>,
    spec: Option<String>,
    /// `{"range": [low, high]}` (per component), `{"set": [...]}` or `{"range": null}`.
    domain: serde_json::Value,
    today: serde_json::Value,
}

fn axis_json(a: &Axis) -> AxisJson {
    let domain = match &a.domain {
        Domain::Set(v) => serde_json::json!({ "set": v.iter().map(json_of).collect::<Vec<_>>() }),
        Domain::Range {
            bounds: Some((lo, hi)),
        } => serde_json::json!({ "range": [lo, hi] }),
        Domain::Range { bounds: None } => serde_json::json!({ "range": null }),
    };
    AxisJson {
        label: a.label.clone(),
        key: a.key.clone(),
        scenarios: a.scope.scenarios.clone(),
        reason: a.scope.reason.clone(),
        spec: a.scope.spec.clone(),
        domain,
        today: json_of(&a.today),
    }
}

/// One claim over the readings.
#[derive(Debug, Clone, DeriveSerialize)]
pub struct ClaimSummary {
    /// The claim's id, as in `claims.json`.
    pub id: String,
    /// Readings in which it holds.
    pub holds: u64,
    /// Number of readings.
    pub readings: u64,
    /// `holds / readings`.
    pub hold_fraction: f64,
    /// The 95 % Wilson interval of the hold fraction.
    pub interval: [f64; 2],
    /// Whether it holds at today's reading.
    pub today: bool,
    /// The choice that decides it most (`None`: no choice changes its fraction).
    pub deciding: Option<Deciding>,
}

/// Everything `claims-readings.json` holds.
pub struct Results<'a> {
    /// The readings file.
    pub plan: &'a Plan,
    /// Today's reading.
    pub today: Reading,
    /// Every reading, in id order.
    pub readings: Vec<Reading>,
}

impl Results<'_> {
    /// Per claim, in the table's order: hold fraction, interval, today, deciding choice.
    pub fn summaries(&self) -> Vec<ClaimSummary> {
        let values: Vec<Vec<Value>> = self.readings.iter().map(|r| r.values.clone()).collect();
        self.today
            .verdicts
            .iter()
            .enumerate()
            .map(|(c, (id, today))| {
                let holds: Vec<bool> = self.readings.iter().map(|r| r.verdicts[c].1).collect();
                let k = holds.iter().filter(|h| **h).count() as u64;
                let n = holds.len() as u64;
                ClaimSummary {
                    id: id.clone(),
                    holds: k,
                    readings: n,
                    hold_fraction: if n == 0 { 0.0 } else { k as f64 / n as f64 },
                    interval: wilson(k, n),
                    today: *today,
                    deciding: deciding(&self.plan.axes, &values, &holds),
                }
            })
            .collect()
    }

    /// The text of `claims-readings.json`.
    pub fn json(&self, summaries: &[ClaimSummary]) -> anyhow::Result<String> {
        let axes = &self.plan.axes;
        let doc = serde_json::json!({
            "helictl_version": env!("CARGO_PKG_VERSION"),
            "readings_file": self.plan.sweep.source,
            "readings_file_sha256": self.plan.sweep.file_sha256,
            "seed": self.plan.sweep.seed,
            "count": self.readings.len(),
            "axes": axes.iter().map(axis_json).collect::<Vec<_>>(),
            "claims": summaries,
            "today": self.today.json(axes),
            "readings": self.readings.iter().map(|r| r.json(axes)).collect::<Vec<_>>(),
        });
        Ok(serde_json::to_string_pretty(&doc)? + "\n")
    }
}

/// A shard's partial file: the shard's readings and today's reading.
#[derive(DeriveSerialize, Deserialize)]
struct Partial {
    helictl_version: String,
    readings_file_sha256: String,
    count: u64,
    shard_index: u64,
    shard_count: u64,
    today: PartialReading,
    readings: Vec<PartialReading>,
}

/// A reading in a partial file (values by label, verdicts by claim id).
#[derive(DeriveSerialize, Deserialize)]
struct PartialReading {
    id: Option<u64>,
    values: BTreeMap<String, serde_json::Value>,
    verdicts: BTreeMap<String, bool>,
}

impl PartialReading {
    fn of(r: &Reading, axes: &[Axis]) -> Self {
        PartialReading {
            id: r.id,
            values: axes
                .iter()
                .zip(&r.values)
                .map(|(a, v)| (a.label.clone(), json_of(v)))
                .collect(),
            verdicts: r.verdicts.iter().cloned().collect(),
        }
    }

    /// Back in the plan's axis order and `ids`' claim order.
    fn reading(&self, axes: &[Axis], ids: &[String], file: &Path) -> anyhow::Result<Reading> {
        let what = || format!("{}: reading {:?}", file.display(), self.id);
        let values = axes
            .iter()
            .map(|a| {
                self.values
                    .get(&a.label)
                    .map(toml_of)
                    .ok_or_else(|| anyhow!("has no value of axis `{}`", a.label))
            })
            .collect::<anyhow::Result<_>>()
            .with_context(what)?;
        let verdicts = ids
            .iter()
            .map(|id| {
                self.verdicts
                    .get(id)
                    .map(|h| (id.clone(), *h))
                    .ok_or_else(|| anyhow!("has no verdict of claim {id}"))
            })
            .collect::<anyhow::Result<_>>()
            .with_context(what)?;
        Ok(Reading {
            id: self.id,
            values,
            verdicts,
        })
    }
}

/// The file name of shard `index` of `count`.
pub fn partial_name(index: u64, count: u64) -> String {
    format!("claims-readings-shard-{index}-of-{count}.json")
}

/// The text of a shard's partial file.
pub fn partial_json(
    plan: &Plan,
    (index, count): (u64, u64),
    today: &Reading,
    readings: &[Reading],
) -> anyhow::Result<String> {
    let p = Partial {
        helictl_version: env!("CARGO_PKG_VERSION").to_string(),
        readings_file_sha256: plan.sweep.file_sha256.clone(),
        count: plan.count,
        shard_index: index,
        shard_count: count,
        today: PartialReading::of(today, &plan.axes),
        readings: readings
            .iter()
            .map(|r| PartialReading::of(r, &plan.axes))
            .collect(),
    };
    Ok(serde_json::to_string_pretty(&p)? + "\n")
}

/// Reads the partial files `paths` (files, or folders holding them) of one readings run and
/// returns today's reading and every reading in id order; refuses partial files of another
/// readings file, version, count or shard count, duplicate or missing shards and readings.
pub fn merge(plan: &Plan, paths: &[PathBuf]) -> anyhow::Result<(Reading, Vec<Reading>)> {
    let files = partial_files(paths)?;
    let mut shards: BTreeMap<u64, PathBuf> = BTreeMap::new();
    let mut today: Option<Reading> = None;
    let mut readings: BTreeMap<u64, Reading> = BTreeMap::new();
    let mut count_of_shards = None;
    for f in &files {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let p: Partial = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a partial readings file", f.display()))?;
        check_partial(plan, &p, f, *count_of_shards.get_or_insert(p.shard_count))?;
        if let Some(other) = shards.insert(p.shard_index, f.clone()) {
            return Err(anyhow!(
                "shard {} of {} is given twice: {} and {}",
                p.shard_index,
                p.shard_count,
                other.display(),
                f.display()
            ));
        }
        let ids: Vec<String> = p.today.verdicts.keys().cloned().collect();
        let ids = order_ids(&ids, today.as_ref());
        let t = p.today.reading(&plan.axes, &ids, f)?;
        match &today {
            Some(first) if first != &t => {
                return Err(anyhow!(
                    "{}: today's reading differs from the other shards'",
                    f.display()
                ));
            }
            Some(_) => {}
            None => today = Some(t),
        }
        for r in &p.readings {
            let id =
                r.id.ok_or_else(|| anyhow!("{}: a reading without an id", f.display()))?;
            if id >= plan.count || id % p.shard_count != p.shard_index {
                return Err(anyhow!(
                    "{}: reading {id} does not belong to shard {} of {}",
                    f.display(),
                    p.shard_index,
                    p.shard_count
                ));
            }
            if readings
                .insert(id, r.reading(&plan.axes, &ids, f)?)
                .is_some()
            {
                return Err(anyhow!("{}: reading {id} is there twice", f.display()));
            }
        }
    }
    let n = count_of_shards.ok_or_else(|| anyhow!("--merge: no partial files in {paths:?}"))?;
    if let Some(missing) = (0..n).find(|i| !shards.contains_key(i)) {
        return Err(anyhow!(
            "--merge: shard {missing} of {n} is missing ({})",
            partial_name(missing, n)
        ));
    }
    if let Some(missing) = (0..plan.count).find(|r| !readings.contains_key(r)) {
        return Err(anyhow!(
            "--merge: reading {missing} is missing from shard {} of {n}",
            missing % n
        ));
    }
    let today = today.ok_or_else(|| anyhow!("--merge: no partial files"))?;
    Ok((today, readings.into_values().collect()))
}

/// The partial files among `paths`: files as given, folders' `claims-readings-shard-*`.
fn partial_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading folder {}", p.display()))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|f| {
                    f.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        n.starts_with("claims-readings-shard-") && n.ends_with(".json")
                    })
                })
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// Claim ids in the table's order: today's order once known; the first file's ids sorted
/// the way the table numbers them (number, then letter) otherwise.
fn order_ids(ids: &[String], today: Option<&Reading>) -> Vec<String> {
    if let Some(t) = today {
        return t.verdicts.iter().map(|(id, _)| id.clone()).collect();
    }
    let mut v = ids.to_vec();
    let key = |s: &String| {
        let digits: String = s.chars().take_while(char::is_ascii_digit).collect();
        (digits.parse::<u64>().unwrap_or(u64::MAX), s.clone())
    };
    v.sort_by_key(key);
    v
}

/// A partial file of this readings run: same file, version, count and shard count.
fn check_partial(plan: &Plan, p: &Partial, f: &Path, shard_count: u64) -> anyhow::Result<()> {
    let differs = |field: &str, have: String, want: String| {
        anyhow!(
            "{}: {field} is {have}, but {want} is expected; it is a partial file of another readings run",
            f.display()
        )
    };
    if p.readings_file_sha256 != plan.sweep.file_sha256 {
        return Err(differs(
            "readings_file_sha256",
            p.readings_file_sha256.clone(),
            plan.sweep.file_sha256.clone(),
        ));
    }
    if p.helictl_version != env!("CARGO_PKG_VERSION") {
        return Err(differs(
            "helictl_version",
            p.helictl_version.clone(),
            env!("CARGO_PKG_VERSION").into(),
        ));
    }
    if p.count != plan.count {
        return Err(differs(
            "count",
            p.count.to_string(),
            format!("{} (--readings)", plan.count),
        ));
    }
    if p.shard_count != shard_count || p.shard_index >= p.shard_count {
        return Err(differs(
            "shard_index/shard_count",
            format!("{}/{}", p.shard_index, p.shard_count),
            format!("an index below {shard_count} of {shard_count}"),
        ));
    }
    Ok(())
}
