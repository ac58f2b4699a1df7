//! The axes of a sweep: grid values and random draws, and the random-number streams.

use helictl_core::Real;
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use toml::{Table, Value};

use super::Sweep;

/// One `[[grid]]` axis.
#[derive(Debug, Clone, PartialEq)]
pub struct GridAxis {
    /// Scenario key path.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<Value>,
    /// Length of the vector values, `None` for scalars.
    pub width: Option<usize>,
    /// Where it applies and why it is swept.
    pub scope: AxisScope,
}

/// What an axis may say besides its values: the scenarios it applies to and why it is
/// swept. `helictl sweep` runs one scenario, so there an axis' `scenarios` must list it;
/// `helictl paper --readings` runs several and applies each axis to the listed ones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AxisScope {
    /// The scenarios the axis applies to, by name (`None`: every scenario).
    pub scenarios: Option<Vec<String>>,
    /// One line saying why the value is swept (`reason = "..."`).
    pub reason: Option<String>,
    /// Where today's value is chosen, e.g. `SPEC §5` (`spec = "..."`).
    pub spec: Option<String>,
}

impl AxisScope {
    /// Whether the axis applies to scenario `name`.
    pub fn applies_to(&self, name: &str) -> bool {
        self.scenarios
            .as_ref()
            .is_none_or(|list| list.iter().any(|s| s == name))
    }
}

/// The distribution of one `[[random]]` axis, per component.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// `low + (high − low)·U`, `U` uniform in `[0, 1)`.
    Uniform {
        /// Lower bounds.
        low: Vec<Real>,
        /// Upper bounds (≥ low).
        high: Vec<Real>,
    },
    /// `mean + std·Z`, `Z` standard normal (Box–Muller).
    Normal {
        /// Means.
        mean: Vec<Real>,
        /// Standard deviations (≥ 0).
        std: Vec<Real>,
    },
    /// `base·(1 + rel·(2U − 1))`: relative ±rel around the base scenario's value.
    Scale {
        /// The base scenario's value.
        base: Vec<Real>,
        /// Relative half-widths (≥ 0).
        rel: Vec<Real>,
    },
    /// One of `values`, each with probability 1/n (`dist = "choice"`): a set of readings.
    Choice {
        /// The values, of one shape.
        values: Vec<Value>,
    },
}

/// One `[[random]]` axis.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomAxis {
    /// Scenario key path.
    pub key: String,
    /// The distribution.
    pub dist: Distribution,
    /// Length of the vector value, `None` for a scalar.
    pub width: Option<usize>,
    /// Where it applies and why it is swept.
    pub scope: AxisScope,
}

impl RandomAxis {
    fn draw(&self, rng: &mut ChaCha8Rng) -> Value {
        let unit = |rng: &mut ChaCha8Rng| (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        if let Distribution::Choice { values } = &self.dist {
            // One number per draw, whatever the values' shape.
            let k = ((unit(rng) * values.len() as Real) as usize).min(values.len() - 1);
            return values[k].clone();
        }
        let n = self.width.unwrap_or(1);
        let xs: Vec<Real> = (0..n)
            .map(|i| match &self.dist {
                Distribution::Uniform { low, high } => low[i] + (high[i] - low[i]) * unit(rng),
                Distribution::Normal { mean, std } => {
                    // Box–Muller with u1 in (0, 1] so the logarithm is finite.
                    let u1 = 1.0 - unit(rng);
                    let u2 = unit(rng);
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    mean[i] + std[i] * z
                }
                Distribution::Scale { base, rel } => {
                    base[i] * (1.0 + rel[i] * (2.0 * unit(rng) - 1.0))
                }
                Distribution::Choice { .. } => unreachable!("a choice is drawn whole above"),
            })
            .collect();
        match self.width {
            None => Value::Float(xs[0]),
            Some(_) => Value::Array(xs.into_iter().map(Value::Float).collect()),
        }
    }
}

/// The ChaCha8 generator of draw `draw` under master seed `seed`: keyed by the 32 bytes
/// `seed (LE) ‖ draw (LE) ‖ "helictl-sweep\0\0\0"`, so distinct draws are independent streams.
pub fn draw_rng(seed: u64, draw: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&draw.to_le_bytes());
    key[16..29].copy_from_slice(b"helictl-sweep");
    ChaCha8Rng::from_seed(key)
}

/// Looks up a `--set` key path in a resolved scenario table (`controller.NAME.key` by name,
/// kind or index, as `helictl_scenario::set_path` does).
pub fn get_path<'a>(table: &'a Table, path: &str) -> Option<&'a Value> {
    let parts: Vec<&str> = path.split('.').collect();
    let mut cur = table;
    let mut i = 0;
    while i + 1 < parts.len() {
        if parts[i] == "controller" {
            let list = cur.get("controller")?.as_array()?;
            let sel = parts[i + 1];
            let name = |v: &Value| {
                let t = v.as_table();
                let get = |k| t.and_then(|t| t.get(k)).and_then(|v| v.as_str());
                get("name").or_else(|| get("kind")).map(str::to_string)
            };
            let idx = list
                .iter()
                .position(|v| name(v).as_deref() == Some(sel))
                .or_else(|| sel.parse::<usize>().ok().filter(|&k| k < list.len()))?;
            cur = list[idx].as_table()?;
            i += 2;
            if i >= parts.len() {
                return None;
            }
            continue;
        }
        cur = cur.get(parts[i])?.as_table()?;
        i += 1;
    }
    cur.get(parts[parts.len() - 1])
}

pub(super) fn numbers(v: &Value) -> Option<(Vec<Real>, Option<usize>)> {
    let num = |v: &Value| match v {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as Real),
        _ => None,
    };
    match v {
        Value::Array(a) => Some((a.iter().map(num).collect::<Option<_>>()?, Some(a.len()))),
        other => Some((vec![num(other)?], None)),
    }
}

impl Sweep {
    /// The random values of draw `m` (independent of everything but the seed and `m`).
    pub fn draw_values(&self, draw: u64) -> Vec<(String, Value)> {
        let mut rng = draw_rng(self.seed, draw);
        self.random
            .iter()
            .map(|a| (a.key.clone(), a.draw(&mut rng)))
            .collect()
    }

    /// The grid values of point `p` (odometer order, last axis fastest).
    pub fn point_values(&self, point: u64) -> Vec<(String, Value)> {
        let mut rest = point;
        let mut idx = vec![0usize; self.grid.len()];
        for (i, g) in self.grid.iter().enumerate().rev() {
            let n = g.values.len() as u64;
            idx[i] = (rest % n) as usize;
            rest /= n;
        }
        self.grid
            .iter()
            .zip(idx)
            .map(|(g, i)| (g.key.clone(), g.values[i].clone()))
            .collect()
    }
}
