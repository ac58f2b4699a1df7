//! `--live ADDR` of `helictl fly` and `helictl rig serve`: the rows streamed over the
//! Foxglove WebSocket protocol (helictl-live) as they come, next to the recorder or the
//! rig's logs (docs/live.md).

use std::net::SocketAddr;

use anyhow::anyhow;
use clap::Args;
use helictl_live::{FlightStream, HubConfig, LiveReport, LiveSink, Stream};
use helictl_rig::runtime::{FlightRow, RowSink};

use crate::errors::{CliResult, input};

/// The live stream's flags.
#[derive(Debug, Args)]
pub struct LiveArgs {
    /// Stream the rows live over the Foxglove WebSocket protocol on this address (e.g.
    /// 127.0.0.1:8765; port 0: any free port, printed); open ws://ADDR in Foxglove or
    /// Lichtblick (docs/live.md).
    #[arg(long, value_name = "ADDR")]
    pub live: Option<SocketAddr>,
    /// The live stream's rate (Hz): every n-th row, at most this often (a rate at or above
    /// the sample rate streams every row).
    #[arg(long, value_name = "HZ", default_value_t = helictl_live::DEFAULT_RATE_HZ, allow_negative_numbers = true)]
    pub live_rate: f64,
    /// Allow --live on a non-loopback address (anyone who reaches the port can watch; the
    /// stream is not authenticated).
    #[arg(long)]
    pub live_insecure: bool,
}

/// Checks the flags and binds the stream (`spawn(address, every)`) of rows sampled every
/// `sample_period` s: `None` without `--live`. A bad rate, a non-loopback address
/// without `--live-insecure` and an address that cannot be bound are bad input, named.
pub fn start<R: Copy + Send + 'static>(
    a: &LiveArgs,
    sample_period: f64,
    quiet: bool,
    spawn: impl FnOnce(SocketAddr, u64) -> std::io::Result<(Stream<R>, LiveSink<R>)>,
) -> CliResult<Option<(Stream<R>, LiveSink<R>)>> {
    if !(a.live_rate.is_finite() && a.live_rate > 0.0) {
        return Err(input(anyhow!(
            "--live-rate {} is out of range: must be finite and > 0 Hz",
            a.live_rate
        )));
    }
    let Some(addr) = a.live else {
        return Ok(None);
    };
    if !addr.ip().is_loopback() && !a.live_insecure {
        return Err(input(anyhow!(
            "--live {addr}: not a loopback address; anyone who reaches the port could watch the flight: serve on 127.0.0.1 (and tunnel it, e.g. ssh -L), or pass --live-insecure to serve there anyway"
        )));
    }
    let every = helictl_live::decimation(sample_period, a.live_rate);
    let started =
        spawn(addr, every).map_err(|e| input(anyhow!("--live {addr}: cannot serve there: {e}")))?;
    if !addr.ip().is_loopback() && !quiet {
        eprintln!(
            "warning: serving the live stream on {addr} without authentication (--live-insecure)"
        );
    }
    // printed even when quiet: with port 0 it is the only way to know the port. One write
    // (stderr is unbuffered and eprintln! writes its pieces one by one): a script reading
    // the file as it grows must not see the address without its port.
    let line = format!(
        "live: ws://{} ({}, {} Hz)\n",
        started.0.local_addr(),
        helictl_live::SUBPROTOCOL,
        1.0 / (sample_period * every as f64)
    );
    let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), line.as_bytes());
    Ok(Some(started))
}

/// The flight's rows to the recorder and, with `--live`, to the stream.
pub struct Tee<A: RowSink> {
    /// The recorder's sink.
    pub recorder: A,
    /// The live stream's sink.
    pub live: Option<LiveSink<FlightRow>>,
}

impl<A: RowSink> RowSink for Tee<A> {
    fn row(&mut self, row: &FlightRow) {
        self.recorder.row(row);
        if let Some(l) = &mut self.live {
            l.row(row);
        }
    }
}

/// Ends the stream once the flight is over (its sink dropped): `summary.json` → `live`.
pub fn finish<R: Copy + Send + 'static>(stream: Option<Stream<R>>) -> Option<LiveReport> {
    stream.map(Stream::finish)
}

/// A flight's stream on `addr`, one row in `every` (see [`start`]).
pub fn flight(
    sample_period: f64,
    metadata: &[(String, String)],
) -> impl FnOnce(SocketAddr, u64) -> std::io::Result<(Stream<FlightRow>, LiveSink<FlightRow>)> + '_
{
    move |addr, every| {
        FlightStream::start(addr, sample_period, every, metadata, HubConfig::default())
    }
}
