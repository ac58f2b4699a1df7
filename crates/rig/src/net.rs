//! Counters of a networked rig link and the small socket helpers both ends use.

use std::os::fd::AsRawFd;

use hdrhistogram::Histogram;
use serde::Serialize;

use crate::protocol::UDP_IPV4_OVERHEAD;

/// The datagram counters of one end of a link (`summary.json` → `network`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct NetCounts {
    /// Datagrams sent.
    pub sent: u64,
    /// Valid measurements received and used.
    pub received: u64,
    /// Measurements that never arrived (gaps in the rig's sample index not filled later).
    pub lost: u64,
    /// Measurements that arrived after a newer one had been taken (reordered or late): not
    /// lost, and not used.
    pub reordered: u64,
    /// Commands the rig received after it had sent the next sample (from the rig's count).
    pub late: u64,
    /// Measurements that arrived after a newer one and were skipped.
    pub superseded: u64,
    /// Datagrams at or below the last accepted sequence number: replayed, duplicated or
    /// reordered.
    pub stale: u64,
    /// Datagrams that did not decode (length, magic, version, CRC, fields).
    pub malformed: u64,
    /// Datagrams whose authentication tag is missing or does not verify.
    pub bad_tag: u64,
    /// Datagrams from an address other than the peer's, or of another session.
    pub foreign: u64,
    /// Datagrams the rig reports it dropped (its own count).
    pub rig_rejected: u64,
}

/// What crossed (or failed to cross) the network, as counted by one end.
#[derive(Debug, Clone, Default)]
pub struct NetStats {
    /// The counters.
    pub counts: NetCounts,
    /// Payload bytes sent / received.
    pub payload_bytes: [u64; 2],
    /// Datagram bytes sent / received, plus the IPv4 and UDP headers.
    pub wire_bytes: [u64; 2],
    /// Round trips the rig reported (ns).
    pub rtt_ns: Percentiles,
}

impl NetStats {
    /// Counts one datagram of `len` bytes (payload `payload`) sent.
    pub fn on_sent(&mut self, len: usize, payload: usize) {
        self.counts.sent += 1;
        self.payload_bytes[0] += payload as u64;
        self.wire_bytes[0] += (len + UDP_IPV4_OVERHEAD) as u64;
    }
    /// Counts one valid datagram received.
    pub fn on_received(&mut self, len: usize, payload: usize) {
        self.counts.received += 1;
        self.payload_bytes[1] += payload as u64;
        self.wire_bytes[1] += (len + UDP_IPV4_OVERHEAD) as u64;
    }
}

/// Percentiles of a latency histogram (ns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Percentiles {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

impl Percentiles {
    /// The percentiles of `h`.
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            max: h.max(),
        }
    }
}

/// A latency histogram from 1 ns to 100 s with three significant digits; recording never
/// allocates (values beyond the range are clamped).
pub fn latency_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// Waits until `sock` is readable or `timeout_ns` passed (ns precision, resumed after
/// signals only when the timeout is not yet spent). Returns whether it is readable.
pub fn wait_readable(sock: &std::net::UdpSocket, timeout_ns: u64) -> bool {
    let mut fds = libc::pollfd {
        fd: sock.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let rc = unsafe { libc::ppoll(&mut fds, 1, &ts, std::ptr::null()) };
    rc > 0 && fds.revents & libc::POLLIN != 0
}
