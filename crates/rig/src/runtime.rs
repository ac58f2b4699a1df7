//! The real-time loop of `helictl fly`: one [`ControlPath`] (the same sensor model,
//! controller and actuator chain as `helictl run`) driven against a [`Rig`].
//!
//! Per sample, in order:
//!
//! 1. wait: a host-paced rig waits for the next absolute deadline ([`Pacer`]); a rig-paced
//!    rig's read blocks until its next sample;
//! 2. read the encoder counts; the rig's sample index k gives `t_k = (k − k_0)·Ts` and the
//!    periods since the last sample (more than one when measurements were lost);
//! 3. the encoder model turns counts into angles and filtered rates (as offline);
//! 4. the supervisor checks the measured angles and rates; the controller computes `u_cmd`
//!    from `(t_k, y_k, q_d(t_k))`;
//! 5. the scenario's `[excitation]` dither is added (as offline), the supervisor clamps and
//!    slew-limits the result (or, once stopping, replaces it by the ramp to 0 V), and the
//!    actuator chain quantizes it;
//! 6. the command is written (voltages, or level indices on a level channel) answering
//!    sample k, and the row of sample k is recorded.
//!
//! The run stops when the scenario's duration is reached (`completed`), on SIGINT/SIGTERM
//! (`interrupted`), on a supervisor trip (`safety:<limit>`), when the rig reports its
//! watchdog expired (`watchdog`), when too many consecutive measurements are lost or the rig
//! goes silent (`rig-lost`), or when the controller's output is not finite (`non-finite`).
//! The voltages then ramp to 0 over `safety.ramp_ms` (blind, on the monotonic clock, when
//! the rig is silent; not at all when the rig's watchdog has already set 0 V) and
//! [`Rig::stop`] is called, even if the loop panics. Nothing in the loop allocates: each row goes to the caller's [`RowSink`] (one
//! sample late, once the next reading has said what the rig applied and whether its
//! watchdog refused the command), and the histograms never grow.
//!
//! The rig's own report of its watchdog is the truest cause and is checked first: a stalled
//! controller comes back to measurements that both show a gap and carry the watchdog bit.
//! After the watchdog the rig is at 0 V and refuses commands, so there is no ramp
//! ([`StopRamp::None`]); a silent rig gets a blind ramp ([`StopRamp::Blind`]).

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use hdrhistogram::Histogram;
use helictl_control::ending::{StopCause, Termination};
use helictl_control::path::{ControlPath, Step};
use helictl_control::trace::Sample;
use helictl_core::Real;
use helictl_core::plant::State;
use helictl_scenario::SafetyConfig;
use serde::Serialize;

use crate::clock::{Pacer, now_ns, sleep_until};
use crate::net::{NetCounts, NetStats, Percentiles, latency_histogram};
use crate::rig::{Actuation, Pacing, Reading, Rig, RigError, RigInfo};
use crate::supervisor::{Supervisor, SupervisorState};

/// Settings of one flight.
#[derive(Debug, Clone, PartialEq)]
pub struct FlyConfig {
    /// Controlled time (s); the stop ramp follows.
    pub duration: Real,
    /// The supervisor's limits.
    pub safety: SafetyConfig,
    /// Busy-wait this long before each host-paced deadline (ns; 0: sleep only).
    pub spin_ns: u64,
}

/// The loop's timing (`summary.json` → `timing`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingReport {
    /// Who set the pace.
    pub pacing: Pacing,
    /// Sample period (s).
    pub period: Real,
    /// Loop iterations (rows).
    pub steps: u64,
    /// Steps whose command went out after the next sample was due, plus missed periods.
    pub deadline_misses: u64,
    /// Periods skipped: overrun deadlines (host-paced) or samples never received (rig-paced).
    pub missed_periods: u64,
    /// Of [`missed_periods`](TimingReport::missed_periods), those skipped between the arming
    /// sample and the first row (the arming round trip and the supervisor's checks): they
    /// leave no gap in the trace, which starts at its first row.
    pub arming_missed_periods: u64,
    /// Wake-up lateness (ns): after the deadline (host-paced), or after the earliest arrival
    /// the rig's sample clock allows, estimated from the best arrival seen (rig-paced).
    pub lateness_ns: Percentiles,
    /// From the sample in hand to the command written (ns).
    pub compute_ns: Percentiles,
}

/// Bytes per second in each direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rates {
    /// Controller → rig.
    pub tx: Real,
    /// Rig → controller.
    pub rx: Real,
}

/// The link's counters and rates (`summary.json` → `network`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NetworkReport {
    /// Datagram counts.
    #[serde(flatten)]
    pub counts: NetCounts,
    /// `lost / (received + reordered + lost)`: the share of measurements that never arrived.
    pub loss_rate: Real,
    /// Payload bytes per second.
    pub payload_bytes_per_s: Rates,
    /// Bytes per second on the wire (datagrams plus IPv4 and UDP headers).
    pub wire_bytes_per_s: Rates,
    /// Round trip measured by the rig, from sending a measurement to applying the command
    /// that answers it (ns).
    pub rtt_ns: Percentiles,
}

impl NetworkReport {
    /// The report of `s` over `seconds` of flight.
    pub fn new(s: &NetStats, seconds: Real) -> Self {
        let per_s = |b: u64| b as Real / seconds.max(1e-9);
        let c = s.counts;
        NetworkReport {
            counts: c,
            loss_rate: c.lost as Real / ((c.received + c.reordered + c.lost) as Real).max(1.0),
            payload_bytes_per_s: Rates {
                tx: per_s(s.payload_bytes[0]),
                rx: per_s(s.payload_bytes[1]),
            },
            wire_bytes_per_s: Rates {
                tx: per_s(s.wire_bytes[0]),
                rx: per_s(s.wire_bytes[1]),
            },
            rtt_ns: s.rtt_ns,
        }
    }
}

/// One row of a flight, as the runtime hands it to its [`RowSink`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlightRow {
    /// The row: the measurement, the control step and, when the rig reports what it
    /// applied over the period that followed, that voltage as `v_app` (otherwise the
    /// voltage sent).
    pub sample: Sample,
    /// The rig refused this row's command: it reported its watchdog expired (its outputs
    /// at 0 V, `v_app` then 0), so the voltage sent never reached the motors.
    pub refused: bool,
    /// What the loop knew of the row besides the trace: supervisor, timing, network.
    pub info: RowInfo,
}

/// The names of [`FlightRow::info_columns`], in order (the fields of a flight's
/// supervisor, timing and network channels in its MCAP log and live stream).
pub const INFO_HEADER: [&str; 7] = [
    "refused",
    "stopping",
    "limited",
    "lateness_ns",
    "compute_ns",
    "periods",
    "lost",
];

/// What the loop knew of a row besides the trace, at no cost to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RowInfo {
    /// The supervisor was stopping (the ramp to 0 V) at this row.
    pub stopping: bool,
    /// The supervisor's clamp or slew limit changed this row's command.
    pub limited: bool,
    /// Wake-up lateness of the row (ns; see [`TimingReport::lateness_ns`]).
    pub lateness_ns: u64,
    /// From the sample in hand to the command written (ns).
    pub compute_ns: u64,
    /// Periods since the previous row (1; more when samples were missed).
    pub periods: u64,
    /// Measurements the network lost so far ([`Rig::measurements_lost`]).
    pub lost: u64,
}

impl FlightRow {
    /// The row's [`INFO_HEADER`] values as numbers (a flag is 0 or 1).
    pub fn info_columns(&self) -> [Real; INFO_HEADER.len()] {
        let i = &self.info;
        let flag = |b: bool| Real::from(u8::from(b));
        [
            flag(self.refused),
            flag(i.stopping),
            flag(i.limited),
            i.lateness_ns as Real,
            i.compute_ns as Real,
            i.periods as Real,
            i.lost as Real,
        ]
    }
}

/// Where a flight's rows go, one call per row in time order, from the real-time loop: an
/// implementation must not block for long (hand the row to another thread to write it).
/// A row is handed over once the next measurement has told what the rig applied, so the
/// sink is one row behind the loop.
pub trait RowSink {
    /// Takes the next row.
    fn row(&mut self, row: &FlightRow);
}

/// Keeps the rows in memory (reserve room beforehand for a loop that allocates nothing).
impl RowSink for Vec<FlightRow> {
    fn row(&mut self, row: &FlightRow) {
        self.push(*row);
    }
}

/// How the voltages went to 0 V when the flight stopped (`summary.json` → `stop_ramp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopRamp {
    /// The ramp over `safety.ramp_ms` ran against measurements: its rows are in the trace.
    Recorded,
    /// The rig went silent: the ramp was sent blind, one command per period on the
    /// monotonic clock, and has no rows (no measurement came back).
    Blind,
    /// No ramp: the rig's watchdog had already driven its outputs to 0 V (it refuses
    /// commands until a new handshake), the rig was never armed, or writing to it failed.
    None,
}

impl StopRamp {
    /// What the ramp was, in words (`summary.json` → `stop_ramp_message`).
    pub fn message(self) -> &'static str {
        match self {
            StopRamp::Recorded => {
                "the voltages ramped to 0 V over safety.ramp_ms; the ramp's rows are in the trace"
            }
            StopRamp::Blind => {
                "the rig went silent: the ramp to 0 V was sent without measurements and is not in the trace"
            }
            StopRamp::None => {
                "no ramp: the rig was already at 0 V (its watchdog expired, or it was never armed) or could not be written to"
            }
        }
    }
}

/// What a flight produced (its rows went to the [`RowSink`]).
#[derive(Debug, Clone)]
pub struct FlyOutcome {
    /// Rows handed to the sink, the stop ramp included.
    pub rows: usize,
    /// Rows before the stop began (the controlled part, on which metrics are computed).
    pub controlled_rows: usize,
    /// Rows whose command the rig refused ([`FlightRow::refused`]).
    pub refused_rows: usize,
    /// Why it ended.
    pub reason: Termination,
    /// Sample time at which the stop began (s).
    pub stopped_at: Real,
    /// How the voltages went to 0 V.
    pub ramp: StopRamp,
    /// How much the supervisor's clamp and slew limit changed the controller's commands.
    pub supervisor: crate::supervisor::Changes,
    /// The rig.
    pub rig: RigInfo,
    /// Timing.
    pub timing: TimingReport,
    /// Wall-clock seconds from arming to the end of the ramp.
    pub wall_time: Real,
}

/// A live view of the loop for a status line, written with relaxed atomic stores (no
/// locks, no allocation) and read by another thread.
#[derive(Debug, Default)]
pub struct Live {
    t: AtomicU64,
    err: AtomicU64,
    v: [AtomicU64; 2],
    /// Measurements lost on the network so far (never arrived; see [`Rig::measurements_lost`]).
    pub lost: AtomicU64,
    /// Periods the loop never saw so far (lost, superseded or skipped).
    pub missed_periods: AtomicU64,
    /// Rows so far.
    pub steps: AtomicU64,
}

impl Live {
    fn store(&self, t: Real, err: Real, v: [Real; 2]) {
        self.t.store(t.to_bits(), Ordering::Relaxed);
        self.err.store(err.to_bits(), Ordering::Relaxed);
        self.v[0].store(v[0].to_bits(), Ordering::Relaxed);
        self.v[1].store(v[1].to_bits(), Ordering::Relaxed);
    }
    /// `(t, ‖z1‖, v_app)` of the latest row.
    pub fn snapshot(&self) -> (Real, Real, [Real; 2]) {
        let f = |a: &AtomicU64| Real::from_bits(a.load(Ordering::Relaxed));
        (f(&self.t), f(&self.err), [f(&self.v[0]), f(&self.v[1])])
    }
}

/// Why a flight could not start.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    /// The rig could not be opened or refused the session.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The rig's terms do not fit the scenario.
    #[error("{0}")]
    Mismatch(String),
}

/// Flies `control` against `rig` (see the module docs), handing every row to `sink` as the
/// flight goes. `stop` is polled every sample (the signal handler's flag); `live`, if
/// given, is updated every sample.
pub fn fly(
    rig: &mut dyn Rig,
    control: &mut ControlPath,
    cfg: &FlyConfig,
    stop: &AtomicBool,
    live: Option<&Live>,
    sink: &mut dyn RowSink,
) -> Result<FlyOutcome, FlyError> {
    crate::clock::precise_timers();
    let info = rig.open()?;
    if let Some(m) = rig.encoder_mount() {
        control.encoder_model.mount(&m);
    }
    let ts = control.sample_period;
    if (info.sample_period - ts).abs() > 1e-9 {
        let _ = rig.stop();
        return Err(FlyError::Mismatch(format!(
            "the rig samples every {} s but the scenario's sim.sample_period is {} s",
            info.sample_period, ts
        )));
    }
    let result = catch_unwind(AssertUnwindSafe(|| {
        let mut l = Loop::new(&info, control, cfg, ts, sink);
        l.run(rig, stop, live);
        l.finish()
    }));
    // However the loop ended, the rig's outputs go to 0 V.
    let stopped = rig.stop();
    let l = match result {
        Ok(l) => l,
        Err(panic) => resume_unwind(panic),
    };
    Ok(outcome(l, info, ts, stopped))
}

/// The outcome of a finished loop, a failure to stop the rig reported if nothing else was.
fn outcome(l: Finished, info: RigInfo, ts: Real, stopped: Result<(), RigError>) -> FlyOutcome {
    let mut reason = l.reason.clone().unwrap_or(Termination::Completed);
    if let (Err(e), Termination::Completed) = (&stopped, &reason) {
        reason = Termination::Stopped {
            t: l.stopped_at,
            cause: StopCause::Failed(format!("stopping the rig: {e}")),
        };
    }
    let timing = TimingReport {
        pacing: info.pacing,
        period: ts,
        steps: l.rows as u64,
        deadline_misses: l.deadline_misses + l.missed_periods,
        missed_periods: l.missed_periods,
        arming_missed_periods: l.arming_missed_periods,
        lateness_ns: Percentiles::of(&l.lateness),
        compute_ns: Percentiles::of(&l.compute),
    };
    FlyOutcome {
        rows: l.rows,
        controlled_rows: l.controlled_rows.unwrap_or(l.rows),
        refused_rows: l.refused_rows,
        reason,
        stopped_at: l.stopped_at,
        ramp: l.ramp,
        supervisor: l.changes,
        rig: info,
        timing,
        wall_time: l.wall_ns as Real * 1e-9,
    }
}

/// What the loop leaves behind, owned.
struct Finished {
    rows: usize,
    refused_rows: usize,
    last_t: Real,
    reason: Option<Termination>,
    stopped_at: Real,
    controlled_rows: Option<usize>,
    ramp: StopRamp,
    changes: crate::supervisor::Changes,
    lateness: Histogram<u64>,
    compute: Histogram<u64>,
    deadline_misses: u64,
    missed_periods: u64,
    arming_missed_periods: u64,
    wall_ns: u64,
}

/// A sample in hand: the rig's reading and where it falls in the flight.
struct InHand {
    r: Reading,
    lateness: u64,
    /// Periods since the last reading (more than one when samples were missed).
    periods: u64,
    t: Real,
    y: State,
}

struct Loop<'a> {
    control: &'a mut ControlPath,
    cfg: &'a FlyConfig,
    ts: Real,
    ts_ns: u64,
    pacing: Pacing,
    /// The rig reads the quantizer's level indices ([`RigInfo::takes_levels`]).
    takes_levels: bool,
    supervisor: Supervisor,
    best_offset: Option<i128>,
    sink: &'a mut dyn RowSink,
    /// The last row and its rig sample index, held until the next reading tells what the
    /// rig applied over its period.
    held: Option<(u64, FlightRow)>,
    /// The rig sample index of the first row, and of the last reading.
    sample0: Option<u64>,
    last_sample: u64,
    n_samples: u64,
    out: Finished,
}

impl<'a> Loop<'a> {
    fn new(
        info: &RigInfo,
        control: &'a mut ControlPath,
        cfg: &'a FlyConfig,
        ts: Real,
        sink: &'a mut dyn RowSink,
    ) -> Self {
        let supervisor = Supervisor::new(&cfg.safety, control.actuator.v_max(), ts);
        Loop {
            control,
            cfg,
            ts,
            ts_ns: (ts * 1e9).round() as u64,
            pacing: info.pacing,
            takes_levels: info.takes_levels,
            supervisor,
            best_offset: None,
            sink,
            held: None,
            sample0: None,
            last_sample: 0,
            n_samples: (cfg.duration / ts).round() as u64,
            out: Finished {
                rows: 0,
                refused_rows: 0,
                last_t: 0.0,
                reason: None,
                stopped_at: 0.0,
                controlled_rows: None,
                ramp: StopRamp::Recorded,
                changes: Default::default(),
                lateness: latency_histogram(),
                compute: latency_histogram(),
                deadline_misses: 0,
                missed_periods: 0,
                arming_missed_periods: 0,
                wall_ns: 0,
            },
        }
    }

    fn finish(mut self) -> Finished {
        self.release_held(None);
        self.out.changes = self.supervisor.changes();
        self.out
    }

    /// A stop for `cause` at `t` (see [`stop_with`](Self::stop_with)).
    fn stop(&mut self, cause: StopCause, t: Real) {
        self.stop_with(Termination::Stopped { t, cause }, t);
    }

    /// The first reason to stop wins; the supervisor begins its ramp.
    fn stop_with(&mut self, reason: Termination, t: Real) {
        if self.out.reason.is_none() {
            self.out.reason = Some(reason);
            self.out.stopped_at = t;
            self.out.controlled_rows = Some(self.out.rows + usize::from(self.held.is_some()));
        }
        self.supervisor.begin_stop();
    }

    /// A stop before the first row: nothing was armed, so there is no ramp.
    fn refuse_start(&mut self, cause: StopCause) {
        self.out.reason = Some(Termination::Stopped { t: 0.0, cause });
        self.out.ramp = StopRamp::None;
    }

    /// What the rig applies for the voltages `v` the control path just produced (with the
    /// quantizer's level indices, for a rig that takes them).
    fn actuation(&self, v: [Real; 2]) -> Actuation {
        Actuation {
            volts: v,
            levels: if self.takes_levels {
                self.control.level_indices()
            } else {
                [None; 2]
            },
        }
    }

    fn read(
        &mut self,
        rig: &mut dyn Rig,
        pacer: &mut Option<Pacer>,
    ) -> Result<(Reading, u64), RigError> {
        let (deadline, lateness) = match pacer {
            Some(p) => {
                let tick = p.wait();
                self.out.missed_periods += tick.missed;
                (tick.index, Some(tick.lateness_ns))
            }
            None => (0, None),
        };
        let r = rig.read(deadline)?;
        let lateness = lateness.unwrap_or_else(|| {
            // Rig-paced: the arrival relative to the best arrival the sample clock allows.
            let offset = i128::from(r.received_ns) - i128::from(r.sample) * i128::from(self.ts_ns);
            let best = *self.best_offset.get_or_insert(offset);
            let best = best.min(offset);
            self.best_offset = Some(best);
            (offset - best) as u64
        });
        Ok((r, lateness))
    }

    fn run(&mut self, rig: &mut dyn Rig, stop: &AtomicBool, live: Option<&Live>) {
        let mut pacer = (self.pacing == Pacing::Host)
            .then(|| Pacer::new(now_ns() + self.ts_ns, self.ts_ns, self.cfg.spin_ns));
        if !self.arm(rig, &mut pacer) {
            return;
        }
        let start = now_ns();
        loop {
            if stop.load(Ordering::Relaxed) && self.supervisor.state() == SupervisorState::Armed {
                self.stop(StopCause::Interrupted, self.out.last_t);
            }
            let Some(s) = self.next_sample(rig, &mut pacer) else {
                break;
            };
            self.check_stops(&s);
            let limited_before = self.supervisor.changes().samples;
            let step = self.control_step(&s);
            let limited = self.supervisor.changes().samples > limited_before;
            let written = self.write_and_record(rig, &s, &step, live, limited);
            if let Err(e) = written {
                self.out.ramp = StopRamp::None;
                self.stop(StopCause::Failed(e), s.t);
                break;
            }
            if self.supervisor.state() == SupervisorState::Stopped {
                break;
            }
        }
        self.out.wall_ns = now_ns() - start;
    }

    /// Arms: one sample, 0 V commanded, the supervisor's checks. False (the reason set)
    /// when the rig cannot be armed.
    fn arm(&mut self, rig: &mut dyn Rig, pacer: &mut Option<Pacer>) -> bool {
        let first = match self.read(rig, pacer) {
            Ok((r, _)) => r,
            Err(e) => {
                self.refuse_start(lost_or_failed(e));
                return false;
            }
        };
        let y0 = self.control.measure_counts(first.counts, 1);
        let zero = self.control.hold(0.0, [0.0; 2]).v_app();
        let arm = rig
            .write(first.sample, &self.actuation(zero))
            .and_then(|_| rig.arm())
            .map_err(|e| e.to_string());
        if let Err(m) = arm {
            self.refuse_start(StopCause::Failed(m));
            return false;
        }
        if let Err(e) = self.supervisor.arm(&y0) {
            let limit = match &e {
                crate::supervisor::ArmError::Outside { limit, .. } => *limit,
                crate::supervisor::ArmError::NotZero(_) => "arm",
            };
            self.refuse_start(StopCause::Safety(limit));
            return false;
        }
        self.control.encoder_model.reset();
        self.last_sample = first.sample;
        true
    }

    /// The next sample: read, the periods it skipped counted, the row held back until now
    /// settled with what the rig reports it applied, the counts turned into a measurement.
    /// `None` when the rig went silent or failed (after the blind ramp).
    fn next_sample(&mut self, rig: &mut dyn Rig, pacer: &mut Option<Pacer>) -> Option<InHand> {
        let (r, lateness) = match self.read(rig, pacer) {
            Ok(x) => x,
            Err(e) => {
                let cause = lost_or_failed(e);
                let silent = cause == StopCause::RigLost;
                self.stop(cause, self.out.last_t);
                if silent && self.supervisor.state() == SupervisorState::Stopping {
                    self.out.ramp = StopRamp::Blind;
                    self.blind_ramp(rig, self.last_sample);
                } else {
                    self.out.ramp = StopRamp::None;
                }
                return None;
            }
        };
        self.release_held(Some(&r));
        let periods = r.sample.saturating_sub(self.last_sample).max(1);
        self.last_sample = r.sample;
        if self.pacing == Pacing::Rig && periods > 1 {
            self.out.missed_periods += periods - 1;
        }
        if self.sample0.is_none() {
            // everything skipped so far lies before the first row
            self.out.arming_missed_periods = self.out.missed_periods;
        }
        let k0 = *self.sample0.get_or_insert(r.sample);
        let t = (r.sample - k0) as Real * self.ts;
        let y = self
            .control
            .measure_counts(r.counts, periods.min(u64::from(u32::MAX)) as u32);
        Some(InHand {
            r,
            lateness,
            periods,
            t,
            y,
        })
    }

    /// Every reason to stop at this sample, the truest first: the rig's own report of its
    /// watchdog, then the gap in its samples, the end, the supervisor's limits.
    fn check_stops(&mut self, s: &InHand) {
        if s.r.watchdog {
            // a gap seen a sample earlier was the same stall: the rig's report is the cause
            if let Some(Termination::Stopped { cause, .. }) = &mut self.out.reason
                && *cause == StopCause::RigLost
            {
                *cause = StopCause::Watchdog;
            }
            self.stop(StopCause::Watchdog, s.t);
            // the rig's outputs are at 0 V and it refuses commands: nothing to ramp
            if self.supervisor.state() == SupervisorState::Stopping {
                self.supervisor.halt();
                self.out.ramp = StopRamp::None;
            }
        }
        // the first row's gap is the arming's (a rig confirms it within one read timeout)
        let first_row = self.sample0 == Some(s.r.sample);
        if !first_row && s.periods - 1 > u64::from(self.cfg.safety.max_lost) {
            self.stop(StopCause::RigLost, s.t);
        }
        if s.r.sample - self.sample0.unwrap_or(s.r.sample) >= self.n_samples {
            self.stop_with(Termination::Completed, s.t);
        }
        if self.supervisor.state() == SupervisorState::Armed
            && let Some(trip) = self.supervisor.check(&s.y)
        {
            self.stop(StopCause::Safety(trip.name()), s.t);
        }
    }

    /// One control step while armed, the supervisor as its stage; once stopping (or after
    /// a non-finite number), the supervisor's ramp without a command.
    fn control_step(&mut self, s: &InHand) -> Step {
        if self.supervisor.state() == SupervisorState::Armed {
            match self.control.step(s.t, &s.y, None, &mut self.supervisor) {
                Ok(step) => return step,
                Err(e) => self.stop_with(e.into(), s.t),
            }
        }
        let u = self.supervisor.filter([0.0; 2]);
        self.control.hold(s.t, u)
    }

    /// Writes the step's command answering the sample, times it, and holds its row back
    /// until the next reading.
    fn write_and_record(
        &mut self,
        rig: &mut dyn Rig,
        s: &InHand,
        step: &Step,
        live: Option<&Live>,
        limited: bool,
    ) -> Result<(), String> {
        let v = step.v_app();
        let written = rig
            .write(s.r.sample, &self.actuation(v))
            .map_err(|e| e.to_string());
        let done = now_ns();
        let compute = done.saturating_sub(s.r.received_ns);
        self.out.lateness.saturating_record(s.lateness.max(1));
        self.out.compute.saturating_record(compute.max(1));
        if s.lateness + compute > self.ts_ns {
            self.out.deadline_misses += 1;
        }
        let y = &s.y;
        let mut row = FlightRow {
            sample: Sample::new(s.t, y.to_array(), step),
            refused: false,
            info: RowInfo {
                stopping: self.supervisor.state() != SupervisorState::Armed,
                limited,
                lateness_ns: s.lateness,
                compute_ns: compute,
                periods: s.periods,
                lost: rig.measurements_lost(),
            },
        };
        if s.r.watchdog {
            // the rig refuses every command after its watchdog: its outputs stay at 0 V
            row.refused = true;
            row.sample.v_app = [0.0; 2];
        }
        let z1 = row.sample.z1;
        self.held = Some((s.r.sample, row));
        self.out.last_t = s.t;
        if let Some(live) = live {
            live.store(s.t, (z1[0] * z1[0] + z1[1] * z1[1]).sqrt(), v);
            live.steps.fetch_add(1, Ordering::Relaxed);
            live.missed_periods
                .store(self.out.missed_periods, Ordering::Relaxed);
            live.lost.store(row.info.lost, Ordering::Relaxed);
        }
        written
    }

    /// Hands the held row to the sink, settled with `next`, the reading that followed it:
    /// the voltage the rig reports it held over the row's period (when `next` is the very
    /// next sample), and refused if the rig's watchdog had expired.
    fn release_held(&mut self, next: Option<&Reading>) {
        let Some((k, mut row)) = self.held.take() else {
            return;
        };
        if let Some(r) = next {
            if r.sample == k + 1
                && let Some(a) = r.applied
            {
                row.sample.v_app = a;
            }
            if r.watchdog {
                row.refused = true;
                row.sample.v_app = [0.0; 2];
            }
        }
        self.out.refused_rows += usize::from(row.refused);
        self.out.rows += 1;
        self.sink.row(&row);
    }

    /// The ramp to 0 V without measurements, one command per period on the monotonic
    /// clock, for a rig that went silent (its watchdog is the other safeguard).
    fn blind_ramp(&mut self, rig: &mut dyn Rig, last_sample: u64) {
        let mut next = now_ns();
        let mut k = last_sample;
        while self.supervisor.state() == SupervisorState::Stopping {
            let u = self.supervisor.filter([0.0; 2]);
            let v = self.control.hold(0.0, u).v_app();
            k += 1;
            let _ = rig.write(k, &self.actuation(v));
            next += self.ts_ns;
            sleep_until(next);
        }
    }
}

fn lost_or_failed(e: RigError) -> StopCause {
    match e {
        RigError::Timeout(_) => StopCause::RigLost,
        e => StopCause::Failed(e.to_string()),
    }
}
