//! Parameter validation errors shared by every constructor of the crate.

use crate::Real;

/// A parameter rejected by a constructor. Every variant names the offending field (its name in
/// the scenario format of SPEC §9, relative to its section), the value and what is valid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A value outside its valid range.
    #[error("{field} = {value} is out of range: must be {valid}")]
    OutOfRange {
        /// Field name, e.g. `epsilon`.
        field: &'static str,
        /// The rejected value.
        value: Real,
        /// The valid range in words, e.g. `in (0, 1)`.
        valid: &'static str,
    },
    /// A NaN or infinite value.
    #[error("{field} = {value} is not a finite number")]
    NonFinite {
        /// Field name.
        field: &'static str,
        /// The rejected value.
        value: Real,
    },
    /// A count (nodes, levels, steps) outside its valid range.
    #[error("{field} = {value} is out of range: must be {valid}")]
    BadCount {
        /// Field name, e.g. `nodes`.
        field: &'static str,
        /// The rejected count.
        value: usize,
        /// The valid range in words.
        valid: &'static str,
    },
    /// Two parameters that are each valid but contradict each other.
    #[error("{field} = {value} conflicts with {other} = {other_value}: {requirement}")]
    Conflict {
        /// The first field.
        field: &'static str,
        /// Its value.
        value: Real,
        /// The second field.
        other: &'static str,
        /// Its value.
        other_value: Real,
        /// The rule that links them, e.g. `rho_c >= constraint.rho is required (Eq. 31)`.
        requirement: &'static str,
    },
}

impl ParamError {
    /// The field this error is about.
    pub fn field(&self) -> &'static str {
        match self {
            ParamError::OutOfRange { field, .. }
            | ParamError::NonFinite { field, .. }
            | ParamError::BadCount { field, .. }
            | ParamError::Conflict { field, .. } => field,
        }
    }
}

/// Checks that `value` is finite.
pub(crate) fn finite(field: &'static str, value: Real) -> Result<Real, ParamError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParamError::NonFinite { field, value })
    }
}

/// Checks that `value` is finite and `> 0`.
pub(crate) fn positive(field: &'static str, value: Real) -> Result<Real, ParamError> {
    finite(field, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError::OutOfRange {
            field,
            value,
            valid: "> 0",
        })
    }
}

/// Checks that `value` is finite and `>= 0`.
pub(crate) fn non_negative(field: &'static str, value: Real) -> Result<Real, ParamError> {
    finite(field, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError::OutOfRange {
            field,
            value,
            valid: ">= 0",
        })
    }
}
