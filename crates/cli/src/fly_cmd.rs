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
use helictl_rig::realtime::{self, RealtimeReport};
use helictl_rig::rig::Rig;
use helictl_rig::runtime::{self, FlyConfig, Live, NetworkReport, TimingReport};
use helictl_rig::server::{ServeConfig, Server};
use helictl_rig::sim_rig::SimRig;
use helictl_rig::udp::{Terms, UdpRig};
use helictl_scenario::Scenario;
use helictl_sim::run::{self, Summary};
use helictl_sim::simulation::RunReport;
use serde::Serialize;

use crate::commands::{self, Job};
use crate::errors::{CliError, CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic, write_json};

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
    /// The rig: `sim` (in this process) or `udp://HOST:PORT` (a rig speaking the wire
    /// protocol, e.g. `helictl rig serve`).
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
    #[arg(long)]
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
    /// Trace file format: trace.csv or trace.parquet.
    #[arg(long, value_enum, default_value_t)]
    pub format: crate::output::TraceFormat,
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
    Serve(ServeArgs),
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
    #[arg(long, default_value_t = 50.0)]
    pub watchdog_ms: f64,
    /// Injected loss rate on both directions, in [0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Mean length of loss bursts (Gilbert–Elliott, datagrams); default independent losses.
    #[arg(long)]
    pub burst: Option<f64>,
    /// Injected delay on both directions (ms).
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Injected jitter: delays uniform in delay ± jitter (ms).
    #[arg(long, default_value_t = 0.0)]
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
    rig: String,
    channel: &'static str,
    rows: usize,
    controlled_rows: usize,
    timing: TimingReport,
    network: Option<NetworkReport>,
    realtime: RealtimeReport,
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

/// `helictl fly`.
pub fn fly(a: &FlyArgs, quiet: bool) -> CliResult {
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
    let mut control = job.scenario.control_path(&entry).map_err(input)?;
    let encoding = match a.channel {
        Channel::Float => Encoding::Float,
        Channel::Levels => Encoding::Levels,
    };
    if encoding == Encoding::Levels {
        let vmax = s.v_max();
        match control.codec.max_index(vmax[0].max(vmax[1])) {
            None => {
                return Err(input(anyhow!(
                    "--channel levels needs a quantizer with a level set (quantizer.kind = hysteresis, hysteresis-literal, logarithmic or uniform), not `{}`",
                    s.quantizer.kind.name()
                )));
            }
            Some(m) if m > i16::MAX as u64 => {
                return Err(input(anyhow!(
                    "--channel levels: the quantizer has {m} levels below the voltage limit, more than the 16-bit index carries ({}); raise quantizer.u_min or quantizer.epsilon",
                    i16::MAX
                )));
            }
            Some(_) => {}
        }
    }
    if s.sensor.kind == SensorKind::Ideal && !quiet {
        eprintln!(
            "note: a rig measures encoder counts; the controller reads them through the encoder model (sensor.counts_per_rev = {:?}, sensor.rate_cutoff_hz = {}) although sensor.kind = ideal",
            s.sensor.counts_per_rev, s.sensor.rate_cutoff_hz
        );
    }
    let ts = s.sim.sample_period;
    let mut rig: Box<dyn Rig> = if a.rig == "sim" {
        Box::new(SimRig::new(&job.scenario))
    } else if let Some(hostport) = a.rig.strip_prefix("udp://") {
        let addr = hostport
            .to_socket_addrs()
            .ok()
            .and_then(|mut it| it.next())
            .ok_or_else(|| {
                input(anyhow!(
                    "--rig {}: `{hostport}` is not a HOST:PORT address",
                    a.rig
                ))
            })?;
        let terms = Terms {
            sample_period: ts,
            encoding,
            quantizer: s.quantizer,
            v_max: s.v_max(),
            counts_per_rev: s.sensor.counts_per_rev,
        };
        let timeout = f64::from(s.safety.max_lost) * ts;
        let key = a.key.as_deref().map(read_key).transpose()?;
        Box::new(UdpRig::new(addr, terms, timeout, key).map_err(failed)?)
    } else {
        return Err(input(anyhow!(
            "--rig {}: expected `sim` or `udp://HOST:PORT`",
            a.rig
        )));
    };
    let base = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("fly-{}", s.name.replace('/', "_"))));
    ensure_dir(&base).map_err(failed)?;
    let rt = if a.realtime {
        realtime::request()
    } else {
        realtime::not_requested()
    };
    if a.realtime && !quiet {
        eprintln!("realtime: {}", rt.message);
    }
    helictl_rig::signals::install();
    let cfg = FlyConfig {
        duration: s.sim.duration,
        encoding,
        safety: s.safety,
        spin_ns: a.spin_us.saturating_mul(1000),
    };
    let live = Arc::new(Live::default());
    let done = Arc::new(AtomicBool::new(false));
    let status = (!quiet).then(|| {
        let (live, done) = (live.clone(), done.clone());
        std::thread::spawn(move || status_line(&live, &done, ts))
    });
    let result = runtime::fly(
        rig.as_mut(),
        &mut control,
        &cfg,
        helictl_rig::signals::stop_flag(),
        Some(&live),
    );
    done.store(true, Ordering::Relaxed);
    if let Some(h) = status {
        let _ = h.join();
    }
    let outcome = result.map_err(|e| match e {
        runtime::FlyError::Mismatch(m) => input(anyhow!(m)),
        e => failed(anyhow!(e)),
    })?;
    let net = rig
        .network()
        .map(|n| NetworkReport::new(&n, outcome.wall_time));
    let controlled = Trace {
        sample_period: ts,
        samples: outcome.trace.samples[..outcome.controlled_rows].to_vec(),
    };
    let report = RunReport {
        termination: outcome.reason.clone(),
        samples: outcome.controlled_rows,
        wall_time: outcome.wall_time,
        rhs_evals: 0,
        switches: control.actuator.switches(),
        controller_violations: control.controller.diagnostics().violations,
    };
    let summary = FlySummary {
        run: run::summarize(&job.scenario, &entry, &controlled, &report),
        stop_reason: outcome.reason.name(),
        stop_message: outcome.reason.message(),
        stopped_at: outcome.stopped_at,
        rig: outcome.rig.name.clone(),
        channel: encoding.name(),
        rows: outcome.trace.samples.len(),
        controlled_rows: outcome.controlled_rows,
        timing: outcome.timing.clone(),
        network: net,
        realtime: rt,
    };
    write_outputs(&base, &job, &outcome.trace, &summary, a.format)?;
    if !quiet {
        print_flight(&summary, &base);
    }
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

fn write_outputs(
    dir: &Path,
    job: &Job,
    trace: &Trace,
    summary: &FlySummary,
    format: crate::output::TraceFormat,
) -> CliResult {
    let path = dir.join(format!("trace.{}", format.extension()));
    crate::output::write_trace_file(&path, trace, format).map_err(failed)?;
    write_json(&dir.join("summary.json"), summary).map_err(failed)?;
    write_atomic(
        &dir.join("scenario.toml"),
        job.resolved().to_resolved_toml().as_bytes(),
    )
    .map_err(failed)?;
    Ok(())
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
        let lost = live.lost.load(Ordering::Relaxed);
        let _ = write!(
            err,
            "\rt = {t:7.3} s  |z1| = {e:.2e} rad  V = [{:+6.2}, {:+6.2}]  misses {}  loss {:.1} %   ",
            v[0],
            v[1],
            live.misses.load(Ordering::Relaxed),
            100.0 * lost as f64 / ((steps + lost) as f64).max(1.0)
        );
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
    let mut server = Server::bind(&s, cfg).map_err(|e| match e {
        helictl_rig::server::ServeError::Config(m) => input(anyhow!(m)),
        e => failed(anyhow!(e)),
    })?;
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
    println!("listening on {addr}");
    let _ = std::io::stdout().flush();
    helictl_rig::signals::install();
    let summary = server
        .serve(helictl_rig::signals::stop_flag())
        .map_err(failed)?;
    if !quiet {
        println!(
            "rig stopped: {} sessions, {} measurements sent, {} commands applied, {} late, {} malformed, {} bad tags, {} stale, {} foreign, {} refused unarmed, {} watchdog expiries",
            summary.sessions,
            summary.measurements_sent,
            summary.commands_applied,
            summary.late,
            summary.malformed,
            summary.bad_tag,
            summary.stale,
            summary.foreign,
            summary.unarmed,
            summary.watchdog_expiries
        );
    }
    Ok(())
}
