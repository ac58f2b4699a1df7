//! Reading and writing `trace.csv` (SPEC §8).
//!
//! The writer emits the mandatory columns of [`TRACE_HEADER`] in order, optionally followed by
//! [`DIAGNOSTIC_HEADER`]. Numbers are written in Rust's shortest round-trip form, so a trace
//! read back is bit-identical to the one written (NaN payloads aside).
//!
//! The reader finds columns by name, in any order, and ignores columns it does not know, so
//! traces from other tools (or with more diagnostics) can be read as long as the mandatory
//! columns are there.

use std::io::{Read, Write};

use helictl_core::Real;
use thiserror::Error;

use helictl_control::trace::{COLUMNS, DIAGNOSTIC_HEADER, Sample, TRACE_HEADER, Trace};

use crate::columns::{sample_from_columns, sample_period, trace_columns};

/// Why a `trace.csv` could not be read or written.
#[derive(Debug, Error)]
pub enum CsvError {
    /// The header lacks mandatory columns.
    #[error(
        "trace.csv is missing column(s) {}; a trace needs all of: {}",
        .missing.join(", "),
        TRACE_HEADER.join(",")
    )]
    MissingColumns {
        /// Every mandatory column absent from the header, in [`TRACE_HEADER`] order.
        missing: Vec<String>,
    },
    /// A cell of a column the reader needs is not a number.
    #[error("trace.csv line {line}, column `{column}`: `{value}` is not a number")]
    BadNumber {
        /// 1-based line number in the file (the header is line 1).
        line: u64,
        /// Column name.
        column: String,
        /// The offending cell text.
        value: String,
    },
    /// The underlying reader or writer failed. (The OS error is the message, not a
    /// source: the caller names the file, and the OS text is printed once.)
    #[error("{0}")]
    Io(std::io::Error),
    /// The file is not well-formed CSV (e.g. a row with the wrong number of fields).
    #[error("trace.csv is not valid CSV: {0}")]
    Csv(csv::Error),
}

impl From<std::io::Error> for CsvError {
    fn from(e: std::io::Error) -> Self {
        CsvError::Io(e)
    }
}

impl From<csv::Error> for CsvError {
    fn from(e: csv::Error) -> Self {
        if !e.is_io_error() {
            return CsvError::Csv(e);
        }
        match e.into_kind() {
            csv::ErrorKind::Io(io) => CsvError::Io(io),
            // `is_io_error` promised the `Io` kind; keep a readable error rather than panic.
            _ => CsvError::Io(std::io::Error::other("CSV reader reported an I/O error")),
        }
    }
}

/// The values of one sample in [`TRACE_HEADER`] order.
fn mandatory_values(s: &Sample) -> [Real; 14] {
    [
        s.t, s.x[0], s.x[1], s.x[2], s.x[3], s.qd[0], s.qd[1], s.z1[0], s.z1[1], s.c, s.u_cmd[0],
        s.u_cmd[1], s.v_app[0], s.v_app[1],
    ]
}

/// Rows formatted per block: a block is formatted on one thread into one buffer.
pub const ROWS_PER_BLOCK: usize = 2048;

/// Blocks of rows formatted on more threads than one only from this many samples on.
const PARALLEL_FROM: usize = 4 * ROWS_PER_BLOCK;

/// The header line of a trace, with its newline.
pub fn header_line(diagnostics: bool) -> String {
    let mut h = TRACE_HEADER.join(",");
    if diagnostics {
        h.push(',');
        h.push_str(&DIAGNOSTIC_HEADER.join(","));
    }
    h.push('\n');
    h
}

/// Appends one number in its shortest round-trip form (the digits that parse back to the
/// same `f64`; `NaN`, `inf`, `-inf` for the others).
#[inline]
fn push_real(out: &mut Vec<u8>, buf: &mut zmij::Buffer, v: Real) {
    out.extend_from_slice(buf.format(v).as_bytes());
}

/// Appends the CSV rows of `samples` (no header) to `out`, one line per sample.
pub fn format_rows(samples: &[Sample], diagnostics: bool, out: &mut Vec<u8>) {
    let mut buf = zmij::Buffer::new();
    out.reserve(samples.len() * BYTES_PER_ROW);
    for s in samples {
        let v = mandatory_values(s);
        push_real(out, &mut buf, v[0]);
        for &x in &v[1..] {
            out.push(b',');
            push_real(out, &mut buf, x);
        }
        if diagnostics {
            out.push(b',');
            push_real(out, &mut buf, s.theta_hat_norm);
            out.push(b',');
            push_real(out, &mut buf, s.delta_hat);
        }
        out.push(b'\n');
    }
}

/// The whole CSV text of `trace` (header and rows). Blocks of rows are formatted on up to
/// `threads` threads (0: as many as the machine has, at most 4) and joined in order, so the
/// text does not depend on the thread count.
pub fn format_trace(trace: &Trace, diagnostics: bool, threads: usize) -> Vec<u8> {
    let samples = &trace.samples;
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get().min(4)),
        n => n,
    };
    let mut out = header_line(diagnostics).into_bytes();
    if threads <= 1 || samples.len() < PARALLEL_FROM {
        format_rows(samples, diagnostics, &mut out);
        return out;
    }
    // One contiguous range of blocks per thread; the first range is appended in place.
    let per = samples.len().div_ceil(threads);
    let parts: Vec<&[Sample]> = samples.chunks(per).collect();
    let rest: Vec<Vec<u8>> = std::thread::scope(|scope| {
        let handles: Vec<_> = parts[1..]
            .iter()
            .map(|part| {
                scope.spawn(move || {
                    let mut v = Vec::new();
                    format_rows(part, diagnostics, &mut v);
                    v
                })
            })
            .collect();
        format_rows(parts[0], diagnostics, &mut out);
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    out.reserve(rest.iter().map(Vec::len).sum());
    for r in rest {
        out.extend_from_slice(&r);
    }
    out
}

/// Writes `trace` as CSV: the [`TRACE_HEADER`] columns, then, if `diagnostics`, the
/// [`DIAGNOSTIC_HEADER`] columns; one row per sample. `u1,u2` are `u_cmd`, `qu1,qu2` are
/// `v_app`. Numbers are in their shortest round-trip form; the text is formatted in memory
/// (on several threads for long traces, [`format_trace`]) and written in one call.
pub fn write_trace<W: Write>(mut w: W, trace: &Trace, diagnostics: bool) -> Result<(), CsvError> {
    let text = format_trace(trace, diagnostics, 0);
    w.write_all(&text)?;
    w.flush()?;
    Ok(())
}

/// A CSV trace formatted while it is recorded: blocks of rows are formatted on a thread of
/// its own as the samples arrive and written to a sink (a file, or memory), so that
/// formatting and writing overlap the simulation producing them. Feed it as an observer of
/// the run, then [`finish`](StreamingCsv::finish) it.
///
/// The blocks of samples go back to the recording thread once formatted, and the thread
/// formats every block into the same buffer: after the first blocks neither thread touches
/// fresh memory, so the formatting does not slow the simulation with page faults. If the
/// thread cannot be started, the rows are formatted and written by the caller as they come.
pub struct StreamingCsv<W: Write + Send + 'static> {
    diagnostics: bool,
    pending: Vec<Sample>,
    stream: Stream<W>,
}

/// Where a [`StreamingCsv`]'s blocks go.
enum Stream<W: Write + Send + 'static> {
    /// To the formatting thread (`tx` is `None` once it has stopped early because its sink
    /// failed); emptied blocks come back on `back`.
    Thread {
        tx: Option<std::sync::mpsc::Sender<Vec<Sample>>>,
        back: std::sync::mpsc::Receiver<Vec<Sample>>,
        worker: std::thread::JoinHandle<std::io::Result<W>>,
    },
    /// Formatted and written on the caller's thread (the thread could not start).
    Inline {
        sink: W,
        buf: Vec<u8>,
        error: Option<std::io::Error>,
    },
}

/// Bytes reserved per row of a block: 16 numbers of at most 24 bytes with their separators.
const BYTES_PER_ROW: usize = 24 * (TRACE_HEADER.len() + 2);

/// The formatting thread: takes its sink, then formats each block into one reused buffer,
/// writes it, and hands the emptied block back.
fn formatter<W: Write>(
    diagnostics: bool,
    sink: std::sync::mpsc::Receiver<W>,
    rx: std::sync::mpsc::Receiver<Vec<Sample>>,
    give_back: std::sync::mpsc::Sender<Vec<Sample>>,
) -> std::io::Result<W> {
    let mut sink = sink
        .recv()
        .map_err(|_| std::io::Error::other("the trace formatter got no sink"))?;
    let mut out = header_line(diagnostics).into_bytes();
    out.reserve(ROWS_PER_BLOCK * BYTES_PER_ROW);
    for mut block in rx {
        format_rows(&block, diagnostics, &mut out);
        sink.write_all(&out)?;
        out.clear();
        block.clear();
        // the recorder may be done already; the block is then simply freed
        let _ = give_back.send(block);
    }
    sink.write_all(&out)?;
    sink.flush()?;
    Ok(sink)
}

impl<W: Write + Send + 'static> StreamingCsv<W> {
    /// A streaming writer of a trace with or without the diagnostic columns into `sink`:
    /// the header, then the rows, written in blocks of [`ROWS_PER_BLOCK`] rows (`sink` needs
    /// no buffering of its own).
    pub fn to_sink(diagnostics: bool, sink: W) -> StreamingCsv<W> {
        let (sink_tx, sink_rx) = std::sync::mpsc::channel::<W>();
        let (tx, rx) = std::sync::mpsc::channel::<Vec<Sample>>();
        let (give_back, back) = std::sync::mpsc::channel::<Vec<Sample>>();
        let spawned = std::thread::Builder::new()
            .name("trace-csv".into())
            .spawn(move || formatter(diagnostics, sink_rx, rx, give_back));
        // the sink is handed over only to a running thread: if there is none, it is still
        // here (in the send error) and the rows are formatted on this thread
        let stream = match spawned {
            Ok(worker) => match sink_tx.send(sink) {
                Ok(()) => Stream::Thread {
                    tx: Some(tx),
                    back,
                    worker,
                },
                Err(std::sync::mpsc::SendError(sink)) => Self::inline(diagnostics, sink),
            },
            Err(_) => Self::inline(diagnostics, sink),
        };
        StreamingCsv {
            diagnostics,
            pending: Vec::with_capacity(ROWS_PER_BLOCK),
            stream,
        }
    }

    /// Formatting on the caller's thread, the header written already.
    fn inline(diagnostics: bool, mut sink: W) -> Stream<W> {
        let error = sink.write_all(header_line(diagnostics).as_bytes()).err();
        Stream::Inline {
            sink,
            buf: Vec::new(),
            error,
        }
    }

    /// Adds the next sample (row).
    pub fn push(&mut self, s: &Sample) {
        self.pending.push(*s);
        if self.pending.len() == ROWS_PER_BLOCK {
            self.hand_over();
        }
    }

    /// Sends the pending block on (or formats it here), an emptied one taking its place.
    fn hand_over(&mut self) {
        match &mut self.stream {
            Stream::Thread {
                tx: Some(tx), back, ..
            } => {
                let fresh = back
                    .try_recv()
                    .unwrap_or_else(|_| Vec::with_capacity(ROWS_PER_BLOCK));
                let block = std::mem::replace(&mut self.pending, fresh);
                if tx.send(block).is_err() {
                    // the thread stopped (its sink failed): `finish` says why
                    if let Stream::Thread { tx, .. } = &mut self.stream {
                        *tx = None;
                    }
                }
            }
            Stream::Thread { tx: None, .. } => self.pending.clear(),
            Stream::Inline { sink, buf, error } => {
                if error.is_none() {
                    format_rows(&self.pending, self.diagnostics, buf);
                    *error = sink.write_all(buf).err();
                    buf.clear();
                }
                self.pending.clear();
            }
        }
    }

    /// Writes the rows still pending and returns the sink, which has received the whole
    /// text, header first: the same bytes as [`format_trace`] of the samples pushed. An
    /// error of the sink (e.g. a full disk) is returned here, whenever it happened.
    pub fn finish(mut self) -> std::io::Result<W> {
        if !self.pending.is_empty() {
            self.hand_over();
        }
        match self.stream {
            Stream::Thread { tx, worker, .. } => {
                drop(tx);
                worker.join().unwrap_or_else(|_| {
                    Err(std::io::Error::other("the trace formatting thread failed"))
                })
            }
            Stream::Inline {
                mut sink, error, ..
            } => match error {
                Some(e) => Err(e),
                None => sink.flush().map(|()| sink),
            },
        }
    }
}

impl<W: Write + Send + 'static> helictl_sim::simulation::Observer for StreamingCsv<W> {
    fn on_sample(&mut self, _k: usize, s: &Sample) {
        self.push(s);
    }
}

/// Reads a trace written by [`write_trace`] (or any CSV with the [`TRACE_HEADER`] columns, in
/// any order; unknown columns are ignored; absent diagnostic columns read as 0).
///
/// `sample_period` is `t[1] − t[0]`, or 0 for fewer than two rows.
pub fn read_trace<R: Read>(r: R) -> Result<Trace, CsvError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(r);
    let headers = rdr.headers()?.clone();
    let find = |name: &str| headers.iter().position(|h| h == name);

    let idx = trace_columns(find).map_err(|missing| CsvError::MissingColumns { missing })?;
    let diag_idx = DIAGNOSTIC_HEADER.map(find);

    let mut samples = Vec::new();
    let mut record = csv::StringRecord::new();
    while rdr.read_record(&mut record)? {
        let line = record.position().map_or(0, |p| p.line());
        let cell = |col: usize, name: &str| -> Result<Real, CsvError> {
            let text = record.get(col).unwrap_or("");
            text.parse::<Real>().map_err(|_| CsvError::BadNumber {
                line,
                column: name.to_string(),
                value: text.to_string(),
            })
        };
        let mut v = [0.0; COLUMNS];
        for ((val, &col), name) in v.iter_mut().zip(&idx).zip(TRACE_HEADER) {
            *val = cell(col, name)?;
        }
        let diag = v[TRACE_HEADER.len()..].iter_mut().zip(diag_idx);
        for ((val, col), name) in diag.zip(DIAGNOSTIC_HEADER) {
            if let Some(col) = col {
                *val = cell(col, name)?;
            }
        }
        samples.push(sample_from_columns(v));
    }
    let sample_period = sample_period(&samples);
    Ok(Trace {
        sample_period,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sample `k` at t = k ms, its other columns `f(1)` to `f(15)` in that order.
    fn timed_sample(k: usize, mut f: impl FnMut(usize) -> f64) -> Sample {
        sample_from_columns(core::array::from_fn(|j| {
            if j == 0 { k as f64 * 0.001 } else { f(j) }
        }))
    }

    fn awkward_trace() -> Trace {
        let specials = [
            0.1,
            -0.0,
            1e-300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            1.0 / 3.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -123456.789e10,
        ];
        let samples = (0..25)
            .map(|k| {
                let f = |j: usize| {
                    let base = specials[(k + j) % specials.len()];
                    if j.is_multiple_of(3) {
                        base
                    } else {
                        base * (k as f64 + 0.7)
                    }
                };
                timed_sample(k, f)
            })
            .collect();
        Trace {
            sample_period: 0.001,
            samples,
        }
    }

    /// The previous writer: `{:?}` per number through a `BufWriter`.
    fn write_trace_debug_fmt(trace: &Trace, diagnostics: bool) -> Vec<u8> {
        use std::io::Write;
        let mut out = Vec::new();
        out.write_all(TRACE_HEADER.join(",").as_bytes()).unwrap();
        if diagnostics {
            write!(out, ",{}", DIAGNOSTIC_HEADER.join(",")).unwrap();
        }
        out.write_all(b"\n").unwrap();
        for s in &trace.samples {
            for (i, v) in mandatory_values(s).iter().enumerate() {
                if i > 0 {
                    out.write_all(b",").unwrap();
                }
                write!(out, "{v:?}").unwrap();
            }
            if diagnostics {
                write!(out, ",{:?},{:?}", s.theta_hat_norm, s.delta_hat).unwrap();
            }
            out.write_all(b"\n").unwrap();
        }
        out
    }

    /// A long trace of awkward values: random bit patterns (every exponent, subnormals,
    /// NaN payloads, infinities), the specials, and the kind of values a run records.
    fn random_trace(n: usize) -> Trace {
        let mut step = helictl_testkit::seq::lcg(0x853c_49e6_748f_ea9b);
        let mut next = move || {
            let state = step();
            state ^ (state >> 29)
        };
        let specials = awkward_trace().samples;
        let samples = (0..n)
            .map(|k| {
                let f = |j: usize| match (k + j) % 4 {
                    0 => f64::from_bits(next()),
                    1 => (next() >> 11) as f64 / (1u64 << 53) as f64 - 0.5,
                    2 => k as f64 * 0.001,
                    _ => bits(&specials[k % specials.len()])[j % 16] as f64,
                };
                timed_sample(k, f)
            })
            .collect();
        Trace {
            sample_period: 0.001,
            samples,
        }
    }

    #[test]
    fn fast_writer_keeps_the_previous_writers_values() {
        // The shortest round-trip text of the fast path may be spelled differently from
        // `{:?}` (e.g. 1e15 for 1000000000000000.0); the values it reads back as are the same,
        // bit for bit (NaN as NaN), on every thread count.
        for trace in [awkward_trace(), random_trace(30_000)] {
            for diagnostics in [false, true] {
                let old = write_trace_debug_fmt(&trace, diagnostics);
                let old = read_trace(old.as_slice()).unwrap();
                let mut new = Vec::new();
                write_trace(&mut new, &trace, diagnostics).unwrap();
                for threads in [1, 2, 3, 7] {
                    assert_eq!(format_trace(&trace, diagnostics, threads), new, "{threads}");
                }
                let mut streamed = StreamingCsv::to_sink(diagnostics, Vec::new());
                for x in &trace.samples {
                    streamed.push(x);
                }
                assert_eq!(streamed.finish().unwrap(), new);
                let new = read_trace(new.as_slice()).unwrap();
                assert_eq!(new.samples.len(), trace.samples.len());
                for (k, (a, b)) in old.samples.iter().zip(&new.samples).enumerate() {
                    for (x, y) in bits(a).into_iter().zip(bits(b)) {
                        let (x, y) = (f64::from_bits(x), f64::from_bits(y));
                        assert!(
                            x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
                            "row {k}: {x:?} vs {y:?}"
                        );
                    }
                }
            }
        }
    }

    /// A sink that takes `room` bytes and then fails, as a full disk does.
    struct FullDisk {
        taken: Vec<u8>,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.taken.len() + buf.len() > self.room {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "no space left on device",
                ));
            }
            self.taken.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn streaming_gives_the_same_bytes_at_every_block_boundary() {
        // block ends, recycled blocks and the last partial block: the sink receives exactly
        // what the one-buffer formatter writes, whatever the row count
        let trace = random_trace(4 * ROWS_PER_BLOCK + 3);
        for n in [
            0,
            1,
            ROWS_PER_BLOCK - 1,
            ROWS_PER_BLOCK,
            ROWS_PER_BLOCK + 1,
            4 * ROWS_PER_BLOCK + 3,
        ] {
            let part = Trace {
                sample_period: trace.sample_period,
                samples: trace.samples[..n].to_vec(),
            };
            // on the formatting thread, and on the caller's (as when no thread can start)
            let on_thread = StreamingCsv::to_sink(true, Vec::new());
            let inline = StreamingCsv {
                diagnostics: true,
                pending: Vec::new(),
                stream: StreamingCsv::inline(true, Vec::new()),
            };
            for mut streamed in [on_thread, inline] {
                for x in &part.samples {
                    streamed.push(x);
                }
                let got = streamed.finish().unwrap();
                assert_eq!(got, format_trace(&part, true, 1), "{n} rows");
                assert_eq!(read_trace(got.as_slice()).unwrap().samples.len(), n);
            }
        }
    }

    #[test]
    fn a_failing_sink_is_reported_by_finish_and_nothing_panics() {
        let trace = random_trace(3 * ROWS_PER_BLOCK);
        // fails in the header, in the first block, in a later block, at the last write
        let full = format_trace(&trace, false, 1).len();
        for room in [10, 1000, 2 * ROWS_PER_BLOCK * 100, full - 1] {
            let mut streamed = StreamingCsv::to_sink(
                false,
                FullDisk {
                    taken: Vec::new(),
                    room,
                },
            );
            for x in &trace.samples {
                streamed.push(x);
            }
            let err = streamed.finish().err().expect("the sink filled up");
            assert_eq!(err.kind(), std::io::ErrorKind::StorageFull, "room {room}");
        }
        // with room for all of it, the same sink succeeds
        let mut streamed = StreamingCsv::to_sink(
            false,
            FullDisk {
                taken: Vec::new(),
                room: full,
            },
        );
        for x in &trace.samples {
            streamed.push(x);
        }
        assert_eq!(streamed.finish().unwrap().taken.len(), full);
    }

    /// The CSV text of `awkward_trace()`, with or without the diagnostic columns.
    fn awkward_csv(diagnostics: bool) -> Vec<u8> {
        let mut buf = Vec::new();
        write_trace(&mut buf, &awkward_trace(), diagnostics).unwrap();
        buf
    }

    fn bits(s: &Sample) -> Vec<u64> {
        let mut v: Vec<u64> = mandatory_values(s).iter().map(|x| x.to_bits()).collect();
        v.push(s.theta_hat_norm.to_bits());
        v.push(s.delta_hat.to_bits());
        v
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let trace = awkward_trace();
        let back = read_trace(awkward_csv(true).as_slice()).unwrap();
        assert_eq!(back.samples.len(), trace.samples.len());
        for (a, b) in trace.samples.iter().zip(&back.samples) {
            assert_eq!(bits(a), bits(b));
        }
        assert_eq!(back.sample_period.to_bits(), 0.001f64.to_bits());
    }

    #[test]
    fn header_is_exact() {
        let text = String::from_utf8(awkward_csv(false)).unwrap();
        assert_eq!(
            text.lines().next().unwrap(),
            "t,theta,psi,theta_dot,psi_dot,theta_d,psi_d,z11,z12,c,u1,u2,qu1,qu2"
        );
        assert_eq!(text.lines().count(), 26);

        let text = String::from_utf8(awkward_csv(true)).unwrap();
        assert_eq!(
            text.lines().next().unwrap(),
            "t,theta,psi,theta_dot,psi_dot,theta_d,psi_d,z11,z12,c,u1,u2,qu1,qu2,\
             theta_hat_norm,delta_hat"
        );
    }

    #[test]
    fn without_diagnostics_they_read_as_zero() {
        let trace = awkward_trace();
        let back = read_trace(awkward_csv(false).as_slice()).unwrap();
        assert!(
            back.samples
                .iter()
                .all(|s| s.theta_hat_norm == 0.0 && s.delta_hat == 0.0)
        );
        assert_eq!(back.samples[3].u_cmd, trace.samples[3].u_cmd);
        assert_eq!(back.samples[3].v_app, trace.samples[3].v_app);
    }

    #[test]
    fn columns_in_any_order_with_extras() {
        let csv = "extra,qu2,qu1,u2,u1,c,z12,z11,psi_d,theta_d,psi_dot,theta_dot,psi,theta,t,delta_hat\n\
                   x,14,13,12,11,10,9,8,7,6,5,4,3,2,0.5,99\n\
                   y,14,13,12,11,10,9,8,7,6,5,4,3,2,0.75,98\n";
        let tr = read_trace(csv.as_bytes()).unwrap();
        assert_eq!(tr.samples.len(), 2);
        let s = tr.samples[0];
        assert_eq!(s.t, 0.5);
        assert_eq!(s.x, [2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.qd, [6.0, 7.0]);
        assert_eq!(s.z1, [8.0, 9.0]);
        assert_eq!(s.c, 10.0);
        assert_eq!(s.u_cmd, [11.0, 12.0]);
        assert_eq!(s.v_app, [13.0, 14.0]);
        assert_eq!(s.delta_hat, 99.0);
        assert_eq!(s.theta_hat_norm, 0.0);
        assert_eq!(tr.sample_period, 0.25);
    }

    #[test]
    fn missing_columns_are_all_named() {
        let header: Vec<&str> = TRACE_HEADER
            .iter()
            .copied()
            .filter(|c| *c != "z12" && *c != "qu2")
            .collect();
        let csv = format!("{}\n", header.join(","));
        let err = read_trace(csv.as_bytes()).unwrap_err();
        match &err {
            CsvError::MissingColumns { missing } => assert_eq!(missing, &["z12", "qu2"]),
            other => panic!("unexpected error {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("z12") && msg.contains("qu2"), "{msg}");
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let mut text = String::from_utf8(awkward_csv(false)).unwrap();
        // Corrupt the `c` cell of the third data row (line 4 of the file).
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let mut cells: Vec<String> = lines[3].split(',').map(str::to_string).collect();
        cells[9] = "oops".into();
        lines[3] = cells.join(",");
        text = lines.join("\n");
        let err = read_trace(text.as_bytes()).unwrap_err();
        match &err {
            CsvError::BadNumber {
                line,
                column,
                value,
            } => {
                assert_eq!(*line, 4);
                assert_eq!(column, "c");
                assert_eq!(value, "oops");
            }
            other => panic!("unexpected error {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("line 4") && msg.contains("`c`"), "{msg}");
    }

    #[test]
    fn malformed_inputs_do_not_panic() {
        let header = TRACE_HEADER.join(",");
        let inputs: Vec<Vec<u8>> = vec![
            Vec::new(),
            b"\n\n".to_vec(),
            b"\xff\xfe,\x00".to_vec(),
            format!("{header}\n1,2\n").into_bytes(),
            format!("{header}\n{}\n", ["1"; 15].join(",")).into_bytes(),
            format!("{header}\n\"unterminated,1\n").into_bytes(),
            format!("{header}\n{}\n", ["\u{3b8}"; 14].join(",")).into_bytes(),
            format!("{header}\n{}\n", [""; 14].join(",")).into_bytes(),
        ];
        for input in inputs {
            let _ = read_trace(input.as_slice());
        }
        // Header only: an empty trace, not an error.
        let tr = read_trace(format!("{header}\n").as_bytes()).unwrap();
        assert!(tr.samples.is_empty());
        assert_eq!(tr.sample_period, 0.0);
    }

    #[test]
    fn wrong_field_count_is_a_csv_error() {
        let header = TRACE_HEADER.join(",");
        let err = read_trace(format!("{header}\n1,2\n").as_bytes()).unwrap_err();
        assert!(matches!(err, CsvError::Csv(_)), "{err:?}");
    }

    #[test]
    fn io_errors_surface_as_io() {
        struct Failing;
        impl Read for Failing {
            fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("disk on fire"))
            }
        }
        let err = read_trace(Failing).unwrap_err();
        assert!(matches!(err, CsvError::Io(_)), "{err:?}");
        assert!(err.to_string().contains("disk on fire"));
    }
}
