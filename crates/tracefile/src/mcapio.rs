//! MCAP traces (`trace.mcap`): the log format of ROS 2 bags, Foxglove, Lichtblick and
//! PlotJuggler, written with the maintained `mcap` crate.
//!
//! One channel per group of signals ([`CHANNELS`]: state, reference, error and funnel,
//! command, applied voltage, diagnostics), each with a self-describing JSON schema and JSON
//! messages, so the viewers plot every field without a plugin. A sample gives one message
//! on every channel, time-stamped (log and publish time) with the sample time in ns; each
//! message also holds `t` itself in seconds, so the time reads back to the bit. The file
//! has zstd chunks, message and chunk indexes, and a summary section with statistics.
//!
//! A number is JSON's shortest round-trip form, so it reads back bit for bit; a non-finite
//! number (a diagnostic a custom controller does not fill, NaN) is `null`, and reads back
//! as NaN.

use std::collections::BTreeMap;
use std::io::{Cursor, Write};

use helictl_control::trace::{DIAGNOSTIC_HEADER, Sample, TRACE_HEADER, Trace};
use helictl_core::Real;
use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use serde_json::{Map, Value};

/// The JSON schema encoding of the MCAP registry.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The JSON message encoding of the MCAP registry.
pub const MESSAGE_ENCODING: &str = "json";

/// One channel: its topic, its schema's name, and the trace columns its messages hold
/// (besides `t`), each with a description for the schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// The topic, e.g. `/helictl/state`.
    pub topic: &'static str,
    /// The schema's name, e.g. `helictl.State`.
    pub schema: &'static str,
    /// `(column of trace.csv, description with unit)`.
    pub fields: &'static [(&'static str, &'static str)],
}

/// The channels of a trace, in the order of the trace's columns.
pub const CHANNELS: [Channel; 6] = [
    Channel {
        topic: "/helictl/state",
        schema: "helictl.State",
        fields: &[
            ("theta", "pitch angle θ (rad)"),
            ("psi", "yaw angle ψ (rad)"),
            ("theta_dot", "pitch rate (rad/s)"),
            ("psi_dot", "yaw rate (rad/s)"),
        ],
    },
    Channel {
        topic: "/helictl/reference",
        schema: "helictl.Reference",
        fields: &[
            ("theta_d", "pitch reference θ_d (rad)"),
            ("psi_d", "yaw reference ψ_d (rad)"),
        ],
    },
    Channel {
        topic: "/helictl/error",
        schema: "helictl.Error",
        fields: &[
            ("z11", "pitch tracking error z11 = θ − θ_d (rad, Eq. 24)"),
            ("z12", "yaw tracking error z12 = ψ − ψ_d (rad, Eq. 24)"),
            ("c", "constraint bound c(t) (rad, Eq. 28)"),
        ],
    },
    Channel {
        topic: "/helictl/command",
        schema: "helictl.Command",
        fields: &[
            ("u1", "controller command u_cmd for V_f (V)"),
            ("u2", "controller command u_cmd for V_d (V)"),
        ],
    },
    Channel {
        topic: "/helictl/applied",
        schema: "helictl.Applied",
        fields: &[
            (
                "qu1",
                "applied voltage V_f after quantizer and saturation (V, Eq. 8)",
            ),
            (
                "qu2",
                "applied voltage V_d after quantizer and saturation (V, Eq. 8)",
            ),
        ],
    },
    Channel {
        topic: "/helictl/diagnostics",
        schema: "helictl.Diagnostics",
        fields: &[
            ("theta_hat_norm", "‖Θ̂‖ of the NN weights (Eq. 38)"),
            ("delta_hat", "δ̂ (Eq. 39)"),
        ],
    },
];

/// The channels of a flight besides its trace's ([`CHANNELS`]): the supervisor, the
/// loop's timing and the network, one message per row. Their fields are the columns of
/// the flight's row information (`helictl_rig::runtime::INFO_HEADER`), handed over as
/// [`Extra`].
pub const FLIGHT_CHANNELS: [Channel; 3] = [
    Channel {
        topic: "/helictl/supervisor",
        schema: "helictl.Supervisor",
        fields: &[
            (
                "refused",
                "1 when the rig refused the row's command (its watchdog expired), else 0",
            ),
            ("stopping", "1 while the supervisor ramps to 0 V, else 0"),
            (
                "limited",
                "1 when the supervisor's clamp or slew limit changed the command, else 0",
            ),
        ],
    },
    Channel {
        topic: "/helictl/timing",
        schema: "helictl.Timing",
        fields: &[
            ("lateness_ns", "wake-up lateness of the row (ns)"),
            (
                "compute_ns",
                "from the sample in hand to the command written (ns)",
            ),
            (
                "periods",
                "sample periods since the previous row (1; more when samples were missed)",
            ),
        ],
    },
    Channel {
        topic: "/helictl/network",
        schema: "helictl.Network",
        fields: &[("lost", "measurements the network lost so far")],
    },
];

/// The virtual rig's status channel (`helictl rig serve`), besides the true state on
/// [`CHANNELS`]' `/helictl/state` and the voltages held on `/helictl/applied`; its fields
/// are [`RIG_STATUS`].
pub const RIG_CHANNEL: Channel = Channel {
    topic: "/helictl/rig",
    schema: "helictl.Rig",
    fields: &[
        ("session", "the session (a controller's handshake)"),
        ("sample", "the sample index since the session began"),
        ("armed", "1 while armed, else 0"),
        (
            "watchdog",
            "1 once the watchdog expired (outputs at 0 V), else 0",
        ),
    ],
};

/// The columns of a virtual rig's status, in the order [`rig_messages`] takes them.
pub const RIG_STATUS: [&str; 4] = ["session", "sample", "armed", "watchdog"];

/// The channels of a virtual rig's log and stream, in order: true state, voltages held,
/// status.
pub const RIG_CHANNELS: [Channel; 3] = [CHANNELS[0], CHANNELS[4], RIG_CHANNEL];

/// The messages of one virtual rig sample on [`RIG_CHANNELS`]: the true state `x`, the
/// voltages held `v` and the `status` ([`RIG_STATUS`]) at `t` since the session began.
pub fn rig_messages(t: Real, x: [Real; 4], v: [Real; 2], status: [Real; 4]) -> [Vec<u8>; 3] {
    let sample = Sample {
        t,
        x,
        v_app: v,
        ..Default::default()
    };
    let cols = sample.columns();
    [
        message(&RIG_CHANNELS[0], &cols),
        message(&RIG_CHANNELS[1], &cols),
        message_in(&RIG_CHANNEL, t, &RIG_STATUS, &status),
    ]
}

/// An MCAP writer into `bytes` as every helictl file has it: zstd-compressed chunks, no
/// profile, helictl and its version as the writing library.
fn writer(bytes: &mut Cursor<Vec<u8>>) -> Result<mcap::Writer<&mut Cursor<Vec<u8>>>, McapError> {
    Ok(WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .profile("")
        .library(concat!("helictl ", env!("CARGO_PKG_VERSION")))
        .create(bytes)?)
}

/// One virtual rig sample as [`rig_messages`] takes it: `(t, x, v, status)`.
pub type RigSample = (Real, [Real; 4], [Real; 2], [Real; 4]);

/// Writes a virtual rig's log as MCAP into `w`: per sample (see [`rig_messages`]), its
/// messages on [`RIG_CHANNELS`], time-stamped with `t`.
pub fn write_rig_log<W: Write + ?Sized>(w: &mut W, samples: &[RigSample]) -> Result<(), McapError> {
    let mut bytes = Cursor::new(Vec::new());
    {
        let mut out = writer(&mut bytes)?;
        let mut ids = Vec::with_capacity(RIG_CHANNELS.len());
        for ch in &RIG_CHANNELS {
            let sid = out.add_schema(ch.schema, SCHEMA_ENCODING, schema_text(ch).as_bytes())?;
            ids.push(out.add_channel(sid, ch.topic, MESSAGE_ENCODING, &BTreeMap::new())?);
        }
        for (k, (t, x, v, status)) in samples.iter().enumerate() {
            let time = timestamp_ns(k, *t)?;
            for (m, &channel_id) in rig_messages(*t, *x, *v, *status).iter().zip(&ids) {
                let header = MessageHeader {
                    channel_id,
                    sequence: u32::try_from(k).unwrap_or(u32::MAX),
                    log_time: time,
                    publish_time: time,
                };
                out.write_to_known_channel(&header, m)?;
            }
        }
        out.finish()?;
    }
    w.write_all(bytes.get_ref())?;
    Ok(())
}

/// Per-row values of extra channels (a flight's [`FLIGHT_CHANNELS`]): `header` names the
/// columns, `values` holds one row of them per sample, row after row.
#[derive(Debug, Clone, Copy)]
pub struct Extra<'a> {
    /// The channels.
    pub channels: &'a [Channel],
    /// The column names their fields refer to.
    pub header: &'a [&'a str],
    /// `header.len()` values per sample, in sample order.
    pub values: &'a [Real],
}

/// An MCAP file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The MCAP library failed (an I/O error, a malformed file). (Its error is the message,
    /// not a source, as for [`Io`](McapError::Io): printed once.)
    #[error("mcap: {0}")]
    Mcap(mcap::McapError),
    /// Writing the bytes failed. (The OS error is the message, not a source: the caller
    /// names the file, and the OS text is printed once.)
    #[error("{0}")]
    Io(std::io::Error),
    /// A sample time that no MCAP timestamp can hold.
    #[error("row {row}: t = {t} s is not a time an MCAP log can hold (finite and >= 0)")]
    Time {
        /// The row (0-based sample index).
        row: usize,
        /// Its time.
        t: Real,
    },
    /// A message that is not the object its schema describes.
    #[error("{topic}, message {index}: {message}")]
    Message {
        /// The channel's topic.
        topic: String,
        /// The message's index on the channel.
        index: usize,
        /// What is wrong.
        message: String,
    },
}

impl From<mcap::McapError> for McapError {
    fn from(e: mcap::McapError) -> Self {
        McapError::Mcap(e)
    }
}

impl From<std::io::Error> for McapError {
    fn from(e: std::io::Error) -> Self {
        McapError::Io(e)
    }
}

/// The column index of `name` in `Sample::columns()`.
fn column(name: &str) -> usize {
    TRACE_HEADER
        .iter()
        .chain(DIAGNOSTIC_HEADER.iter())
        .position(|c| *c == name)
        .expect("every channel field is a trace column")
}

/// The JSON schema of `ch`: an object of numbers (`t` and the fields), each described.
pub fn schema(ch: &Channel) -> Value {
    schema_of(ch.schema, ch.fields)
}

/// The JSON schema titled `title` of an object of numbers: `t` and `fields`
/// (`(name, description with unit)`), each a number or `null` (not finite).
pub fn schema_of(title: &str, fields: &[(&str, &str)]) -> Value {
    let mut props = Map::new();
    let number = |d: &str| serde_json::json!({"type": ["number", "null"], "description": d});
    props.insert("t".into(), number("sample time t_k = k·Ts (s)"));
    for (name, d) in fields {
        props.insert((*name).into(), number(d));
    }
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": props,
    })
}

/// The text of [`schema`] as the MCAP file and the live stream carry it.
pub fn schema_text(ch: &Channel) -> String {
    schema(ch).to_string()
}

/// The JSON message of the extra channel `ch` at time `t` for the row `cols`, whose
/// columns `header` names: `{"t": …, field: …}` (a field not in `header` is `null`).
pub fn message_in(ch: &Channel, t: Real, header: &[&str], cols: &[Real]) -> Vec<u8> {
    let mut out = Vec::with_capacity(24 * (ch.fields.len() + 1));
    let value = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .and_then(|i| cols.get(i).copied())
            .unwrap_or(Real::NAN)
    };
    object(
        &mut out,
        t,
        ch.fields.iter().map(|(name, _)| (*name, value(name))),
    );
    out
}

/// The JSON message of `ch` for the row `cols` (`Sample::columns()`): `{"t": …, field: …}`.
pub fn message(ch: &Channel, cols: &[Real]) -> Vec<u8> {
    let mut out = Vec::with_capacity(24 * (ch.fields.len() + 1));
    object(
        &mut out,
        cols[0],
        ch.fields
            .iter()
            .map(|(name, _)| (*name, cols[column(name)])),
    );
    out
}

/// Appends the JSON object `{"t": t, name: value, …}` to `out`: every number in its
/// shortest round-trip form, a non-finite one as `null`.
pub fn object<'a>(out: &mut Vec<u8>, t: Real, fields: impl IntoIterator<Item = (&'a str, Real)>) {
    let put = |out: &mut Vec<u8>, name: &str, v: Real| {
        out.push(b'"');
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(b"\":");
        // serde_json writes a non-finite number as null
        serde_json::to_writer(&mut *out, &v).expect("writing to a Vec");
    };
    out.push(b'{');
    put(out, "t", t);
    for (name, v) in fields {
        out.push(b',');
        put(out, name, v);
    }
    out.push(b'}');
}

/// `t` (s) as MCAP's nanosecond timestamp.
pub fn timestamp_ns(row: usize, t: Real) -> Result<u64, McapError> {
    let ns = (t * 1e9).round();
    if t.is_finite() && t >= 0.0 && ns < u64::MAX as Real {
        Ok(ns as u64)
    } else {
        Err(McapError::Time { row, t })
    }
}

/// Writes `trace` as MCAP into `w`: the channels of [`CHANNELS`] (without the diagnostics
/// unless `diagnostics`), zstd chunks, indexes and a summary; `metadata` (e.g. the scenario
/// and controller) goes into a `helictl` metadata record.
pub fn write_trace<W: Write + ?Sized>(
    w: &mut W,
    trace: &Trace,
    diagnostics: bool,
    metadata: &BTreeMap<String, String>,
) -> Result<(), McapError> {
    write_trace_with(w, trace, diagnostics, metadata, None)
}

/// [`write_trace`], with the channels of `extra` after the trace's (a flight's
/// supervisor, timing and network), one message per sample on each.
pub fn write_trace_with<W: Write + ?Sized>(
    w: &mut W,
    trace: &Trace,
    diagnostics: bool,
    metadata: &BTreeMap<String, String>,
    extra: Option<Extra<'_>>,
) -> Result<(), McapError> {
    let mut bytes = Cursor::new(Vec::new());
    {
        let mut out = writer(&mut bytes)?;
        let n = if diagnostics { 6 } else { 5 };
        let mut ids = Vec::with_capacity(n);
        let extra_channels = extra.map_or(&[][..], |e| e.channels);
        for ch in CHANNELS[..n].iter().chain(extra_channels) {
            let sid = out.add_schema(ch.schema, SCHEMA_ENCODING, schema_text(ch).as_bytes())?;
            ids.push(out.add_channel(sid, ch.topic, MESSAGE_ENCODING, &BTreeMap::new())?);
        }
        out.write_metadata(&mcap::records::Metadata {
            name: "helictl".into(),
            metadata: metadata.clone(),
        })?;
        for (k, s) in trace.samples.iter().enumerate() {
            write_row(&mut out, &ids[..n], k, s)?;
            if let Some(e) = extra {
                write_extra(&mut out, &ids[n..], k, s.t, &e)?;
            }
        }
        out.finish()?;
    }
    w.write_all(bytes.get_ref())?;
    Ok(())
}

/// One sample's messages, one on each channel of `ids`.
fn write_row<W: Write + std::io::Seek>(
    out: &mut mcap::Writer<W>,
    ids: &[u16],
    k: usize,
    s: &Sample,
) -> Result<(), McapError> {
    let cols = s.columns();
    let time = timestamp_ns(k, s.t)?;
    for (ch, &channel_id) in CHANNELS.iter().zip(ids) {
        let header = MessageHeader {
            channel_id,
            sequence: u32::try_from(k).unwrap_or(u32::MAX),
            log_time: time,
            publish_time: time,
        };
        out.write_to_known_channel(&header, &message(ch, &cols))?;
    }
    Ok(())
}

/// One sample's messages on the extra channels of `ids` (row `k` of `e.values`; a row
/// missing from them is all `null`).
fn write_extra<W: Write + std::io::Seek>(
    out: &mut mcap::Writer<W>,
    ids: &[u16],
    k: usize,
    t: Real,
    e: &Extra<'_>,
) -> Result<(), McapError> {
    let width = e.header.len();
    let cols = e.values.get(k * width..(k + 1) * width).unwrap_or(&[]);
    let time = timestamp_ns(k, t)?;
    for (ch, &channel_id) in e.channels.iter().zip(ids) {
        let header = MessageHeader {
            channel_id,
            sequence: u32::try_from(k).unwrap_or(u32::MAX),
            log_time: time,
            publish_time: time,
        };
        out.write_to_known_channel(&header, &message_in(ch, t, e.header, cols))?;
    }
    Ok(())
}

/// Reads a trace written by [`write_trace`] back: the rows in time order, every value as
/// written (`null` as NaN); a channel missing from the file leaves its columns 0 (the
/// diagnostics of a trace written without them); the sample period is `t₁ − t₀`, as the CSV
/// and Parquet readers take it.
pub fn read_trace(bytes: &[u8]) -> Result<Trace, McapError> {
    let mut rows: Vec<[Real; helictl_control::trace::COLUMNS]> = Vec::new();
    let mut counts = [0usize; 6];
    for m in mcap::MessageStream::new(bytes)? {
        let m = m?;
        let Some(c) = CHANNELS.iter().position(|c| c.topic == m.channel.topic) else {
            continue;
        };
        let index = counts[c];
        counts[c] += 1;
        let bad = |message: String| McapError::Message {
            topic: m.channel.topic.clone(),
            index,
            message,
        };
        let obj: Map<String, Value> =
            serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
        if rows.len() <= index {
            rows.resize(index + 1, [0.0; 16]);
        }
        let num = |name: &str| match obj.get(name) {
            Some(Value::Number(x)) => x.as_f64().ok_or_else(|| bad(format!("{name}: {x}"))),
            Some(Value::Null) => Ok(Real::NAN),
            other => Err(bad(format!("{name}: {other:?} is not a number"))),
        };
        rows[index][0] = num("t")?;
        for (name, _) in CHANNELS[c].fields {
            rows[index][column(name)] = num(name)?;
        }
    }
    let samples: Vec<_> = rows
        .iter()
        .map(|r| crate::columns::sample_from_columns(*r))
        .collect();
    Ok(Trace {
        sample_period: crate::columns::sample_period(&samples),
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace() -> Trace {
        let samples = (0..2500)
            .map(|k| Sample {
                theta_hat_norm: if k == 7 { Real::NAN } else { 0.5 },
                ..helictl_testkit::trace::awkward_sample(k)
            })
            .collect();
        Trace {
            sample_period: 1e-3,
            samples,
        }
    }

    #[test]
    fn a_trace_reads_back_bit_for_bit_with_non_finite_diagnostics_as_nan() {
        let tr = trace();
        let mut bytes = Vec::new();
        write_trace(&mut bytes, &tr, true, &BTreeMap::new()).unwrap();
        let back = read_trace(&bytes).unwrap();
        assert_eq!(back.samples.len(), tr.samples.len());
        for (a, b) in tr.samples.iter().zip(&back.samples) {
            for (x, y) in a.columns().iter().zip(b.columns()) {
                assert!(
                    x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
                    "{x} {y}"
                );
            }
        }
    }

    #[test]
    fn the_file_has_six_channels_and_a_message_per_sample_on_each() {
        let tr = trace();
        let mut bytes = Vec::new();
        write_trace(&mut bytes, &tr, true, &BTreeMap::new()).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("a summary section");
        assert_eq!(summary.channels.len(), 6);
        let stats = summary.stats.expect("statistics");
        assert_eq!(stats.message_count, 6 * tr.samples.len() as u64);
        assert!(!summary.chunk_indexes.is_empty());
        let mut without = Vec::new();
        write_trace(&mut without, &tr, false, &BTreeMap::new()).unwrap();
        let s = mcap::Summary::read(&without).unwrap().unwrap();
        assert_eq!(s.channels.len(), 5);
    }

    #[test]
    fn a_negative_or_non_finite_time_is_refused_naming_the_row() {
        let mut tr = trace();
        tr.samples[3].t = -1.0;
        let e = write_trace(&mut Vec::new(), &tr, true, &BTreeMap::new()).unwrap_err();
        assert!(e.to_string().contains("row 3"), "{e}");
    }
}
