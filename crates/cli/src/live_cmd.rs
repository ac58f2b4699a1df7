//! `--live ADDR` of `helictl fly`: the flight's rows streamed over the Foxglove WebSocket
//! protocol (helictl-live) while it flies, next to the recorder (docs/live.md).

use std::net::SocketAddr;

use anyhow::anyhow;
use clap::Args;
use helictl_live::{FlightStream, HubConfig, LiveReport, LiveSink};
use helictl_rig::runtime::{FlightRow, RowSink};

use crate::errors::{CliResult, input};

/// The live stream's flags.
#[derive(Debug, Args)]
pub struct LiveArgs {
    /// Serve the flight live over the Foxglove WebSocket protocol on this address (e.g.
    /// 127.0.0.1:8765; port 0: any free port, printed); open ws://ADDR in Foxglove or
    /// Lichtblick (docs/live.md).
    #[arg(long, value_name = "ADDR")]
    pub live: Option<SocketAddr>,
    /// The live stream's rate (Hz): every n-th row, at most this often (a rate at or above
    /// the sample rate streams every row).
    #[arg(long, value_name = "HZ", default_value_t = helictl_live::DEFAULT_RATE_HZ, allow_negative_numbers = true)]
    pub live_rate: f64,
    /// Allow --live on a non-loopback address (anyone who reaches the port can watch the
    /// flight; the stream is not authenticated).
    #[arg(long)]
    pub live_insecure: bool,
}

/// Checks the flags and binds the stream of a flight sampled every `sample_period` s:
/// `None` without `--live`. A bad rate, a non-loopback address without
/// `--live-insecure` and an address that cannot be bound are bad input, named.
pub fn start(
    a: &LiveArgs,
    sample_period: f64,
    metadata: &[(String, String)],
    quiet: bool,
) -> CliResult<Option<(FlightStream, LiveSink)>> {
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
    let started = FlightStream::start(addr, sample_period, every, metadata, HubConfig::default())
        .map_err(|e| input(anyhow!("--live {addr}: cannot serve there: {e}")))?;
    if !addr.ip().is_loopback() && !quiet {
        eprintln!("warning: serving the live stream on {addr} without authentication (--live-insecure)");
    }
    // printed even when quiet: with port 0 it is the only way to know the port
    eprintln!(
        "live: ws://{} ({}, {} Hz)",
        started.0.local_addr(),
        helictl_live::SUBPROTOCOL,
        1.0 / (sample_period * every as f64)
    );
    Ok(Some(started))
}

/// The flight's rows to the recorder and, with `--live`, to the stream.
pub struct Tee<A: RowSink> {
    /// The recorder's sink.
    pub recorder: A,
    /// The live stream's sink.
    pub live: Option<LiveSink>,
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
pub fn finish(stream: Option<FlightStream>) -> Option<LiveReport> {
    stream.map(FlightStream::finish)
}
