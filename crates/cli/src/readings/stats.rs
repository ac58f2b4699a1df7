//! The statistics of the readings: per claim, the fraction of readings in which it holds
//! with its 95 % Wilson interval, and the choice that decides it most.
//!
//! The deciding choice of a claim is the axis whose split of the readings changes the hold
//! fraction most: a continuous axis is split at its median (each component of a vector
//! apart, `key[k]`), values ≤ the median against values above it; a set is split per value,
//! and the change is that between the value with the highest and the value with the lowest
//! hold fraction. Ties go to the axis first in the file; a split with an empty side does not
//! count, and a claim whose fraction does not change with any axis has none.

use serde::Serialize;
use toml::Value;

use super::plan::{Axis, Domain, numbers, same};

/// The normal quantile of a two-sided 95 % interval.
const Z95: f64 = 1.959963984540054;

/// The 95 % Wilson score interval of `k` successes in `n` trials (`[0, 1]` when `n = 0`).
pub fn wilson(k: u64, n: u64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // At k = 0 and k = n the bound is exactly 0 or 1; rounding would leave 1e-18 off it.
    let lo = if k == 0.0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    [lo, hi]
}

/// One side of a split: which readings, how many, how many hold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    /// Which readings, e.g. `≤ 12.5` or `= 0.45`.
    pub label: String,
    /// Number of readings on this side.
    pub readings: u64,
    /// Of those, the readings in which the claim holds.
    pub holds: u64,
    /// `holds / readings`.
    pub hold_fraction: f64,
}

/// The choice that decides a claim most.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Deciding {
    /// The axis' label (`key`, `key@scenarios`), with `[k]` for a vector's component.
    pub key: String,
    /// `median` (a continuous axis) or `value` (a set).
    pub split: &'static str,
    /// The median the readings were split at (`None` for a set).
    pub at: Option<f64>,
    /// The two sides: below/above the median, or the values with the lowest and the highest
    /// hold fraction.
    pub groups: [Group; 2],
    /// `|groups[1].hold_fraction − groups[0].hold_fraction|`.
    pub change: f64,
}

impl Deciding {
    /// The two sides' hold fractions and labels, `"0.40 (below) vs 0.90 (above)"`.
    pub fn split_text(&self) -> String {
        let [a, b] = &self.groups;
        format!(
            "{:.2} ({}) vs {:.2} ({})",
            a.hold_fraction, a.label, b.hold_fraction, b.label
        )
    }
}

/// A group of the readings `members` selects, by the verdicts `holds`.
fn group(label: String, members: &[bool], holds: &[bool]) -> Group {
    let readings = members.iter().filter(|m| **m).count() as u64;
    let k = members
        .iter()
        .zip(holds)
        .filter(|(m, h)| **m && **h)
        .count() as u64;
    Group {
        label,
        readings,
        holds: k,
        hold_fraction: if readings == 0 {
            0.0
        } else {
            k as f64 / readings as f64
        },
    }
}

/// The median of `xs` (the mean of the middle two for an even count).
fn median(xs: &[f64]) -> f64 {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The splits of one axis: per component at the median, or the extreme values of a set.
fn splits(axis: &Axis, values: &[&Value], holds: &[bool]) -> Vec<Deciding> {
    match &axis.domain {
        Domain::Set(set) => {
            let groups: Vec<Group> = set
                .iter()
                .map(|v| {
                    let members: Vec<bool> = values.iter().map(|x| same(x, v)).collect();
                    group(
                        format!("= {}", helictl_study::sweep::toml_inline(v)),
                        &members,
                        holds,
                    )
                })
                .filter(|g| g.readings > 0)
                .collect();
            let lo = groups
                .iter()
                .min_by(|a, b| a.hold_fraction.total_cmp(&b.hold_fraction));
            let hi = groups
                .iter()
                .max_by(|a, b| a.hold_fraction.total_cmp(&b.hold_fraction));
            match (lo, hi) {
                (Some(lo), Some(hi)) if groups.len() > 1 => vec![Deciding {
                    key: axis.label.clone(),
                    split: "value",
                    at: None,
                    change: hi.hold_fraction - lo.hold_fraction,
                    groups: [lo.clone(), hi.clone()],
                }],
                _ => Vec::new(),
            }
        }
        Domain::Range { .. } => {
            let xs: Vec<Vec<f64>> = values
                .iter()
                .map(|v| numbers(v).unwrap_or_default())
                .collect();
            let width = xs.first().map_or(0, Vec::len);
            (0..width)
                .filter_map(|k| {
                    let col: Vec<f64> = xs
                        .iter()
                        .map(|x| x.get(k).copied().unwrap_or(f64::NAN))
                        .collect();
                    let at = median(&col);
                    let below: Vec<bool> = col.iter().map(|x| *x <= at).collect();
                    let above: Vec<bool> = below.iter().map(|b| !b).collect();
                    let (a, b) = (
                        group(format!("≤ {at:.4}"), &below, holds),
                        group(format!("> {at:.4}"), &above, holds),
                    );
                    (a.readings > 0 && b.readings > 0).then(|| Deciding {
                        key: if width > 1 {
                            format!("{}[{k}]", axis.label)
                        } else {
                            axis.label.clone()
                        },
                        split: "median",
                        at: Some(at),
                        change: (b.hold_fraction - a.hold_fraction).abs(),
                        groups: [a, b],
                    })
                })
                .collect()
        }
    }
}

/// The deciding choice of one claim: `values[r][a]` is axis `a`'s value in reading `r`,
/// `holds[r]` the claim's verdict there.
pub fn deciding(axes: &[Axis], values: &[Vec<Value>], holds: &[bool]) -> Option<Deciding> {
    let mut best: Option<Deciding> = None;
    for (a, axis) in axes.iter().enumerate() {
        let column: Vec<&Value> = values.iter().map(|v| &v[a]).collect();
        for d in splits(axis, &column, holds) {
            if d.change > best.as_ref().map_or(0.0, |b| b.change) {
                best = Some(d);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use helictl_study::sweep::AxisScope;

    fn axis(label: &str, domain: Domain) -> Axis {
        Axis {
            label: label.into(),
            key: label.into(),
            scope: AxisScope::default(),
            domain,
            today: Value::Float(0.0),
        }
    }

    #[test]
    fn wilson_matches_known_intervals() {
        let [lo, hi] = wilson(32, 64);
        assert!(
            (lo - 0.3810).abs() < 1e-4 && (hi - 0.6190).abs() < 1e-4,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson(0, 64);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.05662).abs() < 1e-4, "{hi}");
        let [lo, hi] = wilson(64, 64);
        assert!((lo - 0.94338).abs() < 1e-4 && hi == 1.0, "{lo}");
        assert_eq!(wilson(0, 0), [0.0, 1.0]);
    }

    /// A synthetic claim that holds exactly when axis `b` is above 0.7 is decided by `b`, at
    /// its median, with the fractions of the readings on each side; a set axis that decides
    /// another claim is found with the fraction per value.
    #[test]
    fn a_claim_that_is_a_function_of_one_choice_is_decided_by_it() {
        let range = || Domain::Range {
            bounds: Some((vec![0.0], vec![1.0])),
        };
        let axes = [
            axis("a", range()),
            axis("b", range()),
            axis(
                "s",
                Domain::Set(vec![Value::Float(0.45), Value::Float(1.0)]),
            ),
        ];
        // 100 readings: a and b on independent-looking grids, s alternating.
        let values: Vec<Vec<Value>> = (0..100)
            .map(|r| {
                vec![
                    Value::Float(((r * 37) % 100) as f64 / 100.0),
                    Value::Float(r as f64 / 100.0),
                    Value::Float(if r % 2 == 0 { 0.45 } else { 1.0 }),
                ]
            })
            .collect();
        let b = |v: &Vec<Value>| v[1].as_float().unwrap();
        let holds: Vec<bool> = values.iter().map(|v| b(v) > 0.7).collect();
        let d = deciding(&axes, &values, &holds).unwrap();
        assert_eq!(d.key, "b");
        assert_eq!(d.split, "median");
        assert_eq!(d.at, Some(0.495));
        assert_eq!((d.groups[0].readings, d.groups[0].holds), (50, 0));
        assert_eq!((d.groups[1].readings, d.groups[1].holds), (50, 29));
        assert_eq!(d.groups[0].hold_fraction, 0.0);
        assert_eq!(d.groups[1].hold_fraction, 0.58);
        assert!((d.change - 0.58).abs() < 1e-12);

        let holds: Vec<bool> = values
            .iter()
            .map(|v| v[2].as_float() == Some(1.0))
            .collect();
        let d = deciding(&axes, &values, &holds).unwrap();
        assert_eq!(d.key, "s");
        assert_eq!((d.split, d.at), ("value", None));
        assert_eq!(d.groups[0].label, "= 0.45");
        assert_eq!(
            (d.groups[0].hold_fraction, d.groups[1].hold_fraction),
            (0.0, 1.0)
        );
        assert_eq!((d.groups[0].readings, d.groups[1].readings), (50, 50));

        // A verdict no axis moves has no deciding choice.
        assert!(deciding(&axes, &values, &[true; 100]).is_none());
    }
}
