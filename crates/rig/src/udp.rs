//! The controller's end of the wire protocol: a [`Rig`] behind a UDP address, paced by the
//! rig's clock (a read blocks until the next measurement).

use std::net::{SocketAddr, UdpSocket};

use hdrhistogram::Histogram;
use helictl_core::Real;
use helictl_core::quantizer::QuantizerParams;

use crate::clock::now_ns;
use crate::net::{NetStats, latency_histogram, wait_readable};
use crate::protocol::{
    self, Ack, AckStatus, Body, Command, Datagram, Encoding, Header, Hello, Key, MAX_LEN, status,
};
use crate::rig::{Actuation, Pacing, Reading, Rig, RigError, RigInfo};

/// The terms a controller proposes in its hello.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms {
    /// Sample period (s).
    pub sample_period: Real,
    /// Command encoding.
    pub encoding: Encoding,
    /// The quantizer (for the level channel).
    pub quantizer: QuantizerParams,
    /// Voltage limits (V).
    pub v_max: [Real; 2],
    /// The encoder resolution the controller's model assumes.
    pub counts_per_rev: [u32; 2],
}

/// A rig reached over UDP (see the module docs).
pub struct UdpRig {
    sock: UdpSocket,
    peer: SocketAddr,
    terms: Terms,
    session: u32,
    seq: u32,
    /// The last accepted measurement's sequence number and sample index.
    last_rx: Option<(u32, u64)>,
    /// Bit i set: sample `newest − 1 − i` has not arrived (counted lost until it does).
    missing: u64,
    /// The sequence number of the measurement of each recent sample (to answer it).
    answer_seq: u32,
    stats: NetStats,
    rtt: Histogram<u64>,
    last_rtt: u32,
    timeout_ns: u64,
    buf: [u8; MAX_LEN],
    /// The shared key, if datagrams are signed.
    key: Option<Key>,
    /// The key of the open session (derived from `key` and both nonces).
    session_key: Option<Key>,
    nonce: u64,
}

impl UdpRig {
    /// A rig at `peer` (`HOST:PORT`), to be opened with [`Rig::open`]. A read waits at most
    /// `timeout` seconds for a measurement. With a `key`, every datagram is signed and
    /// every datagram received must verify (docs/protocol.md, "Security").
    pub fn new(
        peer: SocketAddr,
        terms: Terms,
        timeout: Real,
        key: Option<Key>,
    ) -> Result<Self, RigError> {
        let bind: SocketAddr = if peer.is_ipv4() {
            "0.0.0.0:0".parse().expect("address")
        } else {
            "[::]:0".parse().expect("address")
        };
        let sock = UdpSocket::bind(bind)?;
        sock.set_nonblocking(true)?;
        Ok(UdpRig {
            sock,
            peer,
            terms,
            session: 0,
            seq: 0,
            last_rx: None,
            missing: 0,
            answer_seq: 0,
            stats: NetStats::default(),
            rtt: latency_histogram(),
            last_rtt: 0,
            timeout_ns: (timeout.max(1e-3) * 1e9) as u64,
            buf: [0; MAX_LEN],
            key,
            session_key: None,
            nonce: crate::keyfile::random_u64()?,
        })
    }

    /// Round-trip times the rig reported (ns), one per command it applied.
    pub fn rtt(&self) -> &Histogram<u64> {
        &self.rtt
    }

    fn send(&mut self, answers: u32, body: Body) -> Result<(), RigError> {
        self.seq += 1;
        let d = Datagram {
            header: Header {
                session: self.session,
                seq: self.seq,
                answers,
                send_time_ns: now_ns(),
            },
            body,
        };
        let n = match (&self.session_key, &self.key) {
            (Some(k), _) => protocol::encode_signed(&d, k, &[], &mut self.buf),
            (None, Some(k)) => protocol::encode_signed(&d, k, &[], &mut self.buf),
            (None, None) => protocol::encode(&d, &mut self.buf),
        };
        match self.sock.send_to(&self.buf[..n], self.peer) {
            Ok(_) => {
                self.stats.on_sent(n, body.payload_len());
                Ok(())
            }
            // A full socket buffer is a lost datagram, as on any network.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(e.into()),
        }
    }

    /// Receives one datagram from the peer if one is waiting; counts the bad ones.
    fn try_recv(&mut self) -> Result<Option<Datagram>, RigError> {
        let mut buf = [0u8; 2048];
        loop {
            match self.sock.recv_from(&mut buf) {
                Ok((n, from)) => {
                    if from != self.peer {
                        self.stats.counts.foreign += 1;
                        continue;
                    }
                    let d = match protocol::decode(&buf[..n]) {
                        Ok(d) => d,
                        Err(_) => {
                            self.stats.counts.malformed += 1;
                            continue;
                        }
                    };
                    if self.authentic(&d, &buf[..n]) {
                        return Ok(Some(d));
                    }
                    self.stats.counts.bad_tag += 1;
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                // ICMP port unreachable surfaces as ConnectionRefused on Linux: the rig is
                // not (yet) there; a read then times out as for a silent rig.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(None),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Whether a decoded datagram is authentic: without a key, unsigned; with one, signed
    /// and verified (an ack with the shared key, bound to the hello's nonce; anything else
    /// with the session's key). The rig's refusals for a key mismatch cannot be signed with
    /// a key this end shares, so they are taken unsigned: at worst a forged one stops a
    /// handshake, which a flood could do anyway.
    fn authentic(&self, d: &Datagram, bytes: &[u8]) -> bool {
        let signed = protocol::is_signed(bytes);
        let Some(key) = &self.key else {
            return !signed;
        };
        match d.body {
            Body::Ack(a)
                if matches!(
                    a.status,
                    AckStatus::KeyRequired | AckStatus::NoKey | AckStatus::BadKey
                ) =>
            {
                true
            }
            Body::Ack(_) => signed && protocol::verify(bytes, key, &self.nonce.to_le_bytes()),
            _ => match &self.session_key {
                Some(k) => signed && protocol::verify(bytes, k, &[]),
                None => false,
            },
        }
    }

    /// Accepts a measurement if it is of this session and newer than the last.
    fn accept(&mut self, d: &Datagram) -> Option<protocol::Measurement> {
        let Body::Measurement(m) = d.body else {
            return None;
        };
        if d.header.session != self.session {
            self.stats.counts.foreign += 1;
            return None;
        }
        if let Some((seq, sample)) = self.last_rx {
            if m.sample < sample && self.arrived_late(sample, m.sample) {
                return None;
            }
            if d.header.seq <= seq || m.sample <= sample {
                self.stats.counts.stale += 1;
                return None;
            }
        }
        self.stats
            .on_received(protocol::datagram_len(&d.body), d.body.payload_len());
        if let Some((_, sample)) = self.last_rx {
            let gap = m.sample - sample;
            self.stats.counts.lost += gap - 1;
            let fresh = if gap > 64 {
                u64::MAX
            } else {
                (1u64 << (gap - 1)) - 1
            };
            self.missing = if gap >= 64 {
                fresh
            } else {
                (self.missing << gap) | fresh
            };
        }
        self.last_rx = Some((d.header.seq, m.sample));
        self.answer_seq = d.header.seq;
        self.stats.counts.late = u64::from(m.late);
        self.stats.counts.rig_rejected = u64::from(m.rejected);
        if m.last_rtt_ns != 0 && m.last_rtt_ns != self.last_rtt {
            self.rtt.saturating_record(u64::from(m.last_rtt_ns));
            self.last_rtt = m.last_rtt_ns;
        }
        Some(m)
    }

    /// Whether sample `k`, older than the newest sample `newest`, was still missing (and
    /// now is not): a measurement out of order, not a lost one and not a replay. It was
    /// counted lost when the newer sample came; it is counted reordered instead.
    fn arrived_late(&mut self, newest: u64, k: u64) -> bool {
        let i = newest - 1 - k;
        if i >= 64 || self.missing & (1 << i) == 0 {
            return false;
        }
        self.missing &= !(1 << i);
        self.stats.counts.lost -= 1;
        self.stats.counts.reordered += 1;
        true
    }

    /// The newest measurement accepted (and when it came) once at least one has come, or
    /// `None` if none came by `until` (ns of the monotonic clock); the older ones waiting
    /// with it were late (superseded).
    fn newest_until(
        &mut self,
        until: u64,
    ) -> Result<Option<(protocol::Measurement, u64)>, RigError> {
        let mut got = None;
        loop {
            while let Some(d) = self.try_recv()? {
                if let Some(m) = self.accept(&d) {
                    if got.is_some() {
                        self.stats.counts.superseded += 1;
                    }
                    got = Some((m, now_ns()));
                }
            }
            let now = now_ns();
            if got.is_some() || now >= until {
                return Ok(got);
            }
            wait_readable(&self.sock, until - now);
        }
    }

    /// After the byes: waits, at most one read timeout, for the measurements still missing
    /// behind the newest one, so that a measurement only delayed past the flight's end is
    /// counted reordered, not lost. Newer measurements are not taken (the flight is over);
    /// a flight with no hole does not wait.
    fn settle(&mut self) {
        let until = now_ns() + self.timeout_ns;
        while self.missing != 0 {
            while let Ok(Some(d)) = self.try_recv() {
                if let (Body::Measurement(m), Some((_, newest))) = (d.body, self.last_rx)
                    && d.header.session == self.session
                    && m.sample < newest
                {
                    self.arrived_late(newest, m.sample);
                }
            }
            let now = now_ns();
            if now >= until || self.missing == 0 {
                return;
            }
            wait_readable(&self.sock, until - now);
        }
    }

    /// The error of a refusing ack (rejected terms or a key mismatch).
    fn refusal(&self, ack: &Ack) -> RigError {
        match ack.status {
            AckStatus::Rejected => RigError::Refused(format!(
                "the rig at {} refused the proposed terms; its own are: {}",
                self.peer,
                Self::describe(ack)
            )),
            AckStatus::KeyRequired => RigError::Refused(format!(
                "the rig at {} accepts signed datagrams only: pass --key FILE with the rig's key",
                self.peer
            )),
            AckStatus::NoKey => RigError::Refused(format!(
                "the rig at {} has no key: start it with --key FILE, or fly without --key",
                self.peer
            )),
            AckStatus::BadKey => RigError::Refused(format!(
                "the rig at {} does not accept this key: the controller's and the rig's keys differ",
                self.peer
            )),
            AckStatus::Busy | AckStatus::Accepted => {
                RigError::Refused(format!("the rig at {} refused the session", self.peer))
            }
        }
    }

    fn describe(ack: &Ack) -> String {
        format!(
            "sample period {} ns, encoding {}, quantizer {} (u_min {}, epsilon {}, step {}), v_max {:?} V, encoders {:?} counts/rev",
            ack.sample_period_ns,
            ack.encoding.name(),
            ack.quantizer.kind.name(),
            ack.quantizer.u_min,
            ack.quantizer.epsilon,
            ack.quantizer.step,
            ack.v_max,
            ack.counts_per_rev
        )
    }
}

impl Rig for UdpRig {
    fn open(&mut self) -> Result<RigInfo, RigError> {
        let nonce = self.nonce;
        let t = self.terms;
        let hello = Body::Hello(Hello {
            sample_period_ns: (t.sample_period * 1e9).round() as u32,
            encoding: t.encoding,
            quantizer: t.quantizer,
            v_max: t.v_max,
            counts_per_rev: t.counts_per_rev,
            nonce,
        });
        // Up to 20 hellos, 100 ms apart: a rig started a moment later still answers, and a
        // rig held by a controller that has just died is taken over once its watchdog
        // expires.
        let mut busy = false;
        for _ in 0..20 {
            self.send(0, hello)?;
            let hello_seq = self.seq;
            let until = now_ns() + 100_000_000;
            while now_ns() < until {
                if !wait_readable(&self.sock, until.saturating_sub(now_ns())) {
                    continue;
                }
                while let Some(d) = self.try_recv()? {
                    let Body::Ack(ack) = d.body else {
                        continue;
                    };
                    if d.header.answers != hello_seq && d.header.answers != 0 {
                        self.stats.counts.stale += 1;
                        continue;
                    }
                    match ack.status {
                        AckStatus::Busy => {
                            // A controller that died still holds the rig until its watchdog
                            // expires; the next hello, 100 ms on, may then take over.
                            busy = true;
                            continue;
                        }
                        AckStatus::Accepted => {}
                        _ => return Err(self.refusal(&ack)),
                    }
                    if ack.counts_per_rev != t.counts_per_rev {
                        return Err(RigError::Refused(format!(
                            "the rig's encoders have {:?} counts per revolution but the scenario's model assumes {:?}; set --set 'sensor.counts_per_rev=[{}, {}]'",
                            ack.counts_per_rev,
                            t.counts_per_rev,
                            ack.counts_per_rev[0],
                            ack.counts_per_rev[1]
                        )));
                    }
                    self.session = d.header.session;
                    self.session_key = self
                        .key
                        .as_ref()
                        .map(|k| k.session(nonce, ack.nonce, d.header.session));
                    return Ok(RigInfo {
                        name: format!("udp://{}", self.peer),
                        pacing: Pacing::Rig,
                        sample_period: f64::from(ack.sample_period_ns) * 1e-9,
                        counts_per_rev: ack.counts_per_rev,
                        takes_levels: t.encoding == Encoding::Levels,
                    });
                }
            }
        }
        if busy {
            return Err(RigError::Refused(format!(
                "the rig at {} is busy: another controller holds it and has been commanding it for the last 2 s; retry once it has stopped (the rig frees a session whose watchdog expired to a controller on the same host or holding the key at once, and any session 1 s, or ten watchdog periods, after its last datagram)",
                self.peer
            )));
        }
        if self.stats.counts.bad_tag > 0 {
            return Err(RigError::Refused(format!(
                "the rig at {} answered, but its answers do not verify with this key: the controller's and the rig's keys differ",
                self.peer
            )));
        }
        Err(RigError::Refused(format!(
            "no answer from a rig at {} within 2 s (is `helictl rig serve` running there?)",
            self.peer
        )))
    }

    /// The rig arms on the first command of 0 V (level 0 on a level channel), which the
    /// runtime has sent through `write`. That command may be lost, or reach the rig after a
    /// newer one and be dropped as stale, so until a measurement reports the rig armed it
    /// is sent again, answering each measurement, for at most one read timeout. The
    /// measurements read here come before the first row (the runtime counts them as the
    /// arming's missed periods).
    fn arm(&mut self) -> Result<(), RigError> {
        let zero = match self.terms.encoding {
            Encoding::Float => Command::Float([0.0; 2]),
            Encoding::Levels => Command::Levels([0; 2]),
        };
        let until = now_ns() + self.timeout_ns;
        let mut sent = 1;
        while let Some((m, _)) = self.newest_until(until)? {
            if m.status & status::ARMED != 0 {
                return Ok(());
            }
            self.send(self.answer_seq, Body::Command(zero))?;
            sent += 1;
        }
        Err(RigError::Refused(format!(
            "the rig at {} did not report armed within {} ms of the first 0 V command ({sent} sent): it would not apply the flight's commands",
            self.peer,
            self.timeout_ns / 1_000_000
        )))
    }

    fn read(&mut self, _deadline: u64) -> Result<Reading, RigError> {
        let Some((m, received_ns)) = self.newest_until(now_ns() + self.timeout_ns)? else {
            return Err(RigError::Timeout(self.timeout_ns / 1_000_000));
        };
        Ok(Reading {
            sample: m.sample,
            counts: [i64::from(m.counts[0]), i64::from(m.counts[1])],
            received_ns,
            applied: Some(m.applied),
            watchdog: m.status & status::WATCHDOG != 0,
        })
    }

    fn write(&mut self, _answers: u64, out: &Actuation) -> Result<(), RigError> {
        let command = encode(self.terms.encoding, out).map_err(RigError::Failed)?;
        self.send(self.answer_seq, Body::Command(command))
    }

    fn stop(&mut self) -> Result<(), RigError> {
        // A bye may be lost; the rig's watchdog covers the rest.
        for _ in 0..3 {
            self.send(self.answer_seq, Body::Bye)?;
        }
        self.settle();
        Ok(())
    }

    fn measurements_lost(&self) -> u64 {
        self.stats.counts.lost
    }

    fn network(&self) -> Option<NetStats> {
        let mut s = self.stats.clone();
        s.rtt_ns = crate::net::Percentiles::of(&self.rtt);
        Some(s)
    }
}

/// The wire command of `out` under the agreed `encoding`: the voltages, or the level indices
/// (each must be a level the 16-bit level channel can carry).
pub fn encode(encoding: Encoding, out: &Actuation) -> Result<Command, String> {
    Ok(match encoding {
        Encoding::Float => Command::Float(out.volts),
        Encoding::Levels => {
            let level = |i: usize| {
                out.levels[i]
                    .and_then(|n| i16::try_from(n).ok())
                    .ok_or_else(|| {
                        format!(
                            "channel {i}: {} V is not a level the level channel can carry",
                            out.volts[i]
                        )
                    })
            };
            Command::Levels([level(0)?, level(1)?])
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer that plays the rig's side of an open session on loopback.
    fn session_pair(timeout: Real) -> (UdpRig, UdpSocket, SocketAddr) {
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        let terms = Terms {
            sample_period: 1e-3,
            encoding: Encoding::Float,
            quantizer: QuantizerParams::default(),
            v_max: [24.0, 24.0],
            counts_per_rev: [4096, 4096],
        };
        let mut rig = UdpRig::new(peer.local_addr().unwrap(), terms, timeout, None).unwrap();
        rig.session = 7;
        let port = rig.sock.local_addr().unwrap().port();
        (rig, peer, SocketAddr::from(([127, 0, 0, 1], port)))
    }

    fn send_measurement(peer: &UdpSocket, to: SocketAddr, sample: u64) {
        send_status(peer, to, sample, 0);
    }

    fn send_status(peer: &UdpSocket, to: SocketAddr, sample: u64, bits: u8) {
        let d = Datagram {
            header: Header {
                session: 7,
                seq: sample as u32 + 1,
                answers: 0,
                send_time_ns: now_ns(),
            },
            body: Body::Measurement(protocol::Measurement {
                sample,
                counts: [0, 0],
                applied: [0.0, 0.0],
                status: bits,
                last_rtt_ns: 0,
                late: 0,
                rejected: 0,
            }),
        };
        let mut buf = [0; MAX_LEN];
        let n = protocol::encode(&d, &mut buf);
        peer.send_to(&buf[..n], to).unwrap();
    }

    fn read_sample(rig: &mut UdpRig) -> u64 {
        rig.read(0).unwrap().sample
    }

    #[test]
    fn a_measurement_delayed_past_the_flights_end_is_reordered_not_lost() {
        let (mut rig, peer, to) = session_pair(2.0);
        for k in [1, 2, 4] {
            send_measurement(&peer, to, k);
            assert_eq!(read_sample(&mut rig), k);
        }
        assert_eq!(
            rig.measurements_lost(),
            1,
            "sample 3 is missing while 4 is the newest"
        );
        let late = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(30));
            send_measurement(&peer, to, 5); // newer: the flight is over, not taken
            send_measurement(&peer, to, 3);
            peer
        });
        rig.stop().unwrap();
        let peer = late.join().unwrap();
        let n = rig.network().unwrap().counts;
        assert_eq!((n.lost, n.reordered, n.received), (0, 1, 3), "{n:?}");
        // the byes went out before the wait
        let mut buf = [0; MAX_LEN];
        let (len, _) = peer.recv_from(&mut buf).unwrap();
        assert_eq!(protocol::decode(&buf[..len]).unwrap().body, Body::Bye);
    }

    #[test]
    fn a_measurement_that_never_comes_is_lost_after_one_timeout() {
        let (mut rig, peer, to) = session_pair(0.05);
        for k in [1, 3] {
            send_measurement(&peer, to, k);
            assert_eq!(read_sample(&mut rig), k);
        }
        let t0 = now_ns();
        rig.stop().unwrap();
        let waited = (now_ns() - t0) as Real * 1e-9;
        assert_eq!(rig.measurements_lost(), 1);
        assert!(
            (0.04..2.0).contains(&waited),
            "waited {waited} s for the hole"
        );
    }

    fn zero() -> Actuation {
        Actuation {
            volts: [0.0; 2],
            levels: [None; 2],
        }
    }

    /// The commands the peer got, in order.
    fn commands(peer: &UdpSocket) -> Vec<Body> {
        peer.set_nonblocking(true).unwrap();
        let mut buf = [0; MAX_LEN];
        let mut got = vec![];
        while let Ok((n, _)) = peer.recv_from(&mut buf) {
            got.push(protocol::decode(&buf[..n]).unwrap().body);
        }
        got
    }

    /// Arms a rig with a `timeout` whose peer, after the first measurement and the 0 V
    /// command, sends measurements 1, 2, … with status bits `statuses`, `gap_ms` apart;
    /// the outcome and the commands the peer got.
    fn arm_against(
        timeout: Real,
        statuses: Vec<u8>,
        gap_ms: u64,
    ) -> (Result<(), RigError>, Vec<Body>) {
        let (mut rig, peer, to) = session_pair(timeout);
        send_measurement(&peer, to, 0);
        assert_eq!(read_sample(&mut rig), 0);
        rig.write(0, &zero()).unwrap();
        let peer = std::thread::spawn(move || {
            for (k, bits) in (1..).zip(statuses) {
                std::thread::sleep(std::time::Duration::from_millis(gap_ms));
                send_status(&peer, to, k, bits);
            }
            peer
        });
        let armed = rig.arm();
        (armed, commands(&peer.join().unwrap()))
    }

    #[test]
    fn arming_sends_0_v_again_until_the_rig_reports_armed() {
        // the first 0 V was lost: two more measurements, unarmed, then armed
        let (armed, got) = arm_against(2.0, vec![0, 0, status::ARMED], 5);
        armed.unwrap();
        let zero_v = Body::Command(Command::Float([0.0; 2]));
        assert_eq!(got, vec![zero_v; 3]);
    }

    #[test]
    fn a_rig_that_never_arms_is_an_error_naming_it() {
        let (armed, _) = arm_against(0.05, vec![0; 40], 2);
        let e = armed.unwrap_err().to_string();
        assert!(e.contains("did not report armed within 50 ms"), "{e}");
        assert!(e.starts_with("the rig at 127.0.0.1:"), "{e}");
    }

    #[test]
    fn a_flight_without_holes_does_not_wait_at_its_end() {
        let (mut rig, peer, to) = session_pair(30.0);
        send_measurement(&peer, to, 1);
        assert_eq!(read_sample(&mut rig), 1);
        let t0 = now_ns();
        rig.stop().unwrap();
        assert!(now_ns() - t0 < 10_000_000_000, "a 30 s timeout was waited");
        assert_eq!(rig.measurements_lost(), 0);
    }
}
