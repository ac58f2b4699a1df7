//! `helictl fly` (the scenario's controller against a rig in real time) and `helictl rig
//! serve` (a virtual rig on a UDP port). The loop, the supervisor, the protocol and the
//! virtual rig live in helictl-rig; this module parses flags and writes the outputs.

use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::anyhow;
use clap::{Args, Subcommand, ValueEnum};
use helictl_control::sensor::SensorKind;
use helictl_control::trace::Trace;
use helictl_rig::faults::FaultConfig;
use helictl_rig::protocol::Encoding;
use helictl_rig::quanser::{self as quanser_rig, QuanserRig};
use helictl_rig::realtime::{self, RealtimeReport};
use helictl_rig::rig::Rig;
use helictl_rig::runtime::{self, FlightRow, FlyConfig, Live, NetworkReport, TimingReport};
use helictl_rig::server::{ServeConfig, Server};
use helictl_rig::sim_rig::{LockstepRig, SimRig};
use helictl_rig::udp::{Terms, UdpRig};
use helictl_scenario::Scenario;
use helictl_sim::run::{self, Summary};
use helictl_sim::simulation::LoopReport;
use serde::Serialize;

use crate::commands::{self, Job};
use crate::errors::{CliError, CliResult, failed, input};
use crate::outdir::{OutDir, RUN_FILES};
use crate::output::{write_atomic, write_json};

/// The command channel's encoding (`--channel`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Channel {
    /// Two f64 voltages per command.
    Float,
    /// The quantizer's level index per channel (i16).
    Levels,
}

/// The scenario a flight or a virtual rig uses: a file or preset, one of its cases, and
/// `--set` overrides.
// The doc comments of the arguments are clap's `--help` text, written for a terminal
// (`[[case]]`, `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Scenario file or preset name.
    pub scenario: String,
    /// The [[case]] of the scenario (required when it has cases).
    #[arg(long)]
    pub case: Option<String>,
    /// Override a value: --set key.path=value.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `helictl fly`.
// The doc comments of the arguments are clap's `--help` text, written for a terminal
// (`[[case]]`, `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Args)]
pub struct FlyArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The rig: `sim` (in this process, in wall-clock time), `sim:lockstep` (in this
    /// process, one sample period per sample whatever the clock: the samples of
    /// `helictl run --supervisor`), `udp://HOST:PORT` (a rig speaking the wire protocol,
    /// e.g. `helictl rig serve`) or `quanser://CARD_TYPE/ID` (a Quanser HIL card, e.g.
    /// quanser://q2_usb/0, wired as `[rig.quanser]` says; docs/quanser.md).
    #[arg(long)]
    pub rig: String,
    /// Controller name in the scenario (default: its first controller).
    #[arg(long)]
    pub controller: Option<String>,
    /// Output directory (default: out/fly-<scenario>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Command encoding: voltages, or the quantizer's level indices.
    #[arg(long, value_enum, default_value = "float")]
    pub channel: Channel,
    /// Controlled time (s); default the scenario's sim.duration.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Ask for SCHED_FIFO and locked memory (says plainly when not granted).
    #[arg(long)]
    pub realtime: bool,
    /// Busy-wait this many microseconds before each deadline of a host-paced rig.
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Sign every datagram with the key in this file and accept only signed ones (a UDP rig
    /// started with the same key; see docs/protocol.md, "Security").
    #[arg(long)]
    pub key: Option<PathBuf>,
    /// Trace file format: trace.csv, trace.parquet or trace.mcap (recorded as trace.csv
    /// while flying; the MCAP log, with the supervisor, timing and network channels too, is
    /// written beside trace.csv).
    #[arg(long, value_enum, default_value_t)]
    pub format: crate::output::TraceFormat,
    /// Replace the files of an earlier run or flight in the output directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub live: crate::live_cmd::LiveArgs,
}

/// `helictl rig …`.
#[derive(Debug, Args)]
pub struct RigArgs {
    #[command(subcommand)]
    command: RigCommand,
}

#[derive(Debug, Subcommand)]
enum RigCommand {
    /// Simulate the scenario's true plant in wall-clock time as a rig on a UDP port.
    Serve(Box<ServeArgs>),
    /// Write a new random key for signed datagrams to FILE (mode 0600; never overwrites).
    Keygen {
        /// The key file to create.
        file: PathBuf,
    },
}

/// `helictl rig serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The scenario whose true plant, initial state, encoder, sample period and voltage
    /// limits the rig simulates.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// UDP address to listen on (port 0: any free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:9100")]
    pub listen: SocketAddr,
    /// Log directory: rig.csv, commands.csv, events.jsonl, rig-summary.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Watchdog: with no valid command for this long the outputs go to 0 V (ms).
    #[arg(long, default_value_t = 50.0, allow_negative_numbers = true)]
    pub watchdog_ms: f64,
    /// Injected loss rate on both directions, in [0, 1).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub loss: f64,
    /// Mean length of loss bursts (Gilbert–Elliott, datagrams); default independent losses.
    #[arg(long)]
    pub burst: Option<f64>,
    /// Injected delay on both directions (ms).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub delay_ms: f64,
    /// Injected jitter: delays uniform in delay ± jitter (ms).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub jitter_ms: f64,
    /// Seed of the injected faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Exit after this many sessions have ended (default: serve until SIGINT/SIGTERM).
    #[arg(long)]
    pub sessions: Option<u32>,
    /// Accept only datagrams signed with the key in this file (required to listen on a
    /// non-loopback address unless --insecure; see docs/protocol.md, "Security").
    #[arg(long)]
    pub key: Option<PathBuf>,
    /// Allow listening on a non-loopback address without a key (anyone who reaches the port
    /// could then drive the rig).
    #[arg(long)]
    pub insecure: bool,
    /// Ask for SCHED_FIFO and locked memory for the rig's loop (says plainly when not
    /// granted).
    #[arg(long)]
    pub realtime: bool,
    #[command(flatten)]
    pub live: crate::live_cmd::LiveArgs,
    /// The samples' log: rig.csv only, or rig.mcap beside it (true state, voltages held and
    /// status as MCAP channels, written at exit; needs --out).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: RigLogFormat,
}

/// The format of `rig serve`'s sample log (`--format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RigLogFormat {
    /// `rig.csv`.
    Csv,
    /// `rig.csv` and `rig.mcap`.
    Mcap,
}

/// `summary.json` of a flight: the run's summary (metrics of the controlled part, SPEC §8)
/// and what real time adds.
#[derive(Debug, Serialize)]
struct FlySummary {
    #[serde(flatten)]
    run: Summary,
    stop_reason: String,
    stop_message: String,
    stopped_at: f64,
    stop_ramp: runtime::StopRamp,
    stop_ramp_message: &'static str,
    rig: String,
    channel: &'static str,
    rows: usize,
    controlled_rows: usize,
    refused_rows: usize,
    rows_not_recorded: usize,
    supervisor: helictl_rig::supervisor::Changes,
    timing: TimingReport,
    network: Option<NetworkReport>,
    realtime: RealtimeReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    live: Option<helictl_live::LiveReport>,
}

fn ms_to_ns(flag: &str, ms: f64) -> CliResult<u64> {
    if !(0.0..=60_000.0).contains(&ms) {
        return Err(input(anyhow!(
            "{flag} {ms} is out of range: must be in [0, 60000] ms"
        )));
    }
    Ok((ms * 1e6).round() as u64)
}

/// The single-case scenario of `a` with `extra_sets` applied after its own `--set`s, reduced
/// to `controller` if given.
fn single(
    a: &ScenarioArgs,
    extra_sets: &[String],
    controller: Option<&str>,
) -> CliResult<Scenario> {
    let sets: Vec<String> = a.sets.iter().chain(extra_sets).cloned().collect();
    Scenario::load(&a.scenario, &sets)
        .and_then(|s| s.resolve_single(a.case.as_deref(), controller))
        .map_err(input)
}

/// What a flight needs before it opens the rig.
struct Plan {
    scenario: Scenario,
    job: Job,
    entry: helictl_scenario::ControllerEntry,
    control: helictl_control::path::ControlPath,
    encoding: Encoding,
    base: PathBuf,
}

/// `helictl fly`: plan, open the output folder, fly while recording, summarize.
pub fn fly(a: &FlyArgs, quiet: bool) -> CliResult {
    let mut plan = plan_flight(a, quiet)?;
    let mut rig = make_rig(a, &plan)?;
    let ts = plan.scenario.sim.sample_period;
    let meta = [
        ("scenario".to_string(), plan.scenario.name.clone()),
        ("controller".to_string(), plan.entry.name.clone()),
        ("rig".to_string(), a.rig.clone()),
    ];
    let (stream, live_sink) =
        crate::live_cmd::start(&a.live, ts, quiet, crate::live_cmd::flight(ts, &meta))?.unzip();
    let out = OutDir::claim(&plan.base)?;
    if let Err(e) = out.refuse_others(&RUN_FILES, a.force) {
        out.abandon();
        return Err(e);
    }
    let rt = if a.realtime {
        realtime::request()
    } else {
        realtime::not_requested()
    };
    if a.realtime && !quiet {
        eprintln!("realtime: {}", rt.message);
    }
    let recorder = match Recorder::start(&plan, a.format) {
        Ok(r) => r,
        Err(e) => {
            out.abandon();
            return Err(e);
        }
    };
    let mut sink = crate::live_cmd::Tee {
        recorder: recorder.sink(),
        live: live_sink,
    };
    let flown = fly_recording(a, &mut plan, rig.as_mut(), &mut sink, quiet);
    drop(sink);
    let live = crate::live_cmd::finish(stream);
    let outcome = match flown {
        Ok(o) => o,
        Err(e) => {
            // nothing was flown: no trace, no folder left behind
            recorder.abandon();
            out.abandon();
            return Err(e);
        }
    };
    let rows = recorder.finish(&outcome)?;
    let mut summary = summarize(&plan, rig.as_ref(), &outcome, &rows, rt);
    summary.live = live;
    write_json(&plan.base.join("summary.json"), &summary).map_err(failed)?;
    drop(out);
    if !quiet {
        print_flight(&summary, &plan.base);
    }
    exit_of(&outcome, &plan.base)
}

/// Parses and checks everything about the flight that needs no rig.
fn plan_flight(a: &FlyArgs, quiet: bool) -> CliResult<Plan> {
    let mut sets = Vec::new();
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(input(anyhow!(
                "--duration {d} is out of range: must be finite and > 0 s"
            )));
        }
        sets.push(format!("sim.duration={d}"));
    }
    let s = single(&a.scenario, &sets, a.controller.as_deref())?;
    let job = commands::jobs(&s, true)?.remove(0);
    let entry = job.scenario.controllers[job.controller].clone();
    let control = job.scenario.control_path(&entry).map_err(input)?;
    let encoding = match a.channel {
        Channel::Float => Encoding::Float,
        Channel::Levels => Encoding::Levels,
    };
    if encoding == Encoding::Levels {
        check_level_channel(&s, &control)?;
    }
    if s.sensor.kind == SensorKind::Ideal && !quiet {
        eprintln!(
            "note: a rig measures encoder counts; the controller reads them through the encoder model (sensor.counts_per_rev = {:?}, sensor.rate_cutoff_hz = {}) although sensor.kind = ideal",
            s.sensor.counts_per_rev, s.sensor.rate_cutoff_hz
        );
    }
    let base = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("fly-{}", s.name.replace('/', "_"))));
    Ok(Plan {
        scenario: s,
        job,
        entry,
        control,
        encoding,
        base,
    })
}

/// A level channel needs a quantizer with a level set whose indices fit an i16.
fn check_level_channel(s: &Scenario, control: &helictl_control::path::ControlPath) -> CliResult {
    let vmax = s.v_max();
    match control.codec.max_index(vmax[0].max(vmax[1])) {
        None => Err(input(anyhow!(
            "--channel levels needs a quantizer with a level set (quantizer.kind = hysteresis, hysteresis-literal, logarithmic or uniform), not `{}`",
            s.quantizer.kind.name()
        ))),
        Some(m) if m > i16::MAX as u64 => Err(input(anyhow!(
            "--channel levels: the quantizer has {m} levels below the voltage limit, more than the 16-bit index carries ({}); raise quantizer.u_min or quantizer.epsilon",
            i16::MAX
        ))),
        Some(_) => Ok(()),
    }
}

/// The rig of `--rig` (not opened yet).
fn make_rig(a: &FlyArgs, plan: &Plan) -> CliResult<Box<dyn Rig>> {
    let s = &plan.scenario;
    if a.rig == "sim" {
        return Ok(Box::new(SimRig::new(&plan.job.scenario)));
    }
    if a.rig == "sim:lockstep" {
        return Ok(Box::new(LockstepRig::new(&plan.job.scenario)));
    }
    if a.rig.starts_with("quanser://") {
        // the library is loaded here, before the output folder exists: a missing one is
        // bad input that leaves nothing behind
        let (card, id) =
            quanser_rig::parse_uri(&a.rig).map_err(|m| input(anyhow!("--rig {}: {m}", a.rig)))?;
        // the defaults of an absent section are checked against this scenario too
        let cfg = s.quanser();
        cfg.validate(s.sim.sample_period).map_err(input)?;
        let rig = QuanserRig::new(&card, &id, &cfg, s.sim.sample_period)
            .map_err(|e| input(anyhow!("--rig {}: {e}", a.rig)))?;
        return Ok(Box::new(rig));
    }
    let Some(hostport) = a.rig.strip_prefix("udp://") else {
        return Err(input(anyhow!(
            "--rig {}: expected `sim`, `sim:lockstep`, `udp://HOST:PORT` or `quanser://CARD_TYPE/ID`",
            a.rig
        )));
    };
    let addr = rig_address(&a.rig, hostport)?;
    let terms = Terms {
        sample_period: s.sim.sample_period,
        encoding: plan.encoding,
        quantizer: s.quantizer,
        v_max: s.v_max(),
        counts_per_rev: s.sensor.counts_per_rev,
    };
    let timeout = f64::from(s.safety.max_lost) * s.sim.sample_period;
    let key = a.key.as_deref().map(read_key).transpose()?;
    Ok(Box::new(
        UdpRig::new(addr, terms, timeout, key).map_err(failed)?,
    ))
}

/// The address of `--rig udp://HOST:PORT`: a name that does not resolve and port 0 are
/// bad input, each said as what it is.
fn rig_address(flag: &str, hostport: &str) -> CliResult<SocketAddr> {
    let Some((host, port)) = hostport.rsplit_once(':') else {
        return Err(input(anyhow!(
            "--rig {flag}: `{hostport}` is not a HOST:PORT address (the port is missing)"
        )));
    };
    let port: u16 = port.parse().map_err(|_| {
        input(anyhow!(
            "--rig {flag}: the port `{port}` is not a number in 1..=65535"
        ))
    })?;
    if port == 0 {
        return Err(input(anyhow!(
            "--rig {flag}: port 0 is not a rig's port; give the port the rig listens on (1..=65535)"
        )));
    }
    let host = host.trim_start_matches('[').trim_end_matches(']');
    match (host, port).to_socket_addrs() {
        Ok(mut it) => it.next().ok_or_else(|| {
            input(anyhow!(
                "--rig {flag}: the host name `{host}` has no address"
            ))
        }),
        Err(_) => Err(input(anyhow!(
            "--rig {flag}: the host name `{host}` does not resolve"
        ))),
    }
}

/// Flies with the live status line, every row handed to `sink`.
fn fly_recording(
    a: &FlyArgs,
    plan: &mut Plan,
    rig: &mut dyn Rig,
    sink: &mut dyn runtime::RowSink,
    quiet: bool,
) -> CliResult<runtime::FlyOutcome> {
    let ts = plan.scenario.sim.sample_period;
    helictl_rig::signals::install();
    let cfg = FlyConfig {
        duration: plan.scenario.sim.duration,
        safety: plan.scenario.safety,
        spin_ns: a.spin_us.saturating_mul(1000),
    };
    let live = Arc::new(Live::default());
    let done = Arc::new(AtomicBool::new(false));
    let status = (!quiet).then(|| {
        let (live, done) = (live.clone(), done.clone());
        std::thread::spawn(move || status_line(&live, &done, ts))
    });
    let result = runtime::fly(
        rig,
        &mut plan.control,
        &cfg,
        helictl_rig::signals::stop_flag(),
        Some(&live),
        sink,
    );
    done.store(true, Ordering::Relaxed);
    if let Some(h) = status {
        let _ = h.join();
    }
    result.map_err(|e| match e {
        runtime::FlyError::Mismatch(m) => input(anyhow!(m)),
        runtime::FlyError::Rig(helictl_rig::rig::RigError::Refused(m)) => failed(anyhow!(m)),
        e => failed(anyhow!(e)),
    })
}

/// The flight's `summary.json`.
fn summarize(
    plan: &Plan,
    rig: &dyn Rig,
    outcome: &runtime::FlyOutcome,
    rows: &[FlightRow],
    rt: RealtimeReport,
) -> FlySummary {
    let ts = plan.scenario.sim.sample_period;
    let controlled = Trace {
        sample_period: ts,
        samples: rows[..outcome.controlled_rows.min(rows.len())]
            .iter()
            .map(|r| r.sample)
            .collect(),
    };
    let report = LoopReport {
        termination: outcome.reason.clone(),
        samples: outcome.controlled_rows,
        wall_time: outcome.wall_time,
        rhs_evals: 0,
        switches: plan.control.actuator.switches(),
        controller_violations: plan.control.controller.diagnostics().violations,
        // `supervisor` is the flight summary's own section
        stage_changes: None,
    };
    FlySummary {
        run: run::summarize(&plan.job.scenario, &plan.entry, &controlled, &report),
        stop_reason: outcome.reason.name(),
        stop_message: outcome.reason.message(),
        stopped_at: outcome.stopped_at,
        stop_ramp: outcome.ramp,
        stop_ramp_message: outcome.ramp.message(),
        rig: outcome.rig.name.clone(),
        channel: plan.encoding.name(),
        rows: outcome.rows,
        controlled_rows: outcome.controlled_rows,
        refused_rows: outcome.refused_rows,
        rows_not_recorded: outcome.rows.saturating_sub(rows.len()),
        supervisor: outcome.supervisor,
        timing: outcome.timing.clone(),
        network: rig
            .network()
            .map(|n| NetworkReport::new(&n, outcome.wall_time)),
        realtime: rt,
        live: None,
    }
}

/// The exit of a flight that flew: 0 completed, 3 stopped, 1 failed.
fn exit_of(outcome: &runtime::FlyOutcome, base: &Path) -> CliResult {
    match outcome.reason.exit_code() {
        0 => Ok(()),
        3 => Err(CliError::Stopped(anyhow!(
            "flight stopped: {} (outputs written to {})",
            outcome.reason.message(),
            base.display()
        ))),
        _ => Err(failed(anyhow!(
            "flight failed: {} (outputs written to {})",
            outcome.reason.message(),
            base.display()
        ))),
    }
}

/// How often the recorder writes what it has to the trace file, at the latest.
const FLUSH_EVERY: Duration = Duration::from_millis(100);

/// How often the recorder wakes to take the rows waiting (well within [`FLUSH_EVERY`], a
/// sleep overshooting on a loaded machine included).
const WAKE_EVERY: Duration = Duration::from_millis(40);
const _: () = assert!(2 * WAKE_EVERY.as_millis() < FLUSH_EVERY.as_millis());

/// The flight's recorder: a thread that writes the rows to `trace.csv` as they come,
/// handing the text to the file at least every [`FLUSH_EVERY`], so a flight killed by
/// SIGKILL or a power cut leaves its trace up to the last 0.1 s. Before the first row it
/// writes `scenario.toml` and a `summary.json` marked incomplete with the reason `unknown`,
/// which the flight's own summary replaces at the end: a folder whose flight never
/// finished says so.
struct Recorder {
    tx: std::sync::mpsc::SyncSender<FlightRow>,
    worker: std::thread::JoinHandle<std::io::Result<Vec<FlightRow>>>,
    csv: PathBuf,
    format: crate::output::TraceFormat,
    dir: PathBuf,
}

/// The real-time loop's end of the [`Recorder`]: a bounded channel (allocated once), never
/// blocking; a row that finds it full is counted and lost (`rows_not_recorded`).
struct RecorderSink {
    tx: std::sync::mpsc::SyncSender<FlightRow>,
}

impl runtime::RowSink for RecorderSink {
    fn row(&mut self, row: &FlightRow) {
        let _ = self.tx.try_send(*row);
    }
}

/// `summary.json` of a flight that has not finished (or never did).
#[derive(Serialize)]
struct Unfinished {
    complete: bool,
    stop_reason: &'static str,
    stop_message: String,
    pid: u32,
}

impl Recorder {
    fn start(plan: &Plan, format: crate::output::TraceFormat) -> CliResult<Recorder> {
        let dir = plan.base.clone();
        write_atomic(
            &dir.join("scenario.toml"),
            plan.job.resolved().to_resolved_toml().as_bytes(),
        )
        .map_err(failed)?;
        let unfinished = Unfinished {
            complete: false,
            stop_reason: "unknown",
            stop_message: format!(
                "the flight did not finish: helictl fly (pid {}) was killed or is still flying; trace.csv holds the rows recorded until then",
                std::process::id()
            ),
            pid: std::process::id(),
        };
        write_json(&dir.join("summary.json"), &unfinished).map_err(failed)?;
        let csv = dir.join("trace.csv");
        let file = std::fs::File::create(&csv)
            .map_err(|e| failed(anyhow!("cannot create {}: {e}", csv.display())))?;
        let ts = plan.scenario.sim.sample_period;
        // a second of rows: the writer is never that far behind
        let capacity = ((1.0 / ts) as usize).clamp(1024, 1 << 20);
        let (tx, rx) = std::sync::mpsc::sync_channel::<FlightRow>(capacity);
        let rows = (plan.scenario.sim.duration / ts) as usize + 1024;
        let worker = std::thread::Builder::new()
            .name("flight-recorder".into())
            .spawn(move || record(file, rx, rows.min(1 << 24)))
            .map_err(|e| failed(anyhow!("cannot start the flight recorder: {e}")))?;
        Ok(Recorder {
            tx,
            worker,
            csv,
            format,
            dir,
        })
    }

    fn sink(&self) -> RecorderSink {
        RecorderSink {
            tx: self.tx.clone(),
        }
    }

    /// Nothing was flown: the files written for the flight go again.
    fn abandon(self) {
        drop(self.tx);
        let _ = self.worker.join();
        for n in ["trace.csv", "summary.json", "scenario.toml"] {
            let _ = std::fs::remove_file(self.dir.join(n));
        }
    }

    /// Waits for the last rows to be written and returns them; with `--format parquet` the
    /// trace becomes `trace.parquet`; with `--format mcap`, `trace.mcap` (with the flight's
    /// own channels: supervisor, timing, network) is written beside `trace.csv`, the record
    /// made while flying (a flight cannot be run again to compare).
    fn finish(self, outcome: &runtime::FlyOutcome) -> CliResult<Vec<FlightRow>> {
        drop(self.tx);
        let rows = self
            .worker
            .join()
            .map_err(|_| failed(anyhow!("the flight recorder failed")))?
            .map_err(|e| failed(anyhow!("writing {}: {e}", self.csv.display())))?;
        if self.format != crate::output::TraceFormat::Csv {
            let trace = Trace {
                sample_period: outcome.timing.period,
                samples: rows.iter().map(|r| r.sample).collect(),
            };
            let path = self.dir.join(format!("trace.{}", self.format.extension()));
            if self.format == crate::output::TraceFormat::Mcap {
                let info: Vec<f64> = rows.iter().flat_map(|r| r.info_columns()).collect();
                let extra = helictl_tracefile::mcapio::Extra {
                    channels: &helictl_tracefile::mcapio::FLIGHT_CHANNELS,
                    header: &runtime::INFO_HEADER,
                    values: &info,
                };
                // the log for the viewers; trace.csv stays, the flight's record
                crate::output::write_mcap_with(&path, &trace, extra).map_err(failed)?;
            } else {
                crate::output::write_trace_file(&path, &trace, self.format).map_err(failed)?;
                std::fs::remove_file(&self.csv)
                    .map_err(|e| failed(anyhow!("cannot remove {}: {e}", self.csv.display())))?;
            }
        }
        Ok(rows)
    }
}

/// The recorder's thread: every [`WAKE_EVERY`] it takes the rows waiting, formats each (the
/// trace columns, then `refused`) and writes them in one call, so the file is never more
/// than [`FLUSH_EVERY`] behind; returns the rows. Waking a few times per
/// [`FLUSH_EVERY`] rather than per row keeps it off the real-time loop's core.
fn record(
    mut file: std::fs::File,
    rx: std::sync::mpsc::Receiver<FlightRow>,
    reserve: usize,
) -> std::io::Result<Vec<FlightRow>> {
    use std::sync::mpsc::TryRecvError;
    let mut header = helictl_tracefile::csvio::header_line(true);
    header.pop();
    header.push_str(",refused\n");
    file.write_all(header.as_bytes())?;
    let mut rows = Vec::with_capacity(reserve);
    let mut text = Vec::with_capacity(1 << 16);
    loop {
        std::thread::sleep(WAKE_EVERY);
        let open = loop {
            match rx.try_recv() {
                Ok(row) => {
                    helictl_tracefile::csvio::format_rows(
                        std::slice::from_ref(&row.sample),
                        true,
                        &mut text,
                    );
                    text.pop();
                    text.extend_from_slice(if row.refused { b",1\n" } else { b",0\n" });
                    rows.push(row);
                }
                Err(TryRecvError::Empty) => break true,
                Err(TryRecvError::Disconnected) => break false,
            }
        };
        // whole rows only, in one write: a kill leaves complete lines
        file.write_all(&text)?;
        text.clear();
        if !open {
            file.flush()?;
            return Ok(rows);
        }
    }
}

fn print_flight(s: &FlySummary, dir: &Path) {
    let m = &s.run.metrics;
    println!(
        "{} on {}: {} after {} rows ({} controlled); RMS z = [{:.3e}, {:.3e}] rad, {} violations",
        s.run.controller,
        s.rig,
        s.stop_message,
        s.rows,
        s.controlled_rows,
        m.theta.rms,
        m.psi.rms,
        m.violations
    );
    let t = &s.timing;
    println!(
        "  timing ({:?}-paced, {} s): {} deadline misses, {} missed periods ({} while arming); lateness p50/p99/max {}/{}/{} µs; compute p50/p99/max {}/{}/{} µs",
        t.pacing,
        t.period,
        t.deadline_misses,
        t.missed_periods,
        t.arming_missed_periods,
        t.lateness_ns.p50 / 1000,
        t.lateness_ns.p99 / 1000,
        t.lateness_ns.max / 1000,
        t.compute_ns.p50 / 1000,
        t.compute_ns.p99 / 1000,
        t.compute_ns.max / 1000
    );
    if let Some(n) = &s.network {
        println!(
            "  network ({} channel): sent {}, received {}, lost {} ({:.1} %), late {}, stale {}, malformed {}, bad tags {}, foreign {}; payload {:.0}/{:.0} B/s, wire {:.0}/{:.0} B/s (tx/rx); round trip p50/p99 {}/{} µs",
            s.channel,
            n.counts.sent,
            n.counts.received,
            n.counts.lost,
            100.0 * n.loss_rate,
            n.counts.late,
            n.counts.stale,
            n.counts.malformed,
            n.counts.bad_tag,
            n.counts.foreign,
            n.payload_bytes_per_s.tx,
            n.payload_bytes_per_s.rx,
            n.wire_bytes_per_s.tx,
            n.wire_bytes_per_s.rx,
            n.rtt_ns.p50 / 1000,
            n.rtt_ns.p99 / 1000
        );
    }
    println!("  wrote {}", dir.display());
}

/// The width the live status line never exceeds (an 80-column terminal updates it in place).
const STATUS_WIDTH: usize = 79;

/// The live status text: time, ‖z1‖, voltages, periods the loop missed and measurements
/// the network lost (with their share), cut and padded to [`STATUS_WIDTH`] columns.
fn status_text(t: f64, e: f64, v: [f64; 2], missed: u64, lost: u64, steps: u64) -> String {
    let share = 100.0 * lost as f64 / (steps as f64 + lost as f64).max(1.0);
    let mut line = format!(
        "t {t:7.3} s |z1| {e:.2e} V [{:+6.2} {:+6.2}] missed {missed} lost {lost} ({share:.1}%)",
        v[0], v[1]
    );
    line.truncate(
        line.char_indices()
            .nth(STATUS_WIDTH)
            .map_or(line.len(), |(i, _)| i),
    );
    let width = line.chars().count();
    line.extend(std::iter::repeat_n(' ', STATUS_WIDTH - width));
    line
}

/// The one-line live status on stderr, four times a second.
fn status_line(live: &Live, done: &AtomicBool, ts: f64) {
    let mut err = std::io::stderr();
    while !done.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(250));
        let (t, e, v) = live.snapshot();
        let steps = live.steps.load(Ordering::Relaxed);
        if steps == 0 {
            continue;
        }
        let line = status_text(
            t,
            e,
            v,
            live.missed_periods.load(Ordering::Relaxed),
            live.lost.load(Ordering::Relaxed),
            steps,
        );
        let _ = write!(err, "\r{line}");
        let _ = err.flush();
    }
    let _ = ts;
    let _ = writeln!(err);
}

/// `helictl rig …`.
pub fn rig(a: &RigArgs, quiet: bool) -> CliResult {
    match &a.command {
        RigCommand::Serve(s) => serve(s, quiet),
        RigCommand::Keygen { file } => {
            helictl_rig::keyfile::write_new_key(file).map_err(input)?;
            if !quiet {
                println!(
                    "wrote a new key to {} (mode 0600); copy it to the other end over a secure channel (scp) and keep it private",
                    file.display()
                );
            }
            Ok(())
        }
    }
}

fn read_key(path: &Path) -> CliResult<helictl_rig::protocol::Key> {
    helictl_rig::keyfile::read_key(path).map_err(input)
}

fn serve(a: &ServeArgs, quiet: bool) -> CliResult {
    if a.format == RigLogFormat::Mcap && a.out.is_none() {
        return Err(input(anyhow!(
            "--format mcap: the log goes into the log directory: give --out DIR"
        )));
    }
    if !a.listen.ip().is_loopback() && !a.insecure && a.key.is_none() {
        return Err(input(anyhow!(
            "--listen {}: not a loopback address; without a key anyone who reaches the port could drive the rig: pass --key FILE (make one with `helictl rig keygen FILE`), or --insecure to listen there anyway",
            a.listen
        )));
    }
    let key = a.key.as_deref().map(read_key).transpose()?;
    let s = single(&a.scenario, &[], None)?;
    let faults = FaultConfig {
        loss: a.loss,
        burst: a.burst,
        delay_ns: ms_to_ns("--delay-ms", a.delay_ms)?,
        jitter_ns: ms_to_ns("--jitter-ms", a.jitter_ms)?,
    };
    faults.validate().map_err(|e| input(anyhow!(e)))?;
    let watchdog_ns = ms_to_ns("--watchdog-ms", a.watchdog_ms)?;
    if watchdog_ns == 0 {
        return Err(input(anyhow!(
            "--watchdog-ms 0 is out of range: must be > 0"
        )));
    }
    let cfg = ServeConfig {
        listen: a.listen,
        watchdog_ns,
        faults_in: faults,
        faults_out: faults,
        seed: a.seed,
        out: a.out.clone(),
        sessions: a.sessions,
        key,
    };
    let ts = s.sim.sample_period;
    let meta = [("scenario".to_string(), s.name.clone())];
    let (stream, sink) = crate::live_cmd::start(&a.live, ts, quiet, |addr, every| {
        helictl_live::RigStream::start(addr, ts, every, &meta, helictl_live::HubConfig::default())
    })?
    .unzip();
    let mut server = Server::bind(&s, cfg).map_err(|e| match e {
        helictl_rig::server::ServeError::Config(m) => input(anyhow!(m)),
        e => failed(anyhow!(e)),
    })?;
    if let Some(sink) = sink {
        server.set_sink(Box::new(sink));
    }
    let addr = server.local_addr().map_err(failed)?;
    if !quiet {
        match &a.key {
            Some(k) => eprintln!(
                "accepting only datagrams signed with the key in {}",
                k.display()
            ),
            None if !a.listen.ip().is_loopback() => {
                eprintln!("warning: listening on {addr} without authentication (--insecure)")
            }
            None => {}
        }
    }
    if a.realtime {
        let rt = realtime::request();
        if !quiet {
            eprintln!("realtime: {}", rt.message);
        }
    }
    println!("listening on {addr}");
    let _ = std::io::stdout().flush();
    helictl_rig::signals::install();
    let summary = server.serve(helictl_rig::signals::stop_flag());
    drop(server); // its sink: the stream's end
    let live = crate::live_cmd::finish(stream);
    let summary = summary.map_err(failed)?;
    finish_logs(a, live.as_ref())?;
    if !quiet {
        print_serve_summary(&summary, live.as_ref());
    }
    Ok(())
}

/// After serving: the live stream's counters into `rig-summary.json`, and `rig.mcap`.
fn finish_logs(a: &ServeArgs, live: Option<&helictl_live::LiveReport>) -> CliResult {
    if let (Some(l), Some(dir)) = (live, &a.out) {
        add_live_to_rig_summary(&dir.join("rig-summary.json"), l)?;
    }
    if let (RigLogFormat::Mcap, Some(dir)) = (a.format, &a.out) {
        rig_log_as_mcap(&dir.join("rig.csv"), &dir.join("rig.mcap"))?;
    }
    Ok(())
}

/// The virtual rig's closing lines.
fn print_serve_summary(
    summary: &helictl_rig::server::ServeSummary,
    live: Option<&helictl_live::LiveReport>,
) {
    if let Some(l) = live {
        println!(
            "live: {} viewers, {} messages sent, {} dropped (slow viewers), {} rows dropped",
            l.hub.clients_connected, l.hub.messages_sent, l.hub.messages_dropped, l.rows_dropped
        );
    }
    println!(
        "rig stopped: {} sessions, {} measurements sent, {} commands applied, {} late, {} malformed, {} bad tags, {} stale, {} foreign, {} refused unarmed, {} hellos refused (busy or rejected), {} repeated byes, {} watchdog expiries",
        summary.sessions,
        summary.measurements_sent,
        summary.commands_applied,
        summary.late,
        summary.malformed,
        summary.bad_tag,
        summary.stale,
        summary.foreign,
        summary.unarmed,
        summary.refused,
        summary.bye_repeats,
        summary.watchdog_expiries
    );
}

/// Writes the virtual rig's `rig.csv` again as MCAP (`helictl_tracefile::mcapio::write_rig_log`),
/// every number as read (Rust's parser rounds correctly: bit for bit).
fn rig_log_as_mcap(csv_path: &Path, mcap_path: &Path) -> CliResult {
    let bad = |m: String| failed(anyhow!("{}: {m}", csv_path.display()));
    let mut r = csv::Reader::from_path(csv_path).map_err(|e| bad(e.to_string()))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(str::to_owned)
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| bad(format!("no column {name}")))
    };
    let names = [
        "t",
        "theta",
        "psi",
        "theta_dot",
        "psi_dot",
        "v1",
        "v2",
        "session",
        "sample",
        "armed",
        "watchdog",
    ];
    let idx = names.map(col);
    let mut cols = [0usize; 11];
    for (c, i) in cols.iter_mut().zip(idx) {
        *c = i?;
    }
    let mut samples = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let mut v = [0.0f64; 11];
        for (x, &c) in v.iter_mut().zip(&cols) {
            let text = rec.get(c).unwrap_or("");
            *x = text
                .parse()
                .map_err(|_| bad(format!("line {}: `{text}` is not a number", line + 2)))?;
        }
        samples.push((
            v[0],
            [v[1], v[2], v[3], v[4]],
            [v[5], v[6]],
            [v[7], v[8], v[9], v[10]],
        ));
    }
    let mut bytes = Vec::new();
    helictl_tracefile::mcapio::write_rig_log(&mut bytes, &samples).map_err(failed)?;
    crate::output::write_atomic(mcap_path, &bytes).map_err(failed)
}

/// `rig-summary.json` (written by the rig) gains the live stream's counters as `live`.
fn add_live_to_rig_summary(path: &Path, live: &helictl_live::LiveReport) -> CliResult {
    let text = std::fs::read_to_string(path)
        .map_err(|e| failed(anyhow!("cannot read {}: {e}", path.display())))?;
    let mut v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| failed(anyhow!("{}: {e}", path.display())))?;
    if let Some(o) = v.as_object_mut() {
        o.insert("live".into(), serde_json::to_value(live).map_err(failed)?);
    }
    write_json(path, &v).map_err(failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_line_fits_79_columns_at_its_widest() {
        let widest = status_text(-12345.678, -1.5e-300, [-24.0, -24.0], u64::MAX, u64::MAX, 1);
        assert_eq!(widest.chars().count(), STATUS_WIDTH, "{widest}");
        let usual = status_text(3.25, 1.2e-3, [5.0, -2.5], 12, 3, 3250);
        assert_eq!(usual.chars().count(), STATUS_WIDTH, "{usual}");
        assert!(usual.contains("missed 12 lost 3 (0.1%)"), "{usual}");
    }
}
