//! Replays the whole fuzz corpus (`fuzz/corpus/<target>/`: the seeds and every case the
//! fuzzers found) through the fuzz targets' invariants on the stable toolchain, so that CI
//! covers them without nightly. The invariants are `helictl_testkit::fuzz`, which the fuzz targets call.

use helictl_testkit::fuzz as invariants;

use std::path::Path;

/// Every file of `fuzz/corpus/<target>`, at least `min` of them.
fn replay(target: &str, min: usize, check: fn(&[u8])) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(
        files.len() >= min,
        "{target}: {} corpus files, expected at least {min}",
        files.len()
    );
    for f in &files {
        let data = std::fs::read(f).unwrap();
        let r = std::panic::catch_unwind(|| check(&data));
        assert!(r.is_ok(), "{target}: invariant broken by {}", f.display());
    }
}

/// A fuzz target's name, the fewest corpus files it must have and its invariant.
type Target = (&'static str, usize, fn(&[u8]));

/// Every fuzz target with its invariant and the fewest corpus files it must have.
const TARGETS: [Target; 6] = [
    ("scenario", 6, invariants::scenario),
    ("sweep", 2, invariants::sweep),
    ("set_override", 3, invariants::set_override),
    ("trace_csv", 4, invariants::trace_csv),
    ("protocol", 12, invariants::protocol),
    ("identify_record", 3, invariants::identify_record),
];

#[test]
fn every_corpus_file_keeps_its_target_invariant() {
    for (target, min, check) in TARGETS {
        replay(target, min, check);
    }
}

/// The corpus's regression cases are still what they were found as: the scenarios that hung
/// or overflowed before the fixes are accepted or rejected as stated.
#[test]
fn regression_cases_keep_their_outcome() {
    use helictl_scenario::Scenario;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/scenario");
    let load = |name: &str| {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        Scenario::from_toml(&text, name, &[]).unwrap()
    };
    let e = load("regression-epsilon-rounds-to-one.toml")
        .validate()
        .unwrap_err();
    assert!(e.to_string().contains("quantizer.epsilon"), "{e}");
    load("regression-logarithmic-smallest-u-min.toml")
        .validate()
        .unwrap();
    load("regression-overflowing-gain.toml").validate().unwrap();
}
