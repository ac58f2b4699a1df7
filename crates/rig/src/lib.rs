//! # helictl-rig
//!
//! Runs a helictl controller against a helicopter in real time.
#![warn(missing_docs)]
