//! The interface a helicopter implements for `helictl fly` (ros2_control's hardware
//! component, reduced to what this rig needs): open and arm, read a sample, write two
//! voltages, stop safely.
//!
//! A rig paces the loop in one of two ways, as real hardware does:
//! - [`Pacing::Rig`]: the rig's own clock sets the pace; [`Rig::read`] blocks until the next
//!   sample (a hardware-timed DAQ task, the UDP rig);
//! - [`Pacing::Host`]: the runtime waits for each deadline on the monotonic clock (see
//!   [`crate::clock::Pacer`]) and then reads the rig's present state (a card read on demand,
//!   the in-process simulated rig).
//!
//! A Quanser HIL card is [`crate::quanser::QuanserRig`] (`--rig quanser://CARD_TYPE/ID`,
//! docs/quanser.md): rig-paced on a hardware-timed encoder task by default, host-paced on
//! request.

use helictl_control::sensor::EncoderMount;
use helictl_core::Real;

/// Who sets the pace of the loop (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// The rig's clock: `read` blocks until the next sample.
    Rig,
    /// The runtime's absolute deadlines on the monotonic clock.
    Host,
}

/// What a rig reports about itself when opened.
#[derive(Debug, Clone, PartialEq)]
pub struct RigInfo {
    /// A name for logs and summaries (`sim`, `udp://127.0.0.1:9000`, …).
    pub name: String,
    /// Who sets the pace.
    pub pacing: Pacing,
    /// The sample period (s).
    pub sample_period: Real,
    /// Encoder resolution (counts per revolution) of `[θ, ψ]`.
    pub counts_per_rev: [u32; 2],
    /// Whether [`Rig::write`] reads [`Actuation::levels`] (a rig on the level channel);
    /// otherwise the loop does not compute them.
    pub takes_levels: bool,
}

impl RigInfo {
    /// A rig `name` that takes voltages (not the quantizer's levels), paced by `pacing`,
    /// sampling every `sample_period` seconds with encoders of `counts_per_rev`.
    pub fn of_voltages(
        name: String,
        pacing: Pacing,
        sample_period: Real,
        counts_per_rev: [u32; 2],
    ) -> Self {
        RigInfo {
            name,
            pacing,
            sample_period,
            counts_per_rev,
            takes_levels: false,
        }
    }
}

/// One sample read from a rig.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Sample index k on the rig's clock (`t_k = k·Ts` since the session began). For a
    /// host-paced rig it is the runtime's deadline index, passed to [`Rig::read`].
    pub sample: u64,
    /// Encoder counts `[θ, ψ]`.
    pub counts: [i64; 2],
    /// When the sample reached the runtime (ns of the monotonic clock).
    pub received_ns: u64,
    /// The voltages the rig reports it held over the last period, if it reports them.
    pub applied: Option<[Real; 2]>,
    /// The rig's watchdog expired (its outputs are at 0 V).
    pub watchdog: bool,
}

/// What the loop has a rig apply over the next period (SPEC §2's output of the actuator
/// chain).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// The voltages `[V_f, V_d]` (V).
    pub volts: [Real; 2],
    /// The quantizer's level index of each voltage (`None` where it is not a level: no
    /// quantizer, or a voltage the final clamp moved).
    pub levels: [Option<i64>; 2],
}

/// Why a rig call failed.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// No sample arrived in time (a lost measurement; the loop counts it and goes on).
    #[error("no sample within {0} ms")]
    Timeout(u64),
    /// The rig refused the session or its terms.
    #[error("{0}")]
    Refused(String),
    /// An I/O error talking to the rig.
    /// (The OS error is in the message, not a source: printed once.)
    #[error("rig I/O: {0}")]
    Io(std::io::Error),
    /// The rig failed (a simulated plant diverged, hardware fault).
    #[error("{0}")]
    Failed(String),
}

impl From<std::io::Error> for RigError {
    fn from(e: std::io::Error) -> Self {
        RigError::Io(e)
    }
}

/// A helicopter (see the module docs). Calls come from the real-time loop: `read` and
/// `write` should not allocate.
pub trait Rig {
    /// Opens the rig (handshake, hardware set-up) and reports its terms; outputs at 0 V,
    /// disarmed.
    fn open(&mut self) -> Result<RigInfo, RigError>;
    /// Arms the outputs (the runtime has commanded 0 V first).
    fn arm(&mut self) -> Result<(), RigError>;
    /// Reads one sample. A rig-paced rig blocks until its next sample; a host-paced one
    /// returns its present state as sample `deadline` (the runtime's deadline index).
    fn read(&mut self, deadline: u64) -> Result<Reading, RigError>;
    /// Writes the actuator values for the period that starts now, answering sample
    /// `answers`: the voltages a local card writes, or, for a rig that takes the
    /// quantizer's levels, their indices (a rig over the network encodes them as its
    /// channel agreed).
    fn write(&mut self, answers: u64, out: &Actuation) -> Result<(), RigError>;
    /// Drives the outputs to 0 V and releases the rig. Called however the run ends.
    fn stop(&mut self) -> Result<(), RigError>;
    /// Measurements that never arrived so far (not those that came late or out of order);
    /// 0 for a local rig. Called every sample: must not allocate.
    fn measurements_lost(&self) -> u64 {
        0
    }
    /// Network counters, for rigs behind a network (`None` for a local rig).
    fn network(&self) -> Option<crate::net::NetStats> {
        None
    }
    /// How the rig's encoders are mounted, if its counts do not start at angle 0 (a card
    /// zeroed where the helicopter rests): the runtime mounts the encoder model with it
    /// after [`open`](Rig::open). `None` (the simulated and UDP rigs): counts of the
    /// scenario's encoder from angle 0.
    fn encoder_mount(&self) -> Option<EncoderMount> {
        None
    }
}
