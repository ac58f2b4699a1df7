//! Live telemetry of a flight (`helictl fly --live ADDR`) over the Foxglove WebSocket
//! protocol v1: the channels of the flight's MCAP log ([`helictl_tracefile::mcapio::CHANNELS`]
//! and [`FLIGHT_CHANNELS`]), with the same schemas and the same JSON messages,
//! time-stamped with the sample time.
//!
//! The real-time loop's side is a [`LiveSink`]: a [`RowSink`] that keeps every n-th row
//! (the decimation of `--live-rate`) and hands it with `try_send` to a bounded channel
//! allocated once; a row that finds the channel full is dropped and counted. A publisher
//! thread encodes the rows and gives the messages to the [`Hub`] (the WebSocket server,
//! [`hub`]), whose clients each have a bounded queue of their own. Nothing a viewer does,
//! connecting late, reading slowly or going away, reaches the loop.
//!
//! `helictl rig serve --live ADDR` streams the virtual rig's own rows ([`RigStream`]): the
//! true plant state and the voltages held on the flight's topics, and the rig's status.
//!
//! The stream lives above the runtime: helictl-rig knows only its [`RowSink`] trait.

#![warn(missing_docs)]

pub mod hub;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use helictl_core::Real;
use helictl_rig::runtime::{FlightRow, INFO_HEADER, RowSink};
use helictl_rig::server::{RigRow, RigSink};
use helictl_tracefile::mcapio::{self, CHANNELS, FLIGHT_CHANNELS};
use serde::Serialize;

pub use hub::{ChannelSpec, Hub, HubConfig, HubStats, SUBPROTOCOL};

/// The live stream's default rate (Hz, `--live-rate`).
pub const DEFAULT_RATE_HZ: Real = 100.0;

/// The channels of a flight's stream, in the order of their advertised ids (1, 2, …):
/// those of its MCAP log, with its schemas: the trace's, then the supervisor, timing and
/// network.
pub fn flight_channels() -> Vec<ChannelSpec> {
    CHANNELS
        .iter()
        .chain(FLIGHT_CHANNELS.iter())
        .map(|c| ChannelSpec {
            topic: c.topic.into(),
            schema_name: c.schema.into(),
            schema: mcapio::schema_text(c),
        })
        .collect()
}

/// Every how many rows one is streamed to reach at most `rate_hz` from rows every
/// `sample_period` s: 1 (every row) for a rate at or above the sample rate.
pub fn decimation(sample_period: Real, rate_hz: Real) -> u64 {
    let every = (1.0 / (sample_period * rate_hz) - 1e-9).ceil();
    if every.is_finite() && every >= 1.0 {
        every.min(u64::MAX as Real) as u64
    } else {
        1
    }
}

/// `summary.json` → `live` of a flight (or `rig-summary.json` → `live` of a virtual rig)
/// streamed live.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LiveReport {
    /// The address the stream was served on (`ws://` + this).
    pub address: String,
    /// Every how many rows one was streamed.
    pub every: u64,
    /// The stream's rate (Hz): the sample rate over `every`.
    pub rate_hz: Real,
    /// Rows the loop handed to the stream (after decimation).
    pub rows_streamed: u64,
    /// Rows dropped because the publisher was behind (its queue was full).
    pub rows_dropped: u64,
    /// The WebSocket server's counters (clients, messages sent and dropped).
    #[serde(flatten)]
    pub hub: HubStats,
}

/// How a stream turns its row `k` into messages: `publish(channel id, time ns, payload)`
/// once per channel.
pub type Encoder<R> = fn(k: usize, row: &R, publish: &mut dyn FnMut(u32, u64, &[u8]));

/// The real-time loop's end of a stream (see the module docs): never blocks, never
/// allocates.
pub struct LiveSink<R> {
    tx: SyncSender<R>,
    every: u64,
    skip: u64,
    streamed: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
}

impl<R: Copy> LiveSink<R> {
    /// Takes the next row: every `every`-th one goes to the publisher, or is counted as
    /// dropped when the publisher is a second behind.
    pub fn push(&mut self, row: &R) {
        // rows 0, every, 2·every, … (a countdown: no division in the loop)
        let keep = self.skip == 0;
        self.skip = if keep { self.every - 1 } else { self.skip - 1 };
        if keep {
            match self.tx.try_send(*row) {
                Ok(()) => self.streamed.fetch_add(1, Ordering::Relaxed),
                Err(_) => self.dropped.fetch_add(1, Ordering::Relaxed),
            };
        }
    }
}

impl RowSink for LiveSink<FlightRow> {
    fn row(&mut self, row: &FlightRow) {
        self.push(row);
    }
}

impl RigSink for LiveSink<RigRow> {
    fn row(&mut self, row: &RigRow) {
        self.push(row);
    }
}

/// A live stream: the hub and the publisher thread.
pub struct Stream<R> {
    hub: Arc<Hub>,
    publisher: JoinHandle<()>,
    every: u64,
    sample_period: Real,
    streamed: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
    _rows: std::marker::PhantomData<fn(R)>,
}

/// A flight's stream ([`flight_channels`]).
pub type FlightStream = Stream<FlightRow>;

/// A virtual rig's stream ([`rig_channels`]).
pub type RigStream = Stream<RigRow>;

impl<R: Copy + Send + 'static> Stream<R> {
    /// Binds `addr` and starts streaming `channels`, rows sampled every `sample_period` s,
    /// one in `every`, each turned into messages by `encode`; `metadata` goes into
    /// `serverInfo`. The [`LiveSink`] is the loop's end; the stream ends once it is
    /// dropped and [`finish`](Self::finish) is called.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn(
        addr: SocketAddr,
        channels: &[ChannelSpec],
        encode: Encoder<R>,
        sample_period: Real,
        every: u64,
        metadata: &[(String, String)],
        cfg: HubConfig,
    ) -> std::io::Result<(Stream<R>, LiveSink<R>)> {
        let name = concat!("helictl ", env!("CARGO_PKG_VERSION"));
        let hub = Arc::new(Hub::bind(addr, name, metadata, channels, cfg)?);
        let every = every.max(1);
        // a second of streamed rows: the publisher is never that far behind
        let capacity = ((1.0 / (sample_period * every as Real)) as usize).clamp(256, 1 << 16);
        let (tx, rx) = sync_channel(capacity);
        let h = hub.clone();
        let publisher = std::thread::Builder::new()
            .name("live-publisher".into())
            .spawn(move || publish_rows(&rx, &h, encode))?;
        let streamed = Arc::new(AtomicU64::new(0));
        let dropped = Arc::new(AtomicU64::new(0));
        let sink = LiveSink {
            tx,
            every,
            skip: 0,
            streamed: streamed.clone(),
            dropped: dropped.clone(),
        };
        let stream = Stream {
            hub,
            publisher,
            every,
            sample_period,
            streamed,
            dropped,
            _rows: std::marker::PhantomData,
        };
        Ok((stream, sink))
    }

    /// The address the stream is served on.
    pub fn local_addr(&self) -> SocketAddr {
        self.hub.local_addr()
    }

    /// Whether a viewer is subscribed to a channel.
    pub fn has_subscribers(&self) -> bool {
        self.hub.has_subscribers()
    }

    /// Waits for the publisher to send the last rows (the [`LiveSink`] must be dropped
    /// first), closes the connections and reports.
    pub fn finish(self) -> LiveReport {
        let _ = self.publisher.join();
        let addr = self.hub.local_addr();
        let hub = match Arc::try_unwrap(self.hub) {
            Ok(h) => h.shutdown(),
            Err(h) => h.stats(),
        };
        LiveReport {
            address: addr.to_string(),
            every: self.every,
            rate_hz: 1.0 / (self.sample_period * self.every as Real),
            rows_streamed: self.streamed.load(Ordering::Relaxed),
            rows_dropped: self.dropped.load(Ordering::Relaxed),
            hub,
        }
    }
}

/// A row type a stream carries: its channels and how a row becomes their messages.
pub trait LiveRow: Copy + Send + 'static {
    /// The channels advertised for these rows.
    fn channels() -> Vec<ChannelSpec>;
    /// Row `k`'s messages, one per channel.
    fn encode(k: usize, row: &Self, publish: &mut dyn FnMut(u32, u64, &[u8]));
}

impl LiveRow for FlightRow {
    fn channels() -> Vec<ChannelSpec> {
        flight_channels()
    }
    fn encode(k: usize, row: &Self, publish: &mut dyn FnMut(u32, u64, &[u8])) {
        encode_flight(k, row, publish)
    }
}

impl LiveRow for RigRow {
    fn channels() -> Vec<ChannelSpec> {
        rig_channels()
    }
    fn encode(k: usize, row: &Self, publish: &mut dyn FnMut(u32, u64, &[u8])) {
        encode_rig(k, row, publish)
    }
}

impl<R: LiveRow> Stream<R> {
    /// The stream of `R`'s channels (see [`Stream::spawn`]): a flight's
    /// ([`flight_channels`]) or a virtual rig's ([`rig_channels`]).
    pub fn start(
        addr: SocketAddr,
        sample_period: Real,
        every: u64,
        metadata: &[(String, String)],
        cfg: HubConfig,
    ) -> std::io::Result<(Stream<R>, LiveSink<R>)> {
        let channels = R::channels();
        Stream::spawn(
            addr,
            &channels,
            R::encode,
            sample_period,
            every,
            metadata,
            cfg,
        )
    }
}

/// How often the publisher takes the rows waiting. It polls rather than blocks in `recv`:
/// a sender that finds the receiver asleep in `recv` has to wake it (a system call, some
/// 15 µs measured in the loop's compute time at every row), one that finds it elsewhere
/// only stores the row.
const PUBLISH_EVERY: std::time::Duration = std::time::Duration::from_millis(10);

/// The publisher thread: every row as messages, until the sink is gone.
fn publish_rows<R>(rx: &Receiver<R>, hub: &Hub, encode: Encoder<R>) {
    use std::sync::mpsc::TryRecvError;
    let mut k = 0;
    loop {
        std::thread::sleep(PUBLISH_EVERY);
        loop {
            match rx.try_recv() {
                Ok(row) => {
                    if hub.has_subscribers() {
                        encode(k, &row, &mut |ch, t, payload| hub.publish(ch, t, payload));
                    }
                    k += 1;
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
    }
}

/// A flight's row: one message on each channel, as in its MCAP file.
fn encode_flight(k: usize, row: &FlightRow, publish: &mut dyn FnMut(u32, u64, &[u8])) {
    let cols = row.sample.columns();
    let t = row.sample.t;
    let Ok(time) = mcapio::timestamp_ns(k, t) else {
        return;
    };
    for (id, ch) in (1u32..).zip(CHANNELS.iter()) {
        publish(id, time, &mcapio::message(ch, &cols));
    }
    let info = row.info_columns();
    let first = CHANNELS.len() as u32 + 1;
    for (id, ch) in (first..).zip(FLIGHT_CHANNELS.iter()) {
        publish(id, time, &mcapio::message_in(ch, t, &INFO_HEADER, &info));
    }
}

/// The channels of a virtual rig's stream: the true plant state and the voltages held, on
/// the topics and with the schemas of a flight's, and the rig's status
/// ([`mcapio::RIG_CHANNELS`], as in its MCAP log).
pub fn rig_channels() -> Vec<ChannelSpec> {
    mcapio::RIG_CHANNELS
        .iter()
        .map(|c| ChannelSpec {
            topic: c.topic.into(),
            schema_name: c.schema.into(),
            schema: mcapio::schema_text(c),
        })
        .collect()
}

/// A virtual rig's row: the true state, the voltages held, the status; `t` from the
/// session's start.
fn encode_rig(k: usize, row: &RigRow, publish: &mut dyn FnMut(u32, u64, &[u8])) {
    let Ok(time) = mcapio::timestamp_ns(k, row.t) else {
        return;
    };
    let status = [
        Real::from(row.session),
        row.sample as Real,
        Real::from(u8::from(row.armed)),
        Real::from(u8::from(row.watchdog)),
    ];
    for (id, m) in (1u32..).zip(mcapio::rig_messages(row.t, row.x, row.v, status)) {
        publish(id, time, &m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_decimation_reaches_at_most_the_rate_and_every_row_at_the_sample_rate() {
        assert_eq!(decimation(1e-3, 100.0), 10);
        assert_eq!(decimation(1e-3, 1000.0), 1);
        assert_eq!(decimation(1e-3, 5000.0), 1);
        assert_eq!(decimation(1e-3, 300.0), 4);
        assert_eq!(decimation(2e-3, 100.0), 5);
        assert_eq!(decimation(1e-3, 0.5), 2000);
    }

    #[test]
    fn every_field_of_the_flight_channels_is_a_column_of_the_row_info() {
        for ch in &FLIGHT_CHANNELS {
            for (name, _) in ch.fields {
                assert!(INFO_HEADER.contains(name), "{}.{name}", ch.topic);
            }
        }
        let all: Vec<&str> = FLIGHT_CHANNELS
            .iter()
            .flat_map(|c| c.fields.iter().map(|f| f.0))
            .collect();
        assert_eq!(all, INFO_HEADER);
    }

    #[test]
    fn the_channels_are_the_mcap_traces_with_its_schemas() {
        let ch = flight_channels();
        assert_eq!(ch.len(), CHANNELS.len() + FLIGHT_CHANNELS.len());
        assert_eq!(ch[8].topic, "/helictl/network");
        assert_eq!(ch[0].topic, "/helictl/state");
        let schema: serde_json::Value = serde_json::from_str(&ch[0].schema).unwrap();
        assert_eq!(schema["title"], "helictl.State");
        assert!(schema["properties"]["theta"].is_object());
    }
}
