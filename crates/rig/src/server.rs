//! `helictl rig serve`: a virtual rig on a UDP port. It simulates a scenario's true plant
//! ([`VirtualPlant`]) in wall-clock time and speaks the wire protocol as a sampled rig
//! would:
//!
//! - a hello opens a session (the plant restarts from the scenario's initial state, as an
//!   operator sets the helicopter at its start) and is answered by an ack with the rig's
//!   terms; a hello from another address while a session is open is answered "busy";
//! - every sample period it sends a measurement (encoder counts, the voltages held, status);
//! - a command is applied on arrival and held (zero-order hold); the first one must be 0 V
//!   (arming); commands are clamped to the rig's limits; level indices are mapped back with
//!   the agreed quantizer;
//! - the watchdog: with no valid command for `watchdog` the outputs go to 0 V and stay there
//!   until a new handshake;
//! - a bye, or silence from the controller for a second (and ten watchdog periods), ends the
//!   session at 0 V;
//! - malformed, stale (duplicated, reordered), foreign and unarmed datagrams are dropped and
//!   counted, never applied;
//! - faults ([`Faults`]) are injected on both directions, seeded;
//! - with a key, every datagram must be signed (docs/protocol.md, "Security"): a hello with
//!   the shared key, everything after it with the session's key (derived from the key and
//!   both sides' nonces); a missing or wrong tag is dropped and counted, and an unsigned
//!   hello or one signed with another key is answered with the reason.
//!
//! With a log directory it writes `rig.csv` (per sample: the true state and the voltages
//! held), `commands.csv` (per applied command), `events.jsonl` and, at exit,
//! `rig-summary.json`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use helictl_core::Real;
use helictl_core::quantizer::{LevelCodec, QuantizerParams};
use helictl_scenario::Scenario;
use serde::Serialize;

use crate::clock::now_ns;
use crate::faults::{FaultConfig, Faults};
use crate::net::wait_readable;
use crate::plant::VirtualPlant;
use crate::protocol::{
    self, Ack, AckStatus, Body, Command, Datagram, Encoding, Header, Hello, Key, MAX_LEN, status,
};

/// Settings of a virtual rig.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeConfig {
    /// The UDP address to listen on.
    pub listen: SocketAddr,
    /// Watchdog time (ns).
    pub watchdog_ns: u64,
    /// Faults on datagrams from the controller.
    pub faults_in: FaultConfig,
    /// Faults on datagrams to the controller.
    pub faults_out: FaultConfig,
    /// Seed of the fault streams.
    pub seed: u64,
    /// Log directory.
    pub out: Option<PathBuf>,
    /// Exit after this many sessions have ended.
    pub sessions: Option<u32>,
    /// The shared key: every datagram must be signed with it (docs/protocol.md, "Security").
    pub key: Option<Key>,
}

/// Totals of a server's life (`rig-summary.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ServeSummary {
    /// Sessions opened.
    pub sessions: u32,
    /// Measurements sent (after injected loss).
    pub measurements_sent: u64,
    /// Commands applied.
    pub commands_applied: u64,
    /// Commands that arrived after the next sample had been sent.
    pub late: u64,
    /// Datagrams that did not decode.
    pub malformed: u64,
    /// Datagrams whose authentication tag was missing or did not verify.
    pub bad_tag: u64,
    /// Duplicated or reordered datagrams.
    pub stale: u64,
    /// Datagrams from another address or session, or of the wrong direction.
    pub foreign: u64,
    /// Commands refused while not armed (non-zero before arming, after the watchdog).
    pub unarmed: u64,
    /// Hellos answered busy or rejected.
    pub refused: u64,
    /// Repeated byes of a session that had just ended on its bye (the controller's retries;
    /// not foreign).
    pub bye_repeats: u64,
    /// Watchdog expiries.
    pub watchdog_expiries: u64,
    /// Datagrams dropped by injected loss, from / to the controller.
    pub injected_loss: [u64; 2],
}

struct Session {
    peer: SocketAddr,
    id: u32,
    nonce: u64,
    rig_nonce: u64,
    key: Option<Key>,
    encoding: Encoding,
    codec: LevelCodec,
    max_index: u64,
    v_max: [Real; 2],
    armed: bool,
    tripped: bool,
    start_ns: u64,
    sample: u64,
    last_cmd_ns: u64,
    last_rx_ns: u64,
    rx_seq: u32,
    tx_seq: u32,
    /// Send time and sample of recent measurements, by sequence number modulo the size.
    sent: [(u32, u64, u64); 1024],
    last_rtt: u32,
    late: u32,
    rejected: u32,
}

impl Session {
    /// The voltages a command asks for, clamped to the session's `v_max`: a float command's
    /// as they are, a level command's decoded by the agreed level set; `None` for a level
    /// command on a float channel or with an index outside the level set.
    fn voltage(&self, c: &Command) -> Option<[Real; 2]> {
        match c {
            Command::Float(v) => Some([
                v[0].clamp(-self.v_max[0], self.v_max[0]),
                v[1].clamp(-self.v_max[1], self.v_max[1]),
            ]),
            Command::Levels(n) => {
                if self.encoding != Encoding::Levels
                    || n.iter()
                        .any(|&n| u64::from(n.unsigned_abs()) > self.max_index)
                {
                    return None;
                }
                let level = |i: usize| {
                    self.codec
                        .value(i64::from(n[i]))
                        .unwrap_or(0.0)
                        .clamp(-self.v_max[i], self.v_max[i])
                };
                Some([level(0), level(1)])
            }
        }
    }
}

struct Pending {
    due_ns: u64,
    len: usize,
    buf: [u8; 2048],
    peer: SocketAddr,
}

struct Logs {
    samples: BufWriter<File>,
    commands: BufWriter<File>,
    events: BufWriter<File>,
    dir: PathBuf,
}

/// A virtual rig (see the module docs).
pub struct Server {
    sock: UdpSocket,
    cfg: ServeConfig,
    plant: VirtualPlant,
    ts_ns: u64,
    counts_per_rev: [u32; 2],
    v_max: [Real; 2],
    quantizer: QuantizerParams,
    session: Option<Session>,
    next_id: u32,
    ended: u32,
    inbox: Vec<Pending>,
    outbox: Vec<Pending>,
    faults_in: Faults,
    faults_out: Faults,
    logs: Option<Logs>,
    summary: ServeSummary,
    born_ns: u64,
    /// Per event kind: events logged and left out of `events.jsonl` (the session's).
    event_counts: Vec<(String, u32, u64)>,
    /// The last session that ended on a bye (its peer and id), whose repeated byes are the
    /// controller's retries.
    closed: Option<(SocketAddr, u32)>,
    /// Where every sample's row goes besides `rig.csv` (a live stream), if anywhere.
    sink: Option<Box<dyn RigSink>>,
}

/// One sample of the virtual rig, the row it logs in `rig.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigRow {
    /// The session.
    pub session: u32,
    /// The sample index of the session.
    pub sample: u64,
    /// Its time since the session began (s).
    pub t: Real,
    /// The true plant state `[θ, ψ, θ̇, ψ̇]`.
    pub x: [Real; 4],
    /// The voltages held.
    pub v: [Real; 2],
    /// The rig is armed.
    pub armed: bool,
    /// The watchdog expired (outputs at 0 V until a new handshake).
    pub watchdog: bool,
}

/// Where the virtual rig's rows go as it samples (a live stream): called from the rig's
/// loop, once per sample of a session, so it must not block (hand the row to another
/// thread).
pub trait RigSink: Send {
    /// Takes the next row.
    fn row(&mut self, row: &RigRow);
}

/// Why a server could not start or went down.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Bad settings.
    #[error("{0}")]
    Config(String),
    /// Socket or log I/O.
    #[error("{context}: {error}")]
    Io {
        /// What was being done.
        context: String,
        /// The error.
        error: std::io::Error,
    },
}

fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> ServeError {
    let context = context.into();
    move |error| ServeError::Io { context, error }
}

/// At most this many events of one session are logged one by one (the rest are counted).
const EVENT_LOG_LIMIT: u32 = 200;

impl Server {
    /// Hands every sample's row to `sink` as well (see [`RigSink`]).
    pub fn set_sink(&mut self, sink: Box<dyn RigSink>) {
        self.sink = Some(sink);
    }

    /// Binds the socket and prepares the plant of a validated single-case `scenario`.
    pub fn bind(scenario: &Scenario, cfg: ServeConfig) -> Result<Self, ServeError> {
        cfg.faults_in.validate().map_err(ServeError::Config)?;
        cfg.faults_out.validate().map_err(ServeError::Config)?;
        if cfg.watchdog_ns == 0 {
            return Err(ServeError::Config("--watchdog-ms must be > 0".into()));
        }
        let sock =
            UdpSocket::bind(cfg.listen).map_err(io(format!("cannot listen on {}", cfg.listen)))?;
        sock.set_nonblocking(true).map_err(io("socket"))?;
        let logs = match &cfg.out {
            None => None,
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .map_err(io(format!("cannot create {}", dir.display())))?;
                let open = |name: &str, header: &str| -> Result<BufWriter<File>, ServeError> {
                    let p = dir.join(name);
                    let mut w = BufWriter::new(
                        File::create(&p).map_err(io(format!("cannot create {}", p.display())))?,
                    );
                    w.write_all(header.as_bytes()).map_err(io("log"))?;
                    Ok(w)
                };
                Some(Logs {
                    samples: open(
                        "rig.csv",
                        "session,sample,t,theta,psi,theta_dot,psi_dot,v1,v2,armed,watchdog\n",
                    )?,
                    commands: open("commands.csv", "session,seq,sample,t,v1,v2,late,rtt_ns\n")?,
                    events: open("events.jsonl", "")?,
                    dir: dir.clone(),
                })
            }
        };
        Ok(Server {
            sock,
            plant: VirtualPlant::new(scenario),
            ts_ns: (scenario.sim.sample_period * 1e9).round() as u64,
            counts_per_rev: scenario.sensor.counts_per_rev,
            v_max: scenario.v_max(),
            quantizer: scenario.quantizer,
            session: None,
            next_id: 1,
            ended: 0,
            inbox: Vec::with_capacity(4096),
            outbox: Vec::with_capacity(4096),
            faults_in: Faults::new(cfg.faults_in, cfg.seed, 1),
            faults_out: Faults::new(cfg.faults_out, cfg.seed, 2),
            logs,
            summary: ServeSummary::default(),
            born_ns: now_ns(),
            event_counts: Vec::new(),
            closed: None,
            sink: None,
            cfg,
        })
    }

    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.sock.local_addr()
    }

    /// Serves until `stop` is set or the configured number of sessions has ended (and the
    /// measurements delayed by the emulated network have gone out); the outputs are at 0 V
    /// and the logs flushed when it returns.
    pub fn serve(&mut self, stop: &AtomicBool) -> Result<ServeSummary, ServeError> {
        crate::clock::precise_timers();
        let result = self.serve_loop(stop);
        if let Some(s) = self.session.take() {
            self.plant.v = [0.0; 2];
            self.event(s.id, "stop", "the rig stopped; outputs at 0 V");
        }
        self.finish()?;
        result.map(|_| self.summary.clone())
    }

    fn serve_loop(&mut self, stop: &AtomicBool) -> Result<(), ServeError> {
        let mut buf = [0u8; 2048];
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            if let Some(n) = self.cfg.sessions
                && self.ended >= n
                && self.outbox.is_empty()
            {
                return Ok(());
            }
            let now = now_ns();
            let mut next = now + 50_000_000;
            if let Some(s) = &self.session {
                next = next.min(s.start_ns + s.sample * self.ts_ns);
            }
            for p in self.inbox.iter().chain(self.outbox.iter()) {
                next = next.min(p.due_ns);
            }
            if next > now {
                wait_readable(&self.sock, next - now);
            }
            loop {
                match self.sock.recv_from(&mut buf) {
                    Ok((n, from)) => {
                        let at = now_ns();
                        match self.faults_in.admit() {
                            None => self.summary.injected_loss[0] += 1,
                            Some(0) => self.handle(&buf[..n], from, at)?,
                            Some(d) => {
                                if self.inbox.len() < self.inbox.capacity() {
                                    let mut p = Pending {
                                        due_ns: at + d,
                                        len: n,
                                        buf: [0; 2048],
                                        peer: from,
                                    };
                                    p.buf[..n].copy_from_slice(&buf[..n]);
                                    self.inbox.push(p);
                                }
                            }
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::Interrupted
                                | std::io::ErrorKind::ConnectionRefused
                                | std::io::ErrorKind::ConnectionReset
                        ) =>
                    {
                        continue;
                    }
                    Err(e) => return Err(io("receive")(e)),
                }
            }
            let now = now_ns();
            while let Some(i) = earliest_due(&self.inbox, now) {
                let p = self.inbox.swap_remove(i);
                self.handle(&p.buf[..p.len], p.peer, p.due_ns)?;
            }
            if let Some(s) = &self.session
                && now >= s.start_ns + s.sample * self.ts_ns
            {
                self.sample(now)?;
            }
            let now = now_ns();
            while let Some(i) = earliest_due(&self.outbox, now) {
                let p = self.outbox.swap_remove(i);
                let _ = self.sock.send_to(&p.buf[..p.len], p.peer);
            }
            self.check_idle(now);
        }
    }

    fn event(&mut self, session: u32, kind: &str, detail: &str) {
        let wall = now_ns().saturating_sub(self.born_ns) as Real * 1e-9;
        let t = if self.session.is_some() {
            self.plant.t
        } else {
            0.0
        };
        let i = match self.event_counts.iter().position(|(k, _, _)| k == kind) {
            Some(i) => i,
            None => {
                self.event_counts.push((kind.to_string(), 0, 0));
                self.event_counts.len() - 1
            }
        };
        let c = &mut self.event_counts[i];
        if c.1 >= EVENT_LOG_LIMIT {
            c.2 += 1;
            return;
        }
        c.1 += 1;
        if let Some(l) = &mut self.logs {
            let line = serde_json::json!({"wall": wall, "session": session, "t": t, "event": kind, "detail": detail});
            let _ = writeln!(l.events, "{line}");
        }
    }

    fn send_now(
        &mut self,
        peer: SocketAddr,
        header: Header,
        body: Body,
        sign: Option<(&Key, &[u8])>,
    ) {
        let d = Datagram { header, body };
        let mut out = [0u8; MAX_LEN];
        let n = match sign {
            Some((k, bind)) => protocol::encode_signed(&d, k, bind, &mut out),
            None => protocol::encode(&d, &mut out),
        };
        let _ = self.sock.send_to(&out[..n], peer);
    }

    /// An ack with the rig's own terms and `status`, `encoding`, `quantizer`, `nonce`.
    fn ack_body(
        &self,
        status: AckStatus,
        encoding: Encoding,
        quantizer: QuantizerParams,
        nonce: u64,
    ) -> Ack {
        Ack {
            status,
            sample_period_ns: self.ts_ns as u32,
            encoding,
            quantizer,
            v_max: self.v_max,
            counts_per_rev: self.counts_per_rev,
            nonce,
        }
    }

    /// Sends `ack` answering hello `answers` with nonce `hello_nonce`; signed with the
    /// shared key and bound to that nonce, except the key-mismatch refusals, which the
    /// controller could not verify anyway.
    fn ack(&mut self, peer: SocketAddr, session: u32, answers: u32, ack: Ack, hello_nonce: u64) {
        let sign = !matches!(
            ack.status,
            AckStatus::KeyRequired | AckStatus::NoKey | AckStatus::BadKey
        );
        let body = Body::Ack(ack);
        let header = Header {
            session,
            seq: 1,
            answers,
            send_time_ns: now_ns(),
        };
        let key = self.cfg.key.clone();
        let bind = hello_nonce.to_le_bytes();
        let sign = key.as_ref().filter(|_| sign).map(|k| (k, &bind[..]));
        self.send_now(peer, header, body, sign);
    }

    /// Checks the signature rules of the module docs; counts and answers what fails them.
    fn authentic(&mut self, d: &Datagram, bytes: &[u8], from: SocketAddr) -> bool {
        let signed = protocol::is_signed(bytes);
        let fail = |srv: &mut Server, status: Option<AckStatus>, why: &str| {
            srv.refuse(|t| &mut t.bad_tag, "bad-tag", why);
            if let (Some(st), Body::Hello(h)) = (status, &d.body) {
                let ack = srv.ack_body(st, h.encoding, h.quantizer, 0);
                srv.ack(from, 0, d.header.seq, ack, h.nonce);
            }
            false
        };
        match (&self.cfg.key, &d.body) {
            (None, _) if signed => fail(
                self,
                Some(AckStatus::NoKey),
                "a signed datagram, and the rig has no key",
            ),
            (None, _) => true,
            (Some(_), Body::Hello(_)) if !signed => fail(
                self,
                Some(AckStatus::KeyRequired),
                "an unsigned hello; the rig requires signed datagrams",
            ),
            (Some(k), Body::Hello(_)) => {
                if protocol::verify(bytes, k, &[]) {
                    true
                } else {
                    fail(
                        self,
                        Some(AckStatus::BadKey),
                        "a hello whose tag does not verify with the rig's key",
                    )
                }
            }
            (Some(_), _) => match &self.session {
                // Datagrams of the session must verify with its key; others are foreign and
                // are counted as such by their handlers (peer pinning comes first).
                Some(s) if s.peer == from && s.id == d.header.session => {
                    let ok = signed
                        && s.key
                            .as_ref()
                            .is_some_and(|k| protocol::verify(bytes, k, &[]));
                    ok || fail(
                        self,
                        None,
                        "a datagram whose tag does not verify with the session's key",
                    )
                }
                _ => true,
            },
        }
    }

    /// Ends the open session if a hello from `from` at `at` may take it over: the old
    /// controller is gone (its watchdog expired), and the new one holds the key or is on
    /// the same host.
    fn take_over_abandoned(&mut self, from: SocketAddr, at: u64) {
        let take_over = self
            .session
            .as_ref()
            .is_some_and(|s| s.peer != from && self.abandoned(s, from, at));
        if take_over {
            self.end_session(
                "taken-over",
                &format!("the session's watchdog had expired; {from} takes over"),
            );
        }
    }

    /// Whether session `s` may be taken over by a hello from `from` at `at`: its watchdog
    /// has expired (or it never armed and has been silent for a watchdog time), and the
    /// hello is signed with the rig's key (checked before) or comes from the same host.
    fn abandoned(&self, s: &Session, from: SocketAddr, at: u64) -> bool {
        let wd = self.cfg.watchdog_ns;
        let expired = s.tripped
            || (s.armed && at.saturating_sub(s.last_cmd_ns) > wd)
            || (!s.armed && at.saturating_sub(s.last_rx_ns) > wd);
        expired && (self.cfg.key.is_some() || s.peer.ip() == from.ip())
    }

    /// Whether the rig accepts `h`'s terms, and why not.
    fn refuse_reason(&self, h: &Hello) -> Option<String> {
        if u64::from(h.sample_period_ns) != self.ts_ns {
            return Some(format!(
                "sample period {} ns, the rig's is {} ns",
                h.sample_period_ns, self.ts_ns
            ));
        }
        if h.counts_per_rev != self.counts_per_rev {
            return Some(format!(
                "encoders {:?} counts/rev, the rig's are {:?}",
                h.counts_per_rev, self.counts_per_rev
            ));
        }
        if h.encoding == Encoding::Levels {
            if let Err(e) = h.quantizer.validate() {
                return Some(format!("quantizer: {e}"));
            }
            let codec = LevelCodec::new(&h.quantizer);
            match codec.max_index(self.v_max[0].max(self.v_max[1])) {
                None => return Some("quantizer `none` has no levels for a level channel".into()),
                Some(m) if m > i16::MAX as u64 => {
                    return Some(format!(
                        "the quantizer has {m} levels below the voltage limit, more than a 16-bit index carries"
                    ));
                }
                Some(_) => {}
            }
        }
        None
    }

    fn handle(&mut self, bytes: &[u8], from: SocketAddr, at: u64) -> Result<(), ServeError> {
        let d = match protocol::decode(bytes) {
            Ok(d) => d,
            Err(e) => {
                self.refuse(|t| &mut t.malformed, "malformed", &e.to_string());
                return Ok(());
            }
        };
        if !self.authentic(&d, bytes, from) {
            return Ok(());
        }
        match d.body {
            Body::Hello(h) => self.on_hello(&d.header, &h, from, at),
            Body::Command(c) => self.on_command(&d.header, &c, from, at),
            Body::Bye => {
                let ours = self
                    .session
                    .as_ref()
                    .is_some_and(|s| s.peer == from && s.id == d.header.session);
                if ours {
                    self.end_session("bye", "the controller ended the session; outputs at 0 V");
                    self.closed = Some((from, d.header.session));
                } else if self.closed == Some((from, d.header.session)) {
                    // a retry of the bye of the session just ended: the controller's own
                    self.summary.bye_repeats += 1;
                } else {
                    self.foreign();
                }
            }
            Body::Ack(_) | Body::Measurement(_) => self.foreign(),
        }
        Ok(())
    }

    fn foreign(&mut self) {
        self.refuse(
            |t| &mut t.foreign,
            "foreign",
            "datagram from another address, session or direction dropped",
        );
    }

    fn on_hello(&mut self, hdr: &Header, h: &Hello, from: SocketAddr, at: u64) {
        self.take_over_abandoned(from, at);
        if let Some(s) = &self.session {
            if s.peer == from && s.nonce == h.nonce {
                // A repeated hello (the ack was lost): answer again.
                let (id, enc, rn) = (s.id, s.encoding, s.rig_nonce);
                let ack = self.ack_body(AckStatus::Accepted, enc, h.quantizer, rn);
                self.ack(from, id, hdr.seq, ack, h.nonce);
                return;
            }
            if s.peer != from {
                let (id, peer) = (s.id, s.peer);
                self.summary.refused += 1;
                let ack = self.ack_body(AckStatus::Busy, h.encoding, h.quantizer, 0);
                self.ack(from, 0, hdr.seq, ack, h.nonce);
                self.event(
                    id,
                    "busy",
                    &format!("hello from {from} refused: a session with {peer} is open"),
                );
                return;
            }
            // The same controller starts over (a new handshake re-arms after the watchdog).
            self.end_session(
                "rehello",
                "a new hello from the controller ends the session",
            );
        }
        if let Some(why) = self.refuse_reason(h) {
            self.summary.refused += 1;
            let q = if h.encoding == Encoding::Levels {
                h.quantizer
            } else {
                self.quantizer
            };
            let ack = self.ack_body(AckStatus::Rejected, h.encoding, q, 0);
            self.ack(from, 0, hdr.seq, ack, h.nonce);
            self.event(0, "rejected", &format!("hello from {from}: {why}"));
            return;
        }
        let id = self.next_id;
        self.next_id += 1;
        let codec = LevelCodec::new(&h.quantizer);
        let v_max = [
            self.v_max[0].min(h.v_max[0].abs()),
            self.v_max[1].min(h.v_max[1].abs()),
        ];
        let max_index = codec.max_index(v_max[0].max(v_max[1])).unwrap_or(0);
        self.plant.reset();
        // A fresh nonce per session: with the controller's, it makes the session's key.
        let rig_nonce =
            crate::keyfile::random_u64().unwrap_or_else(|_| now_ns() ^ u64::from(id) << 40);
        let key = self
            .cfg
            .key
            .as_ref()
            .map(|k| k.session(h.nonce, rig_nonce, id));
        self.session = Some(Session {
            peer: from,
            id,
            nonce: h.nonce,
            rig_nonce,
            key,
            encoding: h.encoding,
            codec,
            max_index,
            v_max,
            armed: false,
            tripped: false,
            start_ns: at,
            sample: 0,
            last_cmd_ns: at,
            last_rx_ns: at,
            rx_seq: hdr.seq,
            tx_seq: 1,
            sent: [(0, 0, 0); 1024],
            last_rtt: 0,
            late: 0,
            rejected: 0,
        });
        self.summary.sessions += 1;
        // what was left out before this session (busy hellos, foreign datagrams)
        self.log_omitted(0);
        let ack = self.ack_body(AckStatus::Accepted, h.encoding, h.quantizer, rig_nonce);
        self.ack(from, id, hdr.seq, ack, h.nonce);
        self.event(
            id,
            "hello",
            &format!("session {id} with {from}, {} channel", h.encoding.name()),
        );
    }

    /// Drops a datagram: one more in the summary's `total` and in the session's `rejected`
    /// count (if one is open), logged as a `kind` event of the session (0: none).
    fn refuse(&mut self, total: fn(&mut ServeSummary) -> &mut u64, kind: &str, detail: &str) {
        *total(&mut self.summary) += 1;
        let sid = match &mut self.session {
            Some(s) => {
                s.rejected += 1;
                s.id
            }
            None => 0,
        };
        self.event(sid, kind, detail);
    }

    fn on_command(&mut self, hdr: &Header, c: &Command, from: SocketAddr, at: u64) {
        let Some(s) = &mut self.session else {
            self.foreign();
            return;
        };
        if s.peer != from || s.id != hdr.session {
            self.foreign();
            return;
        }
        s.last_rx_ns = at;
        if hdr.seq <= s.rx_seq {
            let detail = format!("command seq {} at or below {}", hdr.seq, s.rx_seq);
            self.refuse(|t| &mut t.stale, "stale", &detail);
            return;
        }
        let Some(v) = s.voltage(c) else {
            self.refuse(
                |t| &mut t.malformed,
                "malformed",
                "level index outside the agreed level set, or a level command on a float channel",
            );
            return;
        };
        if matches!(c, Command::Float(_)) && s.encoding != Encoding::Float {
            self.refuse(
                |t| &mut t.malformed,
                "malformed",
                "a float command on a level channel",
            );
            return;
        }
        s.rx_seq = hdr.seq;
        if s.tripped || (!s.armed && v != [0.0; 2]) {
            let why = if s.tripped {
                "after the watchdog (a new handshake re-arms)"
            } else {
                "before arming with 0 V"
            };
            let detail = format!("command {v:?} V refused {why}");
            self.refuse(|t| &mut t.unarmed, "unarmed", &detail);
            return;
        }
        let newly_armed = !s.armed;
        s.armed = true;
        s.last_cmd_ns = at;
        let slot = s.sent[(hdr.answers % 1024) as usize];
        let (rtt, sample) = if slot.0 == hdr.answers && hdr.answers != 0 {
            (at.saturating_sub(slot.1), slot.2)
        } else {
            (0, u64::MAX)
        };
        let late = hdr.answers < s.tx_seq && hdr.answers != 0;
        if late {
            s.late += 1;
            self.summary.late += 1;
        }
        s.last_rtt = rtt.min(u64::from(u32::MAX)) as u32;
        let (id, seq) = (s.id, hdr.seq);
        let t = at.saturating_sub(s.start_ns) as Real * 1e-9;
        // Zero-order hold: the old voltage up to the arrival, the new one from then on.
        let _ = self.plant.advance_to(t);
        self.plant.v = v;
        self.summary.commands_applied += 1;
        if let Some(l) = &mut self.logs {
            let sample = if sample == u64::MAX {
                -1
            } else {
                sample as i64
            };
            let _ = writeln!(
                l.commands,
                "{id},{seq},{sample},{t},{},{},{},{rtt}",
                v[0],
                v[1],
                u8::from(late)
            );
        }
        if newly_armed {
            self.event(id, "armed", "0 V commanded: the rig is armed");
        }
    }

    fn sample(&mut self, now: u64) -> Result<(), ServeError> {
        let Some(s) = &mut self.session else {
            return Ok(());
        };
        let due = s.start_ns + s.sample * self.ts_ns;
        let t = s.sample as Real * self.ts_ns as Real * 1e-9;
        if let Err(e) = self.plant.advance_to(t) {
            let id = s.id;
            self.event(id, "plant-failed", &e.to_string());
            self.end_session(
                "plant-failed",
                "the simulated plant diverged; outputs at 0 V",
            );
            return Ok(());
        }
        let mut expired = false;
        if s.armed && now.saturating_sub(s.last_cmd_ns) > self.cfg.watchdog_ns {
            s.armed = false;
            s.tripped = true;
            self.plant.v = [0.0; 2];
            self.summary.watchdog_expiries += 1;
            expired = true;
        }
        let counts = self.plant.counts();
        let mut st = 0;
        if s.armed {
            st |= status::ARMED;
        }
        if s.tripped {
            st |= status::WATCHDOG;
        }
        if self.plant.at_stop() {
            st |= status::END_STOP;
        }
        s.tx_seq += 1;
        let seq = s.tx_seq;
        s.sent[(seq % 1024) as usize] = (seq, due.max(now), s.sample);
        let m = protocol::Measurement {
            sample: s.sample,
            counts,
            applied: self.plant.v,
            status: st,
            last_rtt_ns: s.last_rtt,
            late: s.late,
            rejected: s.rejected,
        };
        let header = Header {
            session: s.id,
            seq,
            answers: s.rx_seq,
            send_time_ns: now,
        };
        let (peer, id, sample, armed, tripped) = (s.peer, s.id, s.sample, s.armed, s.tripped);
        let key = s.key.clone();
        s.sample += 1;
        let x = self.plant.x;
        let v = self.plant.v;
        if let Some(l) = &mut self.logs {
            writeln!(
                l.samples,
                "{id},{sample},{t},{},{},{},{},{},{},{},{}",
                x[0],
                x[1],
                x[2],
                x[3],
                v[0],
                v[1],
                u8::from(armed),
                u8::from(tripped)
            )
            .map_err(io("rig.csv"))?;
        }
        if let Some(sink) = &mut self.sink {
            sink.row(&RigRow {
                session: id,
                sample,
                t,
                x,
                v,
                armed,
                watchdog: tripped,
            });
        }
        if expired {
            let ms = self.cfg.watchdog_ns / 1_000_000;
            self.event(
                id,
                "watchdog",
                &format!("no valid command for {ms} ms: outputs at 0 V until a new handshake"),
            );
        }
        self.send_measurement(header, m, peer, key.as_ref(), now);
        Ok(())
    }

    /// Sends measurement `m` to `peer` (signed with `key` when the session has one) through
    /// the outgoing fault injection: dropped, sent now, or queued for its delay.
    fn send_measurement(
        &mut self,
        header: Header,
        m: protocol::Measurement,
        peer: SocketAddr,
        key: Option<&Key>,
        now: u64,
    ) {
        match self.faults_out.admit() {
            None => self.summary.injected_loss[1] += 1,
            Some(d) => {
                let dg = Datagram {
                    header,
                    body: Body::Measurement(m),
                };
                let mut p = Pending {
                    due_ns: now + d,
                    len: 0,
                    buf: [0; 2048],
                    peer,
                };
                let mut out = [0u8; MAX_LEN];
                let n = match key {
                    Some(k) => protocol::encode_signed(&dg, k, &[], &mut out),
                    None => protocol::encode(&dg, &mut out),
                };
                p.buf[..n].copy_from_slice(&out[..n]);
                p.len = n;
                if d == 0 {
                    let _ = self.sock.send_to(&p.buf[..n], peer);
                } else if self.outbox.len() < self.outbox.capacity() {
                    self.outbox.push(p);
                }
                self.summary.measurements_sent += 1;
            }
        }
    }

    fn check_idle(&mut self, now: u64) {
        let limit = (10 * self.cfg.watchdog_ns).max(1_000_000_000);
        if let Some(s) = &self.session
            && now.saturating_sub(s.last_rx_ns) > limit
        {
            self.end_session(
                "idle",
                "no datagram from the controller: session ended, outputs at 0 V",
            );
        }
    }

    /// Writes, per event kind, how many events were left out of the log since the last
    /// call (one `omitted` line each), and starts counting afresh.
    fn log_omitted(&mut self, session: u32) {
        let wall = now_ns().saturating_sub(self.born_ns) as Real * 1e-9;
        for (kind, _, omitted) in std::mem::take(&mut self.event_counts) {
            if omitted == 0 {
                continue;
            }
            if let Some(l) = &mut self.logs {
                let line = serde_json::json!({"wall": wall, "session": session, "event": "omitted", "kind": kind, "count": omitted, "detail": format!("{omitted} more `{kind}` events after the first {EVENT_LOG_LIMIT} are not logged")});
                let _ = writeln!(l.events, "{line}");
            }
        }
    }

    fn end_session(&mut self, kind: &str, detail: &str) {
        self.plant.v = [0.0; 2];
        if let Some(id) = self.session.as_ref().map(|s| s.id) {
            self.event(id, kind, detail);
            self.log_omitted(id);
            self.session = None;
            self.ended += 1;
            self.inbox.clear();
            // Measurements already on the (emulated) wire still arrive, as on a network.
        }
        if let Some(l) = &mut self.logs {
            let _ = l.samples.flush();
            let _ = l.commands.flush();
            let _ = l.events.flush();
        }
    }

    fn finish(&mut self) -> Result<(), ServeError> {
        self.log_omitted(0);
        if let Some(l) = &mut self.logs {
            l.samples.flush().map_err(io("rig.csv"))?;
            l.commands.flush().map_err(io("commands.csv"))?;
            l.events.flush().map_err(io("events.jsonl"))?;
            let p = l.dir.join("rig-summary.json");
            let text = serde_json::to_string_pretty(&self.summary).unwrap_or_default();
            std::fs::write(&p, text + "\n").map_err(io(format!("cannot write {}", p.display())))?;
        }
        Ok(())
    }
}

fn earliest_due(q: &[Pending], now: u64) -> Option<usize> {
    q.iter()
        .enumerate()
        .filter(|(_, p)| p.due_ns <= now)
        .min_by_key(|(_, p)| p.due_ns)
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Hello;

    fn signed(d: &Datagram, key: &Key, bind: &[u8]) -> Vec<u8> {
        let mut buf = [0u8; MAX_LEN];
        let n = protocol::encode_signed(d, key, bind, &mut buf);
        buf[..n].to_vec()
    }

    fn command(session: u32, seq: u32, v: [Real; 2]) -> Datagram {
        Datagram {
            header: Header {
                session,
                seq,
                answers: 0,
                send_time_ns: 0,
            },
            body: Body::Command(Command::Float(v)),
        }
    }

    /// A rig serving `s` on a loopback port: a 50 ms watchdog, no faults, no key, no log,
    /// then what `set` changes.
    fn loopback(s: &Scenario, set: impl FnOnce(&mut ServeConfig)) -> Server {
        let mut cfg = ServeConfig {
            listen: "127.0.0.1:0".parse().unwrap(),
            watchdog_ns: 50_000_000,
            faults_in: FaultConfig::default(),
            faults_out: FaultConfig::default(),
            seed: 1,
            out: None,
            sessions: None,
            key: None,
        };
        set(&mut cfg);
        Server::bind(s, cfg).unwrap()
    }

    /// The hello of a controller flying `s` at 1 kHz.
    fn hello(s: &Scenario, nonce: u64) -> Datagram {
        Datagram {
            header: Header {
                session: 0,
                seq: 1,
                answers: 0,
                send_time_ns: 0,
            },
            body: Body::Hello(Hello {
                sample_period_ns: 1_000_000,
                encoding: Encoding::Float,
                quantizer: s.quantizer,
                v_max: s.v_max(),
                counts_per_rev: s.sensor.counts_per_rev,
                nonce,
            }),
        }
    }

    /// Once a controller holds the rig, a datagram from another address is dropped even
    /// when its tag verifies with the session's own key; a tag made with any other key and
    /// a replayed sequence number are dropped too; only the controller's valid commands move
    /// the voltages.
    #[test]
    fn only_the_controller_that_armed_the_rig_drives_it() {
        let s = Scenario::load("paper-sim", &[]).unwrap();
        let key = Key::new([42; 32]);
        let mut srv = loopback(&s, |c| c.key = Some(key.clone()));
        let ctrl = UdpSocket::bind("127.0.0.1:0").unwrap();
        ctrl.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let (a, b) = (ctrl.local_addr().unwrap(), "127.0.0.1:9".parse().unwrap());
        let nonce = 0x1234_5678_9abc_def0;
        srv.handle(&signed(&hello(&s, nonce), &key, &[]), a, now_ns())
            .unwrap();
        let mut buf = [0u8; 2048];
        let (n, _) = ctrl.recv_from(&mut buf).unwrap();
        assert!(protocol::verify(&buf[..n], &key, &nonce.to_le_bytes()));
        let ack = protocol::decode(&buf[..n]).unwrap();
        let Body::Ack(body) = ack.body else {
            panic!("not an ack")
        };
        assert_eq!(body.status, AckStatus::Accepted);
        let id = ack.header.session;
        let ks = key.session(nonce, body.nonce, id);

        srv.handle(&signed(&command(id, 2, [0.0; 2]), &ks, &[]), a, now_ns())
            .unwrap();
        assert!(srv.session.as_ref().unwrap().armed);
        // A valid tag from the wrong address.
        srv.handle(&signed(&command(id, 3, [5.0, 5.0]), &ks, &[]), b, now_ns())
            .unwrap();
        assert_eq!(srv.summary.foreign, 1);
        assert_eq!(srv.plant.v, [0.0; 2]);
        // The shared key is not the session's key.
        srv.handle(&signed(&command(id, 4, [6.0, 6.0]), &key, &[]), a, now_ns())
            .unwrap();
        assert_eq!(srv.summary.bad_tag, 1);
        assert_eq!(srv.plant.v, [0.0; 2]);
        // The controller's command applies; the same datagram again is a replay.
        let good = signed(&command(id, 5, [1.0, -1.0]), &ks, &[]);
        srv.handle(&good, a, now_ns()).unwrap();
        assert_eq!(srv.plant.v, [1.0, -1.0]);
        srv.handle(&signed(&command(id, 6, [0.5, 0.5]), &ks, &[]), a, now_ns())
            .unwrap();
        srv.handle(&good, a, now_ns()).unwrap();
        assert_eq!(srv.summary.stale, 1);
        assert_eq!(srv.plant.v, [0.5, 0.5]);
        // Unsigned: refused.
        let mut raw = [0u8; MAX_LEN];
        let n = protocol::encode(&command(id, 7, [9.0, 9.0]), &mut raw);
        srv.handle(&raw[..n], a, now_ns()).unwrap();
        assert_eq!(srv.summary.bad_tag, 2);
        assert_eq!(srv.plant.v, [0.5, 0.5]);
    }

    /// A measurement the rig sent before the bye came, still delayed by the emulated
    /// network when the session ends, reaches the controller, as on a network (the rig
    /// dropped it with the session, and a flight then counted it lost).
    #[test]
    fn measurements_on_the_emulated_wire_arrive_after_the_session_ends() {
        let s = Scenario::load("paper-sim", &[]).unwrap();
        let delayed = FaultConfig {
            delay_ns: 30_000_000,
            ..FaultConfig::default()
        };
        let mut srv = loopback(&s, |c| {
            c.faults_out = delayed;
            c.sessions = Some(1);
        });
        let ctrl = UdpSocket::bind("127.0.0.1:0").unwrap();
        ctrl.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let a = ctrl.local_addr().unwrap();
        let encode = |d: &Datagram| {
            let mut buf = [0u8; MAX_LEN];
            let n = protocol::encode(d, &mut buf);
            buf[..n].to_vec()
        };
        srv.handle(&encode(&hello(&s, 1)), a, now_ns()).unwrap();
        let mut buf = [0u8; 2048];
        let (n, _) = ctrl.recv_from(&mut buf).unwrap();
        let id = protocol::decode(&buf[..n]).unwrap().header.session;
        srv.handle(&encode(&command(id, 2, [0.0; 2])), a, now_ns())
            .unwrap();
        srv.sample(now_ns()).unwrap();
        let mut bye = command(id, 3, [0.0; 2]);
        bye.body = Body::Bye;
        srv.handle(&encode(&bye), a, now_ns()).unwrap();
        assert!(srv.session.is_none());
        let summary = srv.serve(&AtomicBool::new(false)).unwrap();
        assert_eq!(summary.measurements_sent, 1);
        let (n, _) = ctrl.recv_from(&mut buf).unwrap();
        let d = protocol::decode(&buf[..n]).unwrap();
        assert!(
            matches!(d.body, Body::Measurement(m) if m.sample == 0),
            "{d:?}"
        );
    }

    #[test]
    fn every_event_kind_is_capped_and_what_was_left_out_is_counted() {
        let s = Scenario::load("paper-sim", &[]).unwrap();
        let dir = std::env::temp_dir().join(format!("helictl-events-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut srv = loopback(&s, |c| c.out = Some(dir.clone()));
        for _ in 0..1050 {
            srv.event(1, "busy", "hello refused");
        }
        for _ in 0..250 {
            srv.event(1, "malformed", "bad CRC");
        }
        srv.finish().unwrap();
        let text = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
        let count = |kind: &str| text.matches(&format!("\"event\":\"{kind}\"")).count();
        assert_eq!(count("busy"), EVENT_LOG_LIMIT as usize);
        assert_eq!(count("malformed"), EVENT_LOG_LIMIT as usize);
        assert!(
            text.contains("\"kind\":\"busy\"") && text.contains("\"count\":850"),
            "{text}"
        );
        assert!(text.contains("\"count\":50"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
