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
