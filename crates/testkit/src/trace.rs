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

/// Sample `k` (of a 1 kHz trace) whose numbers try a file format's round trip: a product
/// near the smallest normal, −0.0, thirds, a voltage at the limit, a diagnostic one ulp
/// above 1 and another that grows with `k`.
pub fn awkward_sample(k: usize) -> Sample {
    let t = k as Real * 1e-3;
    Sample {
        t,
        x: [0.1 * t.sin(), 1e-300 * t, -t, 3.0 / (k as Real + 1.0)],
        qd: [0.2, -0.1],
        z1: [1e-17 * k as Real, -0.0],
        c: 0.02,
        u_cmd: [4.6e3, -1.0 / 3.0],
        v_app: [24.0, -0.8],
        theta_hat_norm: 0.5 + k as Real,
        delta_hat: f64::from_bits(0x3ff0_0000_0000_0001),
    }
}
