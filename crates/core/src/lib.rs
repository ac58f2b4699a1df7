#![cfg_attr(not(feature = "std"), no_std)]
//! helictl-core (work in progress)
/// Scalar type.
pub type Real = f64;
