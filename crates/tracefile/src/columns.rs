//! What the CSV and Parquet readers share: finding the [`TRACE_HEADER`] columns in a file's
//! own order, a [`Sample`] from its [`Sample::columns`] values, and the sample period of
//! what was read.

use helictl_control::trace::{COLUMNS, Sample, TRACE_HEADER};
use helictl_core::Real;

/// The position of every [`TRACE_HEADER`] column as `find` reports it, or the names of
/// those it does not find, in header order.
pub(crate) fn trace_columns(
    find: impl Fn(&str) -> Option<usize>,
) -> Result<[usize; TRACE_HEADER.len()], Vec<String>> {
    let mut missing = Vec::new();
    let mut idx = [0usize; TRACE_HEADER.len()];
    for (slot, name) in idx.iter_mut().zip(TRACE_HEADER) {
        match find(name) {
            Some(i) => *slot = i,
            None => missing.push(name.to_string()),
        }
    }
    if missing.is_empty() {
        Ok(idx)
    } else {
        Err(missing)
    }
}

/// The sample whose [`Sample::columns`] are `v`.
pub(crate) fn sample_from_columns(v: [Real; COLUMNS]) -> Sample {
    Sample {
        t: v[0],
        x: [v[1], v[2], v[3], v[4]],
        qd: [v[5], v[6]],
        z1: [v[7], v[8]],
        c: v[9],
        u_cmd: [v[10], v[11]],
        v_app: [v[12], v[13]],
        theta_hat_norm: v[14],
        delta_hat: v[15],
    }
}

/// `t[1] − t[0]`, or 0 for fewer than two samples.
pub(crate) fn sample_period(samples: &[Sample]) -> Real {
    match samples {
        [a, b, ..] => b.t - a.t,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_from_its_columns_has_those_columns() {
        let v: [Real; COLUMNS] = core::array::from_fn(|k| k as Real + 0.5);
        assert_eq!(sample_from_columns(v).columns(), v);
    }

    #[test]
    fn missing_columns_are_named_in_header_order() {
        let idx = trace_columns(|n| TRACE_HEADER.iter().rposition(|h| *h == n)).unwrap();
        assert_eq!(idx, core::array::from_fn(|k| k));
        let missing = trace_columns(|n| (n != "psi" && n != "t").then_some(0)).unwrap_err();
        assert_eq!(missing, ["t", "psi"]);
    }
}
