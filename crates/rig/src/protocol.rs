//! The wire protocol between a controller (`helictl fly`) and a rig (`helictl rig serve`,
//! or any board that speaks it): fixed-layout little-endian UDP datagrams, specified in
//! `docs/protocol.md`.
//!
//! Every datagram is a 28-byte header, a payload whose length is fixed by the kind, and a
//! CRC-32 (IEEE, as zlib's) of everything before it:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `HLCT` |
//! | 4 | 1 | version (1) |
//! | 5 | 1 | kind |
//! | 6 | 2 | flags (0) |
//! | 8 | 4 | session id (0 in a hello) |
//! | 12 | 4 | sequence number, per sender and session, strictly increasing |
//! | 16 | 4 | the sequence number being answered (0: none) |
//! | 20 | 8 | send time, ns of the sender's monotonic clock |
//! | 28 | n | payload |
//! | 28 + n | 4 | CRC-32 |
//!
//! [`decode`] accepts exactly the datagrams [`encode`] produces: a datagram of the wrong
//! length, magic, version, kind or CRC, with a non-zero reserved byte or a non-finite
//! number, is an error and is never applied. Decoding and encoding allocate nothing.

use helictl_core::Real;
use helictl_core::quantizer::{QuantizerKind, QuantizerParams};

/// The first four bytes of every datagram.
pub const MAGIC: [u8; 4] = *b"HLCT";
/// The protocol version this code speaks.
pub const VERSION: u8 = 1;
/// Header length (bytes).
pub const HEADER_LEN: usize = 28;
/// CRC length (bytes).
pub const CRC_LEN: usize = 4;
/// Length of the authentication tag of a signed datagram (bytes): HMAC-SHA256 truncated.
pub const TAG_LEN: usize = 16;
/// Header flag: the payload is followed by an authentication tag.
pub const FLAG_SIGNED: u16 = 1;
/// The longest datagram (a signed hello or ack).
pub const MAX_LEN: usize = HEADER_LEN + 64 + TAG_LEN + CRC_LEN;
/// IPv4 + UDP header bytes added to every datagram on the wire, for the on-wire rates.
pub const UDP_IPV4_OVERHEAD: usize = 28;

/// How commands carry the actuator values (agreed in the handshake).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// Two f64 voltages (16 payload bytes).
    Float,
    /// The quantizer's signed level index per channel, i16 (4 payload bytes); the rig maps
    /// it back with the agreed quantizer parameters.
    Levels,
}

impl Encoding {
    fn code(self) -> u8 {
        match self {
            Encoding::Float => 0,
            Encoding::Levels => 1,
        }
    }
    fn from_code(c: u8) -> Option<Self> {
        match c {
            0 => Some(Encoding::Float),
            1 => Some(Encoding::Levels),
            _ => None,
        }
    }
    /// The scenario/command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Float => "float",
            Encoding::Levels => "levels",
        }
    }
}

fn quantizer_code(k: QuantizerKind) -> u8 {
    match k {
        QuantizerKind::Hysteresis => 0,
        QuantizerKind::HysteresisLiteral => 1,
        QuantizerKind::Logarithmic => 2,
        QuantizerKind::Uniform => 3,
        QuantizerKind::None => 4,
    }
}

fn quantizer_from_code(c: u8) -> Option<QuantizerKind> {
    Some(match c {
        0 => QuantizerKind::Hysteresis,
        1 => QuantizerKind::HysteresisLiteral,
        2 => QuantizerKind::Logarithmic,
        3 => QuantizerKind::Uniform,
        4 => QuantizerKind::None,
        _ => return None,
    })
}

/// The datagram header (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// Session id agreed in the handshake (0 in a hello).
    pub session: u32,
    /// The sender's sequence number.
    pub seq: u32,
    /// The sequence number of the peer's datagram this one answers (0: none).
    pub answers: u32,
    /// Send time, ns of the sender's monotonic clock.
    pub send_time_ns: u64,
}

/// Controller → rig: opens a session and proposes its terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hello {
    /// Sample period (ns) the controller expects.
    pub sample_period_ns: u32,
    /// Actuator encoding of the commands.
    pub encoding: Encoding,
    /// The quantizer whose level indices a level channel carries.
    pub quantizer: QuantizerParams,
    /// The controller's voltage limits (V).
    pub v_max: [Real; 2],
    /// The encoder resolution the controller's model assumes (counts per revolution).
    pub counts_per_rev: [u32; 2],
    /// The controller's random nonce.
    pub nonce: u64,
}

/// Whether the rig accepted a hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AckStatus {
    /// Session open; measurements follow.
    Accepted,
    /// Another controller holds the rig.
    Busy,
    /// The proposed terms do not fit the rig; the ack carries the rig's own.
    Rejected,
    /// The rig requires signed datagrams (it has a key) and the hello was not signed.
    KeyRequired,
    /// The hello was signed but the rig has no key.
    NoKey,
    /// The hello's tag does not verify with the rig's key (the keys differ).
    BadKey,
}

/// Rig → controller: the answer to a hello, with the terms in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ack {
    /// Accepted, busy or rejected.
    pub status: AckStatus,
    /// The sample period (ns) of the rig's clock.
    pub sample_period_ns: u32,
    /// The agreed encoding.
    pub encoding: Encoding,
    /// The agreed quantizer.
    pub quantizer: QuantizerParams,
    /// The rig's voltage limits (V).
    pub v_max: [Real; 2],
    /// The rig's encoder resolution (counts per revolution).
    pub counts_per_rev: [u32; 2],
    /// The rig's random nonce.
    pub nonce: u64,
}

/// Rig status bits carried by every measurement.
pub mod status {
    /// The rig is armed: it applies commands.
    pub const ARMED: u8 = 1;
    /// The watchdog expired: outputs are at 0 V until a new handshake.
    pub const WATCHDOG: u8 = 2;
    /// The pitch axis rests on an end stop.
    pub const END_STOP: u8 = 4;
    /// Every defined bit.
    pub const ALL: u8 = ARMED | WATCHDOG | END_STOP;
}

/// Rig → controller, every sample period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The rig's sample index since the session began.
    pub sample: u64,
    /// Encoder counts `[θ, ψ]`.
    pub counts: [i32; 2],
    /// The voltages the rig held over the period that ended at this sample (V).
    pub applied: [Real; 2],
    /// [`status`] bits.
    pub status: u8,
    /// Round trip of the last command applied: its arrival minus the send time of the
    /// measurement it answered, on the rig's clock (ns, saturated).
    pub last_rtt_ns: u32,
    /// Commands so far that arrived after the next sample had been sent (late).
    pub late: u32,
    /// Datagrams so far the rig dropped (malformed, stale, foreign, unarmed).
    pub rejected: u32,
}

/// Controller → rig: the actuator values for the current period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Voltages (V).
    Float([Real; 2]),
    /// Signed quantizer level indices.
    Levels([i16; 2]),
}

/// A datagram's payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Body {
    /// See [`Hello`].
    Hello(Hello),
    /// See [`Ack`].
    Ack(Ack),
    /// See [`Measurement`].
    Measurement(Measurement),
    /// See [`Command`].
    Command(Command),
    /// Controller → rig: the session ends (outputs to 0 V, disarmed).
    Bye,
}

/// A whole datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datagram {
    /// Its header.
    pub header: Header,
    /// Its payload.
    pub body: Body,
}

/// Why bytes are not a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than a header and a CRC.
    #[error("datagram of {0} bytes is shorter than the 32-byte minimum")]
    TooShort(usize),
    /// Not `HLCT`.
    #[error("bad magic")]
    BadMagic,
    /// Another protocol version.
    #[error("protocol version {0}, expected 1")]
    BadVersion(u8),
    /// An undefined kind.
    #[error("unknown kind {0}")]
    UnknownKind(u8),
    /// The length does not match the kind.
    #[error("kind {kind} needs {expected} bytes, got {got}")]
    BadLength {
        /// The kind byte.
        kind: u8,
        /// Its length.
        expected: usize,
        /// The datagram's length.
        got: usize,
    },
    /// CRC mismatch.
    #[error("CRC mismatch")]
    BadCrc,
    /// A reserved byte or flag is not zero, or an enumerated byte is undefined.
    #[error("invalid field `{0}`")]
    BadField(&'static str),
    /// A NaN or infinite number.
    #[error("non-finite `{0}`")]
    NonFinite(&'static str),
}

const KIND_HELLO: u8 = 1;
const KIND_ACK: u8 = 2;
const KIND_MEASUREMENT: u8 = 3;
const KIND_COMMAND_FLOAT: u8 = 4;
const KIND_COMMAND_LEVELS: u8 = 5;
const KIND_BYE: u8 = 6;

fn payload_len(kind: u8) -> Option<usize> {
    Some(match kind {
        KIND_HELLO | KIND_ACK => 64,
        KIND_MEASUREMENT => 48,
        KIND_COMMAND_FLOAT => 16,
        KIND_COMMAND_LEVELS => 4,
        KIND_BYE => 0,
        _ => return None,
    })
}

impl Body {
    fn kind(&self) -> u8 {
        match self {
            Body::Hello(_) => KIND_HELLO,
            Body::Ack(_) => KIND_ACK,
            Body::Measurement(_) => KIND_MEASUREMENT,
            Body::Command(Command::Float(_)) => KIND_COMMAND_FLOAT,
            Body::Command(Command::Levels(_)) => KIND_COMMAND_LEVELS,
            Body::Bye => KIND_BYE,
        }
    }
    /// Payload bytes of this body.
    pub fn payload_len(&self) -> usize {
        payload_len(self.kind()).unwrap_or(0)
    }
}

/// Bytes of a whole unsigned datagram carrying `body` (signed: [`TAG_LEN`] more).
pub fn datagram_len(body: &Body) -> usize {
    HEADER_LEN + body.payload_len() + CRC_LEN
}

/// A shared secret of 32 bytes for signed datagrams. Its `Debug` form hides it: a key never
/// appears in logs, traces or summaries.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Key(..)")
    }
}

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

impl Key {
    /// A key of these bytes.
    pub fn new(bytes: [u8; 32]) -> Self {
        Key(bytes)
    }

    fn mac(&self, parts: &[&[u8]]) -> HmacSha256 {
        use hmac::{KeyInit, Mac};
        let mut m = HmacSha256::new_from_slice(&self.0).expect("HMAC takes keys of any length");
        for p in parts {
            m.update(p);
        }
        m
    }

    /// HMAC-SHA256 of the concatenated `parts`, truncated to [`TAG_LEN`] bytes.
    pub fn tag(&self, parts: &[&[u8]]) -> [u8; TAG_LEN] {
        use hmac::Mac;
        let full = self.mac(parts).finalize().into_bytes();
        let mut t = [0; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// Whether `tag` is the truncated HMAC of `parts` (constant-time comparison).
    pub fn verify(&self, parts: &[&[u8]], tag: &[u8]) -> bool {
        use hmac::Mac;
        tag.len() == TAG_LEN && self.mac(parts).verify_truncated_left(tag).is_ok()
    }

    /// The key of one session: HMAC-SHA256(key, "helictl session" ‖ controller nonce ‖ rig
    /// nonce ‖ session id), so that no datagram of one session verifies in another.
    pub fn session(&self, controller_nonce: u64, rig_nonce: u64, session: u32) -> Key {
        use hmac::Mac;
        let full = self
            .mac(&[
                b"helictl session",
                &controller_nonce.to_le_bytes(),
                &rig_nonce.to_le_bytes(),
                &session.to_le_bytes(),
            ])
            .finalize()
            .into_bytes();
        let mut k = [0; 32];
        k.copy_from_slice(&full);
        Key(k)
    }
}

struct Writer<'a> {
    buf: &'a mut [u8; MAX_LEN],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: Real) {
        self.bytes(&v.to_le_bytes());
    }
    fn quantizer(&mut self, q: &QuantizerParams) {
        self.f64(q.u_min);
        self.f64(q.epsilon);
        self.f64(q.step);
    }
}

/// Writes `d`, unsigned, into `buf` and returns its length.
pub fn encode(d: &Datagram, buf: &mut [u8; MAX_LEN]) -> usize {
    encode_frame(d, None, buf)
}

/// Writes `d` signed with `key` into `buf` and returns its length: the tag is
/// HMAC-SHA256(key, header ‖ payload ‖ `bind`) truncated to [`TAG_LEN`] bytes, written
/// after the payload, and the CRC covers it too. `bind` ties a datagram to context the
/// receiver knows (an ack to the hello's nonce) without sending it.
pub fn encode_signed(d: &Datagram, key: &Key, bind: &[u8], buf: &mut [u8; MAX_LEN]) -> usize {
    let n = encode_frame(d, Some(&[0; TAG_LEN]), buf);
    let signed = n - TAG_LEN - CRC_LEN;
    let tag = key.tag(&[&buf[..signed], bind]);
    buf[signed..signed + TAG_LEN].copy_from_slice(&tag);
    let crc = crc32fast::hash(&buf[..n - CRC_LEN]);
    buf[n - CRC_LEN..n].copy_from_slice(&crc.to_le_bytes());
    n
}

/// Whether `bytes` (a datagram [`decode`] accepted) is signed.
pub fn is_signed(bytes: &[u8]) -> bool {
    bytes.len() >= 8 && u16::from_le_bytes([bytes[6], bytes[7]]) & FLAG_SIGNED != 0
}

/// Whether the tag of `bytes` (a signed datagram [`decode`] accepted) verifies with `key`
/// and `bind`, compared in constant time.
pub fn verify(bytes: &[u8], key: &Key, bind: &[u8]) -> bool {
    if !is_signed(bytes) || bytes.len() < HEADER_LEN + TAG_LEN + CRC_LEN {
        return false;
    }
    let signed = bytes.len() - TAG_LEN - CRC_LEN;
    key.verify(&[&bytes[..signed], bind], &bytes[signed..signed + TAG_LEN])
}

fn encode_frame(d: &Datagram, tag: Option<&[u8; TAG_LEN]>, buf: &mut [u8; MAX_LEN]) -> usize {
    let mut w = Writer { buf, at: 0 };
    w.bytes(&MAGIC);
    w.u8(VERSION);
    w.u8(d.body.kind());
    w.u16(if tag.is_some() { FLAG_SIGNED } else { 0 });
    w.u32(d.header.session);
    w.u32(d.header.seq);
    w.u32(d.header.answers);
    w.u64(d.header.send_time_ns);
    match &d.body {
        Body::Hello(h) => {
            w.u32(h.sample_period_ns);
            w.u8(h.encoding.code());
            w.u8(quantizer_code(h.quantizer.kind));
            w.u16(0);
            w.quantizer(&h.quantizer);
            w.f64(h.v_max[0]);
            w.f64(h.v_max[1]);
            w.u32(h.counts_per_rev[0]);
            w.u32(h.counts_per_rev[1]);
            w.u64(h.nonce);
        }
        Body::Ack(a) => {
            w.u8(match a.status {
                AckStatus::Accepted => 0,
                AckStatus::Busy => 1,
                AckStatus::Rejected => 2,
                AckStatus::KeyRequired => 3,
                AckStatus::NoKey => 4,
                AckStatus::BadKey => 5,
            });
            w.u8(a.encoding.code());
            w.u8(quantizer_code(a.quantizer.kind));
            w.u8(0);
            w.u32(a.sample_period_ns);
            w.u32(a.counts_per_rev[0]);
            w.u32(a.counts_per_rev[1]);
            w.quantizer(&a.quantizer);
            w.f64(a.v_max[0]);
            w.f64(a.v_max[1]);
            w.u64(a.nonce);
        }
        Body::Measurement(m) => {
            w.u64(m.sample);
            w.i32(m.counts[0]);
            w.i32(m.counts[1]);
            w.f64(m.applied[0]);
            w.f64(m.applied[1]);
            w.u8(m.status);
            w.bytes(&[0; 3]);
            w.u32(m.last_rtt_ns);
            w.u32(m.late);
            w.u32(m.rejected);
        }
        Body::Command(Command::Float(v)) => {
            w.f64(v[0]);
            w.f64(v[1]);
        }
        Body::Command(Command::Levels(n)) => {
            w.i16(n[0]);
            w.i16(n[1]);
        }
        Body::Bye => {}
    }
    if let Some(t) = tag {
        w.bytes(t);
    }
    let crc = crc32fast::hash(&w.buf[..w.at]);
    w.u32(crc);
    w.at
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0; N];
        b.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        b
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self, field: &'static str) -> Result<Real, DecodeError> {
        let v = Real::from_le_bytes(self.take());
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DecodeError::NonFinite(field))
        }
    }
    fn zero(&mut self, n: usize, field: &'static str) -> Result<(), DecodeError> {
        if self.buf[self.at..self.at + n].iter().any(|&b| b != 0) {
            return Err(DecodeError::BadField(field));
        }
        self.at += n;
        Ok(())
    }
    fn quantizer(&mut self, kind: u8) -> Result<QuantizerParams, DecodeError> {
        let kind = quantizer_from_code(kind).ok_or(DecodeError::BadField("quantizer kind"))?;
        Ok(QuantizerParams {
            kind,
            u_min: self.f64("u_min")?,
            epsilon: self.f64("epsilon")?,
            step: self.f64("step")?,
        })
    }
    fn encoding(&mut self) -> Result<Encoding, DecodeError> {
        Encoding::from_code(self.u8()).ok_or(DecodeError::BadField("encoding"))
    }
}

/// Checks a datagram's framing (see the module docs): length, magic, version, flags, the
/// length its kind and signature call for, and the CRC. Returns its kind.
fn check_frame(bytes: &[u8]) -> Result<u8, DecodeError> {
    if bytes.len() < HEADER_LEN + CRC_LEN {
        return Err(DecodeError::TooShort(bytes.len()));
    }
    if bytes[0..4] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    if bytes[4] != VERSION {
        return Err(DecodeError::BadVersion(bytes[4]));
    }
    let kind = bytes[5];
    let flags = u16::from_le_bytes([bytes[6], bytes[7]]);
    if flags & !FLAG_SIGNED != 0 {
        return Err(DecodeError::BadField("flags"));
    }
    let tag_len = if flags & FLAG_SIGNED != 0 { TAG_LEN } else { 0 };
    let expected =
        HEADER_LEN + payload_len(kind).ok_or(DecodeError::UnknownKind(kind))? + tag_len + CRC_LEN;
    if bytes.len() != expected {
        return Err(DecodeError::BadLength {
            kind,
            expected,
            got: bytes.len(),
        });
    }
    let body_end = expected - CRC_LEN;
    let crc = u32::from_le_bytes([
        bytes[body_end],
        bytes[body_end + 1],
        bytes[body_end + 2],
        bytes[body_end + 3],
    ]);
    if crc32fast::hash(&bytes[..body_end]) != crc {
        return Err(DecodeError::BadCrc);
    }
    Ok(kind)
}

impl Reader<'_> {
    /// The payload of a `Hello`.
    fn hello(&mut self) -> Result<Hello, DecodeError> {
        let r = self;
        let sample_period_ns = r.u32();
        let encoding = r.encoding()?;
        let qk = r.u8();
        r.zero(2, "reserved")?;
        let quantizer = r.quantizer(qk)?;
        let v_max = [r.f64("v_max")?, r.f64("v_max")?];
        let counts_per_rev = [r.u32(), r.u32()];
        Ok(Hello {
            sample_period_ns,
            encoding,
            quantizer,
            v_max,
            counts_per_rev,
            nonce: r.u64(),
        })
    }

    /// The payload of an `Ack`.
    fn ack(&mut self) -> Result<Ack, DecodeError> {
        let r = self;
        let status = match r.u8() {
            0 => AckStatus::Accepted,
            1 => AckStatus::Busy,
            2 => AckStatus::Rejected,
            3 => AckStatus::KeyRequired,
            4 => AckStatus::NoKey,
            5 => AckStatus::BadKey,
            _ => return Err(DecodeError::BadField("status")),
        };
        let encoding = r.encoding()?;
        let qk = r.u8();
        r.zero(1, "reserved")?;
        let sample_period_ns = r.u32();
        let counts_per_rev = [r.u32(), r.u32()];
        let quantizer = r.quantizer(qk)?;
        let v_max = [r.f64("v_max")?, r.f64("v_max")?];
        Ok(Ack {
            status,
            sample_period_ns,
            encoding,
            quantizer,
            v_max,
            counts_per_rev,
            nonce: r.u64(),
        })
    }

    /// The payload of a `Measurement`.
    fn measurement(&mut self) -> Result<Measurement, DecodeError> {
        let r = self;
        let sample = r.u64();
        let counts = [r.i32(), r.i32()];
        let applied = [r.f64("applied")?, r.f64("applied")?];
        let st = r.u8();
        if st & !status::ALL != 0 {
            return Err(DecodeError::BadField("status"));
        }
        r.zero(3, "reserved")?;
        Ok(Measurement {
            sample,
            counts,
            applied,
            status: st,
            last_rtt_ns: r.u32(),
            late: r.u32(),
            rejected: r.u32(),
        })
    }
}

/// Parses one datagram (see the module docs for what is refused).
pub fn decode(bytes: &[u8]) -> Result<Datagram, DecodeError> {
    let kind = check_frame(bytes)?;
    let mut r = Reader { buf: bytes, at: 8 };
    let header = Header {
        session: r.u32(),
        seq: r.u32(),
        answers: r.u32(),
        send_time_ns: r.u64(),
    };
    let body = match kind {
        KIND_HELLO => Body::Hello(r.hello()?),
        KIND_ACK => Body::Ack(r.ack()?),
        KIND_MEASUREMENT => Body::Measurement(r.measurement()?),
        KIND_COMMAND_FLOAT => Body::Command(Command::Float([r.f64("voltage")?, r.f64("voltage")?])),
        KIND_COMMAND_LEVELS => Body::Command(Command::Levels([r.i16(), r.i16()])),
        _ => Body::Bye,
    };
    Ok(Datagram { header, body })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn header() -> impl Strategy<Value = Header> {
        (any::<u32>(), any::<u32>(), any::<u32>(), any::<u64>()).prop_map(
            |(session, seq, answers, send_time_ns)| Header {
                session,
                seq,
                answers,
                send_time_ns,
            },
        )
    }

    fn finite() -> impl Strategy<Value = f64> {
        prop_oneof![-1e6f64..1e6, Just(0.0), Just(-0.0), Just(f64::MAX)]
    }

    fn quantizer() -> impl Strategy<Value = QuantizerParams> {
        (0u8..5, finite(), finite(), finite()).prop_map(|(k, u_min, epsilon, step)| {
            QuantizerParams {
                kind: quantizer_from_code(k).unwrap(),
                u_min,
                epsilon,
                step,
            }
        })
    }

    fn body() -> impl Strategy<Value = Body> {
        let enc = prop_oneof![Just(Encoding::Float), Just(Encoding::Levels)];
        prop_oneof![
            (
                any::<u32>(),
                enc.clone(),
                quantizer(),
                [finite(), finite()],
                any::<[u32; 2]>(),
                any::<u64>()
            )
                .prop_map(
                    |(sample_period_ns, encoding, quantizer, v_max, counts_per_rev, nonce)| {
                        Body::Hello(Hello {
                            sample_period_ns,
                            encoding,
                            quantizer,
                            v_max,
                            counts_per_rev,
                            nonce,
                        })
                    }
                ),
            (
                0u8..3,
                any::<u32>(),
                enc,
                quantizer(),
                [finite(), finite()],
                any::<[u32; 2]>(),
                any::<u64>()
            )
                .prop_map(
                    |(s, sample_period_ns, encoding, quantizer, v_max, counts_per_rev, nonce)| {
                        let status = [
                            AckStatus::Accepted,
                            AckStatus::Busy,
                            AckStatus::Rejected,
                            AckStatus::KeyRequired,
                            AckStatus::NoKey,
                            AckStatus::BadKey,
                        ][s as usize];
                        Body::Ack(Ack {
                            status,
                            sample_period_ns,
                            encoding,
                            quantizer,
                            v_max,
                            counts_per_rev,
                            nonce,
                        })
                    }
                ),
            (
                any::<u64>(),
                any::<[i32; 2]>(),
                [finite(), finite()],
                0u8..8,
                any::<u32>(),
                any::<u32>(),
                any::<u32>()
            )
                .prop_map(
                    |(sample, counts, applied, status, last_rtt_ns, late, rejected)| {
                        Body::Measurement(Measurement {
                            sample,
                            counts,
                            applied,
                            status,
                            last_rtt_ns,
                            late,
                            rejected,
                        })
                    }
                ),
            [finite(), finite()].prop_map(|v| Body::Command(Command::Float(v))),
            any::<[i16; 2]>().prop_map(|n| Body::Command(Command::Levels(n))),
            Just(Body::Bye),
        ]
    }

    /// Bitwise equality (`-0.0` and `0.0` differ on the wire).
    fn same(a: &Datagram, b: &Datagram) -> bool {
        let (mut x, mut y) = ([0; MAX_LEN], [0; MAX_LEN]);
        let (n, m) = (encode(a, &mut x), encode(b, &mut y));
        x[..n] == y[..m]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn every_datagram_round_trips(header in header(), body in body()) {
            let d = Datagram { header, body };
            let mut buf = [0; MAX_LEN];
            let n = encode(&d, &mut buf);
            prop_assert_eq!(n, datagram_len(&body));
            let back = decode(&buf[..n]).unwrap();
            prop_assert!(same(&back, &d));
        }

        /// Arbitrary bytes never panic, and whatever is accepted re-encodes to the same bytes
        /// (a signed one with the tag it carries).
        #[test]
        fn arbitrary_bytes_are_rejected_or_exact(bytes in proptest::collection::vec(any::<u8>(), 0..140)) {
            if let Ok(d) = decode(&bytes) {
                let mut buf = [0; MAX_LEN];
                let n = if is_signed(&bytes) {
                    let mut tag = [0; TAG_LEN];
                    tag.copy_from_slice(&bytes[bytes.len() - TAG_LEN - CRC_LEN..bytes.len() - CRC_LEN]);
                    encode_frame(&d, Some(&tag), &mut buf)
                } else {
                    encode(&d, &mut buf)
                };
                prop_assert_eq!(&buf[..n], &bytes[..]);
            }
        }

        /// A signed datagram verifies with its key and binding, and with no other; any bit
        /// flipped (the CRC fixed up, as an attacker would) makes it fail: decoding or the tag.
        #[test]
        fn any_flipped_bit_of_a_signed_datagram_is_rejected(
            header in header(), body in body(), key in any::<[u8; 32]>(), other in any::<[u8; 32]>(),
            bind in any::<u64>(), at in 0usize..MAX_LEN, bit in 0u8..8,
        ) {
            let (key, other) = (Key::new(key), Key::new(other));
            let d = Datagram { header, body };
            let mut buf = [0; MAX_LEN];
            let n = encode_signed(&d, &key, &bind.to_le_bytes(), &mut buf);
            prop_assert!(decode(&buf[..n]).is_ok());
            prop_assert!(verify(&buf[..n], &key, &bind.to_le_bytes()));
            prop_assert!(!verify(&buf[..n], &key, &(bind ^ 1).to_le_bytes()));
            if other != key {
                prop_assert!(!verify(&buf[..n], &other, &bind.to_le_bytes()));
            }
            let at = at % (n - CRC_LEN);
            buf[at] ^= 1 << bit;
            let crc = crc32fast::hash(&buf[..n - CRC_LEN]);
            buf[n - CRC_LEN..n].copy_from_slice(&crc.to_le_bytes());
            let accepted = decode(&buf[..n]).is_ok() && verify(&buf[..n], &key, &bind.to_le_bytes());
            prop_assert!(!accepted, "a datagram with byte {} flipped was accepted", at);
        }

        /// A valid datagram with a corrupted byte (CRC fixed up or not) is never accepted
        /// as a different datagram: either rejected, or (CRC recomputed) exactly re-encoded.
        #[test]
        fn corrupted_datagrams_are_rejected(header in header(), body in body(), at in 0usize..MAX_LEN, bit in 0u8..8) {
            let d = Datagram { header, body };
            let mut buf = [0; MAX_LEN];
            let n = encode(&d, &mut buf);
            let at = at % n;
            buf[at] ^= 1 << bit;
            prop_assert!(decode(&buf[..n]).is_err(), "a flipped bit passed the CRC");
            let crc = crc32fast::hash(&buf[..n - CRC_LEN]);
            buf[n - CRC_LEN..n].copy_from_slice(&crc.to_le_bytes());
            if let Ok(e) = decode(&buf[..n]) {
                let mut again = [0; MAX_LEN];
                let m = encode(&e, &mut again);
                prop_assert_eq!(&again[..m], &buf[..n]);
            }
        }

        /// Truncated or extended datagrams are refused.
        #[test]
        fn wrong_lengths_are_rejected(header in header(), body in body(), cut in 1usize..40) {
            let d = Datagram { header, body };
            let mut buf = [0; MAX_LEN];
            let n = encode(&d, &mut buf);
            prop_assert!(decode(&buf[..n.saturating_sub(cut)]).is_err());
            let mut long = buf[..n].to_vec();
            long.extend(std::iter::repeat_n(0u8, cut));
            prop_assert!(decode(&long).is_err());
        }
    }

    #[test]
    fn keys_never_print() {
        let k = Key::new([7; 32]);
        assert_eq!(format!("{k:?}"), "Key(..)");
        assert_ne!(k.session(1, 2, 3), k.session(1, 2, 4));
    }

    #[test]
    fn non_finite_voltages_are_refused() {
        let d = Datagram {
            header: Header::default(),
            body: Body::Command(Command::Float([f64::NAN, 0.0])),
        };
        let mut buf = [0; MAX_LEN];
        let n = encode(&d, &mut buf);
        assert_eq!(decode(&buf[..n]), Err(DecodeError::NonFinite("voltage")));
    }

    #[test]
    fn payload_sizes_are_as_documented() {
        assert_eq!(datagram_len(&Body::Command(Command::Float([0.0; 2]))), 48);
        assert_eq!(datagram_len(&Body::Command(Command::Levels([0; 2]))), 36);
        assert_eq!(datagram_len(&Body::Bye), 32);
        let m = Measurement {
            sample: 0,
            counts: [0; 2],
            applied: [0.0; 2],
            status: 0,
            last_rtt_ns: 0,
            late: 0,
            rejected: 0,
        };
        assert_eq!(datagram_len(&Body::Measurement(m)), 80);
    }
}
