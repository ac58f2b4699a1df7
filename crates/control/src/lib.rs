//! # helictl-control
//!
//! The control path every helictl driver shares (SPEC §6 steps 1–3), and what it needs to
//! close a loop: the sensor model ([`sensor`]), the reference dither ([`excitation`]), the
//! controller and actuator chain ([`path`]), the simulated true plant with its scale
//! factors and disturbances ([`uncertainty`], SPEC §7), the integrators restarted at every
//! sample ([`integrate`]), the trace row ([`trace`]) and how a run ends ([`ending`]).
//!
//! The offline loop, the real-time rig, the Python and C bindings all drive this crate; it
//! links no file-format, plotting or thread-pool crate.
#![warn(missing_docs)]

pub mod ending;
pub mod excitation;
pub mod integrate;
pub mod path;
pub mod sensor;
pub mod trace;
pub mod uncertainty;
