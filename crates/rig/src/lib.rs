//! # helictl-rig
//!
//! Runs a helictl controller against a helicopter in real time (`helictl fly`) and
//! simulates one on a UDP port (`helictl rig serve`).
//!
//! - [`rig`]: the [`rig::Rig`] trait a user implements for their hardware, and its pacing
//!   modes;
//! - [`runtime`]: the real-time loop, driving the same [`helictl_control::path::ControlPath`]
//!   (sensor model, controller of Eq. 30 and 37–39 or a baseline, actuator chain of Eq. 8)
//!   as the offline simulation;
//! - [`supervisor`]: voltage clamp, slew limit, trips, the ramp to 0 V;
//! - [`protocol`]: the UDP wire protocol (`docs/protocol.md`), [`udp`] its controller end
//!   and [`server`] the virtual rig;
//! - [`quanser`]: a Quanser HIL card through the SDK's `libhil.so`, loaded at run time;
//! - [`sim_rig`]: the in-process simulated rig; [`plant`]: the simulated helicopter with its
//!   end stops; [`faults`]: seeded network faults;
//! - [`clock`]: absolute-deadline pacing; [`signals`], [`realtime`]: shutdown on signals,
//!   SCHED_FIFO and locked memory.
#![warn(missing_docs)]

pub mod clock;
pub mod faults;
pub mod keyfile;
pub mod net;
pub mod plant;
pub mod protocol;
pub mod quanser;
pub mod realtime;
pub mod rig;
pub mod runtime;
pub mod server;
pub mod signals;
pub mod sim_rig;
pub mod supervisor;
pub mod udp;
