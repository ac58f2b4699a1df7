//! What the paper-sim tests (`paper_sim.rs`, `paper_bounds.rs`) share: the scenario with
//! overrides, and one of its controllers run.
#![allow(dead_code)]

use helictl_scenario::Scenario;
use helictl_sim::run::{RunResult, run};

/// paper-sim with `--set` overrides `sets`, validated.
pub fn load(sets: &[&str]) -> Scenario {
    let s = Scenario::load(
        "paper-sim",
        &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
    )
    .unwrap();
    s.validate().unwrap();
    s
}

/// The run of `s`'s controller named `name`.
pub fn run_named(s: &Scenario, name: &str) -> RunResult {
    let e = s.controllers.iter().find(|c| c.name == name).unwrap();
    run(s, e, None).unwrap()
}
