//! Traces built sample by sample, for the tests of what reads a trace (its metrics, the
//! sweep's metric columns).

use helictl_control::trace::{Sample, Trace};
use helictl_core::Real;

/// A trace of `n` samples on `t_k = k·sample_period`, each with c = 1 and zeros elsewhere
/// until `make(k, &mut sample)` sets what the test needs.
pub fn trace_with(
    n: usize,
    sample_period: Real,
    mut make: impl FnMut(usize, &mut Sample),
) -> Trace {
    let samples = (0..n)
        .map(|k| {
            let mut s = Sample {
                t: k as Real * sample_period,
                c: 1.0,
                ..Sample::default()
            };
            make(k, &mut s);
            s
        })
        .collect();
    Trace {
        sample_period,
        samples,
    }
}

/// The summary of a completed run of controller `c` (kind `proposed`) on scenario `s` with
/// `metrics`, every count 0 and no timing: for the tests of what reads a summary (the
/// report's rows, the sweep's metric cells).
pub fn summary_of(metrics: helictl_sim::metrics::Metrics) -> helictl_sim::run::Summary {
    helictl_sim::run::Summary {
        scenario: "s".into(),
        controller: "c".into(),
        kind: "proposed".into(),
        complete: true,
        termination: helictl_sim::simulation::Termination::Completed,
        metrics,
        fixed_time_bound: None,
        controller_violations: 0,
        quantizer_switches: [0, 0],
        wall_time: 0.0,
        steps_per_second: 0.0,
        real_time_factor: 0.0,
        rhs_evals: 0,
        supervisor: None,
    }
}
