//! Every number of every shipped scenario, set in turn to the edges of what a TOML file can
//! hold (0, ±the smallest subnormal and normal values, 1 ± an ulp, ±10³⁰⁰, ±f64::MAX, and
//! for integers 0, 1, the powers of two around each documented cap, u32::MAX, i64::MAX):
//! validation either names a field, or the scenario satisfies the fuzz target's invariant
//! (it round-trips through its resolved TOML and runs for a few samples with finite commands
//! and voltages within ±V_max). No value may hang a run: each case has a deadline.
//!
//! This is the systematic counterpart of the `scenario` fuzz target (whose invariant is
//! `helictl_testkit::fuzz`): it tries every field at every edge, where random
//! search reaches only some.

use helictl_testkit::fuzz as invariants;

use std::sync::mpsc;
use std::time::{Duration, Instant};

use helictl_scenario::Scenario;
use toml::{Table, Value};

/// The floating-point edges tried on every float field.
const FLOATS: [f64; 20] = [
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    f64::MIN_POSITIVE,
    1e-300,
    1e-12,
    1e-9,
    0.5,
    1.0 - f64::EPSILON / 2.0,
    1.0,
    1.0 + f64::EPSILON,
    2.0,
    1e9,
    1e300,
    f64::MAX,
    -1e-300,
    -1.0,
    -1e300,
    -f64::MAX,
];

/// The integer edges tried on every integer field: the caps of `sim.substeps` (10 000),
/// `nodes` (256), the dither terms (64) and the reference terms (16) and their neighbours.
const INTEGERS: [i64; 18] = [
    -1,
    0,
    1,
    2,
    15,
    16,
    17,
    63,
    64,
    65,
    255,
    256,
    257,
    10_000,
    10_001,
    1 << 31,
    u32::MAX as i64,
    i64::MAX,
];

/// Longest any one case may take (a hang fails the test naming the case). Loose: a case
/// runs at most a few samples, in well under a second on a loaded machine.
const DEADLINE: Duration = Duration::from_secs(120);

/// The paths of every number in `v` (arrays by index), below `prefix`.
fn numeric_leaves(prefix: &[String], v: &Value, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Integer(_) | Value::Float(_) => out.push(prefix.to_vec()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let mut p = prefix.to_vec();
                p.push(i.to_string());
                numeric_leaves(&p, x, out);
            }
        }
        Value::Table(t) => {
            for (k, x) in t {
                let mut p = prefix.to_vec();
                p.push(k.clone());
                numeric_leaves(&p, x, out);
            }
        }
        _ => {}
    }
}

/// The value at `path` in `v`, mutably.
fn at<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match v {
        Value::Table(t) => t.get_mut(k).expect("a leaf path"),
        Value::Array(a) => &mut a[k.parse::<usize>().expect("an index")],
        _ => panic!("not a container at {k}"),
    })
}

/// The resolved tables of every shipped scenario's cases, with every plant parameter spelled
/// out (the resolved form leaves the preset's values implicit).
fn bases() -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for (name, _) in helictl_scenario::PRESETS {
        let s = Scenario::load(name, &[]).unwrap();
        for (case, s) in s.expand_cases().unwrap() {
            let mut t: Table = toml::from_str(&s.to_resolved_toml()).unwrap();
            let plant = t
                .entry("plant")
                .or_insert_with(|| Value::Table(Table::new()))
                .as_table_mut()
                .unwrap();
            for (key, value) in s.plant.params().named() {
                plant.insert(key.to_string(), Value::Float(value));
            }
            let label = match case {
                Some(c) => format!("{name}[{c}]"),
                None => name.to_string(),
            };
            out.push((label, Value::Table(t)));
        }
    }
    out
}

#[test]
fn every_number_of_every_preset_at_its_edges_is_rejected_by_name_or_runs() {
    let (mut cases, mut accepted) = (0usize, 0usize);
    let mut slowest = (Duration::ZERO, String::new());
    for (label, base) in bases() {
        let mut leaves = Vec::new();
        numeric_leaves(&[], &base, &mut leaves);
        assert!(leaves.len() > 40, "{label}: only {} numbers", leaves.len());
        for path in &leaves {
            let is_int = matches!(at(&mut base.clone(), path), Value::Integer(_));
            let values: Vec<Value> = if is_int {
                INTEGERS.iter().map(|&i| Value::Integer(i)).collect()
            } else {
                FLOATS.iter().map(|&x| Value::Float(x)).collect()
            };
            for value in values {
                let mut v = base.clone();
                *at(&mut v, path) = value.clone();
                let what = format!("{label}: {} = {value}", path.join("."));
                let Value::Table(table) = v else {
                    unreachable!()
                };
                let (tx, rx) = mpsc::channel();
                let start = Instant::now();
                std::thread::spawn(move || {
                    let outcome = std::panic::catch_unwind(|| {
                        // a value TOML can hold but the scenario's types cannot (a negative
                        // count, an integer beyond u32) is rejected at parsing: it must name
                        // the field as well
                        match Scenario::from_table(table) {
                            Ok(s) => {
                                let valid = s.validate().is_ok();
                                invariants::check_scenario(&s);
                                valid
                            }
                            Err(e) => {
                                assert!(
                                    invariants::scenario_error_is_located(&e),
                                    "unlocated error: {e}"
                                );
                                false
                            }
                        }
                    });
                    let _ = tx.send(outcome.map_err(|p| {
                        p.downcast_ref::<String>()
                            .cloned()
                            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_default()
                    }));
                });
                match rx.recv_timeout(DEADLINE) {
                    Ok(Ok(valid)) => accepted += usize::from(valid),
                    Ok(Err(panic)) => panic!("{what}: invariant broken: {panic}"),
                    Err(_) => panic!("{what}: still running after {DEADLINE:?}"),
                }
                let took = start.elapsed();
                if took > slowest.0 {
                    slowest = (took, what);
                }
                cases += 1;
            }
        }
    }
    eprintln!(
        "{cases} cases, {accepted} valid and run; slowest {:?}: {}",
        slowest.0, slowest.1
    );
    assert!(cases > 5_000, "{cases}");
    // the edges are not all rejected: many fields accept 0, 1, 10^9 or 10^300
    assert!(accepted > cases / 10, "{accepted} of {cases}");
}
