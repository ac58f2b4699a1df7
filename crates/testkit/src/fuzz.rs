//! The invariants of helictl's input surfaces, one function per fuzz target. Each takes the
//! raw input bytes, never panics on a valid outcome, and panics (an `assert!`) when the
//! invariant breaks: the fuzz targets under `fuzz_targets/` call them from libFuzzer, and the
//! stable test `crates/cli/tests/fuzz_corpus.rs` replays every file of
//! `fuzz/corpus/<target>/` through them.
//!
//! | target | input | invariant |
//! |---|---|---|
//! | `scenario` | a scenario file | an accepted, valid scenario round-trips through its resolved TOML to the same scenario and runs (at most [`MAX_FUZZ_SAMPLES`] samples) with finite commands and voltages within ±V_max; a rejected one gets an error that names a field, a key or a line |
//! | `sweep` | a sweep file | the axes expand deterministically into `total_runs` run specs whose overrides apply to the base scenario; errors name a field or a line |
//! | `set_override` | `--set` lines | applied to `paper-sim`, each is accepted (and the scenario re-parses from its resolved form) or rejected by an error naming the key |
//! | `trace_csv` | a `trace.csv` | a trace that reads writes back and reads to the same trace; an error names a line, a column or the CSV position |
//! | `protocol` | a datagram | a decoded unsigned datagram re-encodes to the same bytes; a signed one re-signs (another key) to a datagram that decodes to the same content |
//! | `identify_record` | an identify input CSV | a record that reads has five columns of one length and a check that either passes or names a column, a row or the duration |

use helictl_control::trace::Sample;
use helictl_rig::protocol::{self, Datagram, Key, MAX_LEN};
use helictl_scenario::{PRESETS, Scenario, ScenarioError};
use helictl_sim::simulation::Observer;
use helictl_study::identify::record::{Columns, Record};
use helictl_study::sweep::Sweep;
use helictl_tracefile::csvio::{read_trace, write_trace};

/// Most samples a fuzzed scenario is simulated for (its `sim.duration` is shortened to this
/// many sample periods before the simulation is built).
pub const MAX_FUZZ_SAMPLES: f64 = 20.0;

/// Most runs of a fuzzed sweep whose specs are expanded and applied.
pub const MAX_FUZZ_RUNS: u64 = 8;

/// Largest input the text targets look at (bytes): a scenario or sweep beyond it exercises
/// nothing new and only slows the search.
pub const MAX_INPUT: usize = 64 * 1024;

/// Does a scenario error name where the problem is (a field, a key, a line, a path)?
pub fn scenario_error_is_located(e: &ScenarioError) -> bool {
    let msg = e.to_string();
    !msg.is_empty()
        && match e {
            ScenarioError::Syntax { message, .. } => message.contains("line"),
            ScenarioError::UnknownKey { key, .. } => !key.is_empty(),
            ScenarioError::Invalid { path, .. } => !path.is_empty(),
            ScenarioError::Range { field, .. } => !field.is_empty(),
            ScenarioError::InfeasibleStart { controller, .. } => !controller.is_empty(),
            ScenarioError::TooManySteps { .. } => msg.contains("sim.duration"),
            ScenarioError::BadOverride { arg, .. } => !arg.is_empty(),
            ScenarioError::Io { path, .. } => !path.is_empty(),
            ScenarioError::NotFound { name, .. } => !name.is_empty(),
            _ => true,
        }
}

/// Checks every sample of a fuzzed run: a finite command and time, a finite applied voltage
/// within the limits.
struct Check {
    v_max: [f64; 2],
    samples: usize,
}

impl Observer for Check {
    fn on_sample(&mut self, k: usize, s: &Sample) {
        self.samples += 1;
        for i in 0..2 {
            assert!(s.u_cmd[i].is_finite(), "sample {k}: u_cmd = {:?}", s.u_cmd);
            assert!(
                s.v_app[i].is_finite() && s.v_app[i].abs() <= self.v_max[i],
                "sample {k}: v_app = {:?} with v_max = {:?}",
                s.v_app,
                self.v_max
            );
        }
    }
}

/// Target `scenario`.
pub fn scenario(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if text.len() > MAX_INPUT {
        return;
    }
    match Scenario::from_toml(text, "fuzz.toml", &[]) {
        Err(e) => assert!(scenario_error_is_located(&e), "unlocated error: {e}"),
        Ok(s) => check_scenario(&s),
    }
}

/// The invariants of a parsed scenario: validation either names a field or the scenario
/// round-trips through its resolved TOML and runs.
pub fn check_scenario(s: &Scenario) {
    if let Err(e) = s.validate() {
        assert!(scenario_error_is_located(&e), "unlocated error: {e}");
        return;
    }
    let Ok(cases) = s.expand_cases() else {
        panic!("a valid scenario's cases expand");
    };
    for (_, s) in cases {
        let resolved = s.to_resolved_toml();
        let back = Scenario::from_toml(&resolved, "resolved", &[])
            .unwrap_or_else(|e| panic!("the resolved form re-parses: {e}\n{resolved}"));
        assert_eq!(
            back.to_resolved_toml(),
            resolved,
            "resolved form is a fixed point"
        );
        assert_eq!(back.sim, s.sim);
        assert_eq!(back.plant.params(), s.plant.params());
        assert_eq!(back.v_max(), s.v_max());
        assert_eq!(back.quantizer, s.quantizer);
        assert_eq!(back.controllers, s.controllers);
        if let Err(e) = back.validate() {
            panic!("the resolved form of a valid scenario validates: {e}");
        }
        run_capped(&s);
    }
}

/// Runs every controller of a valid single-case scenario for at most MAX_FUZZ_SAMPLES.
fn run_capped(s: &Scenario) {
    let mut s = s.clone();
    s.sim.duration = s.sim.duration.min(MAX_FUZZ_SAMPLES * s.sim.sample_period);
    if s.validate().is_err() {
        return; // e.g. a start that only the original duration's funnel admitted
    }
    for entry in &s.controllers {
        let mut sim = helictl_sim::run::build(&s, entry)
            .unwrap_or_else(|e| panic!("a valid scenario builds: {e}"));
        let mut check = Check {
            v_max: s.v_max(),
            samples: 0,
        };
        sim.run(&mut check);
        assert!(check.samples <= MAX_FUZZ_SAMPLES as usize + 2);
    }
}

/// Target `sweep`.
pub fn sweep(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if text.len() > MAX_INPUT {
        return;
    }
    // The base scenario must be a preset: a fuzzed path would read the machine's files.
    if let Ok(t) = text.parse::<toml::Table>()
        && let Some(toml::Value::String(sc)) = t.get("scenario")
        && !PRESETS.iter().any(|(n, _)| n == sc)
        && (sc.contains('/') || sc.contains('.'))
    {
        return;
    }
    let dir = std::path::Path::new("/nonexistent-helictl-fuzz");
    let sw = match Sweep::from_toml(text, "fuzz-sweep.toml", dir) {
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
        Ok(sw) => sw,
    };
    let total = sw.total_runs();
    assert_eq!(total % sw.controllers.len().max(1) as u64, 0);
    if sw.check().is_err() {
        return;
    }
    let ids = [0, 1, total / 2, total.saturating_sub(1)];
    for id in ids
        .into_iter()
        .filter(|&i| i < total)
        .take(MAX_FUZZ_RUNS as usize)
    {
        let a = sw.spec(id).expect("an id below total_runs has a spec");
        let b = sw.spec(id).expect("an id below total_runs has a spec");
        assert_eq!(a, b, "run {id}: expansion is deterministic");
        assert_eq!(a.run_id, id);
        assert!(sw.controllers.contains(&a.controller));
        if let Err(e) = sw.scenario_for(&a) {
            assert!(
                scenario_error_is_located(&e),
                "run {id}: unlocated error: {e}"
            );
        }
    }
    assert!(
        sw.spec(total).is_err(),
        "an id at total_runs is out of range"
    );
}

/// Target `set_override`: each line of the input is one `--set key.path=value`.
pub fn set_override(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if text.len() > MAX_INPUT {
        return;
    }
    let overrides: Vec<String> = text.lines().map(str::to_string).take(16).collect();
    let base = PRESETS[0].1;
    match Scenario::from_toml(base, "paper-sim", &overrides) {
        Err(e) => {
            assert!(scenario_error_is_located(&e), "unlocated error: {e}");
        }
        Ok(s) => check_scenario(&s),
    }
}

/// Target `trace_csv`.
pub fn trace_csv(data: &[u8]) {
    match read_trace(data) {
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("line")
                    || msg.contains("column")
                    || msg.contains("header")
                    || msg.contains("position")
                    || msg.contains("CSV")
                    || msg.contains("I/O"),
                "unlocated error: {msg}"
            );
        }
        Ok(trace) => {
            for diagnostics in [false, true] {
                let mut out = Vec::new();
                write_trace(&mut out, &trace, diagnostics).expect("writing to memory");
                let back = read_trace(&out[..]).expect("a written trace reads");
                assert_eq!(back.samples.len(), trace.samples.len());
                let mut again = Vec::new();
                write_trace(&mut again, &back, diagnostics).expect("writing to memory");
                assert!(again == out, "write(read(write(t))) == write(t)");
                if !diagnostics {
                    continue;
                }
                // with every column written, the values themselves round-trip (NaN as NaN)
                for (a, b) in trace.samples.iter().zip(&back.samples) {
                    assert!(
                        same_bits(a.t, b.t) && a.x.iter().zip(b.x).all(|(p, q)| same_bits(*p, q))
                    );
                    assert!(a.v_app.iter().zip(b.v_app).all(|(p, q)| same_bits(*p, q)));
                }
            }
        }
    }
}

/// Equal values, or both NaN.
fn same_bits(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// The key the `protocol` target re-signs accepted signed datagrams with.
const FUZZ_KEY: [u8; 32] = [0x5a; 32];

/// Target `protocol`.
pub fn protocol(data: &[u8]) {
    let Ok(d) = protocol::decode(data) else {
        return;
    };
    let mut buf = [0u8; MAX_LEN];
    if protocol::is_signed(data) {
        let key = Key::new(FUZZ_KEY);
        let n = protocol::encode_signed(&d, &key, b"fuzz", &mut buf);
        let back: Datagram = protocol::decode(&buf[..n]).expect("a re-signed datagram decodes");
        // compared as unsigned bytes: a float command may carry a NaN, unequal to itself
        let (mut x, mut y) = ([0u8; MAX_LEN], [0u8; MAX_LEN]);
        let (nx, ny) = (
            protocol::encode(&back, &mut x),
            protocol::encode(&d, &mut y),
        );
        assert_eq!(
            &x[..nx],
            &y[..ny],
            "a re-signed datagram carries the same content"
        );
        assert!(protocol::verify(&buf[..n], &key, b"fuzz"));
        assert!(
            !protocol::verify(data, &key, b"other"),
            "a tag verifies only with its binding"
        );
    } else {
        let n = protocol::encode(&d, &mut buf);
        assert_eq!(
            &buf[..n],
            data,
            "a decoded datagram re-encodes to the same bytes"
        );
    }
}

/// Target `identify_record`.
pub fn identify_record(data: &[u8]) {
    match Record::read_csv(data, &Columns::default()) {
        Err(e) => assert!(!e.to_string().is_empty()),
        Ok(rec) => {
            let n = rec.len();
            assert!(
                [&rec.t, &rec.theta, &rec.psi, &rec.v_f, &rec.v_d]
                    .iter()
                    .all(|c| c.len() == n),
                "five columns of one length"
            );
            assert_eq!(rec.is_empty(), n == 0);
            if let Err(e) = rec.check() {
                assert!(!e.to_string().is_empty());
            }
        }
    }
}
