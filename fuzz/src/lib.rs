//! The fuzz targets' invariants: `helictl_testkit::fuzz`, which the stable corpus replay
//! (`crates/cli/tests/fuzz_corpus.rs`) runs too.
pub use helictl_testkit::fuzz::*;
