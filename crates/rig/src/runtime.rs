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
//! Whatever the reason, the voltages then ramp to 0 over `safety.ramp_ms` (blind, on the
//! monotonic clock, when the rig is silent) and [`Rig::stop`] is called, even if the loop
//! panics. Nothing in the loop allocates: the trace has room for every row beforehand and
//! the histograms never grow.

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use hdrhistogram::Histogram;
use helictl_control::ending::{StopCause, Termination};
use helictl_control::path::ControlPath;
use helictl_control::trace::{Sample, Trace};
use helictl_core::Real;
use helictl_scenario::SafetyConfig;
use serde::Serialize;

use crate::clock::{Pacer, now_ns, sleep_until};
use crate::net::{NetCounts, NetStats, Percentiles, latency_histogram};
use crate::protocol::{Command, Encoding};
use crate::rig::{Pacing, Reading, Rig, RigError, RigInfo};
use crate::supervisor::{Supervisor, SupervisorState};

/// Settings of one flight.
#[derive(Debug, Clone, PartialEq)]
pub struct FlyConfig {
    /// Controlled time (s); the stop ramp follows.
    pub duration: Real,
    /// The command encoding.
    pub encoding: Encoding,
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
    /// `lost / (received + lost)`.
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
            loss_rate: c.lost as Real / ((c.received + c.lost) as Real).max(1.0),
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

/// What a flight produced.
#[derive(Debug, Clone)]
pub struct FlyOutcome {
    /// One row per sample flown (angles and rates as measured), the stop ramp included.
    pub trace: Trace,
    /// Rows before the stop began (the controlled part, on which metrics are computed).
    pub controlled_rows: usize,
    /// Why it ended.
    pub reason: Termination,
    /// Sample time at which the stop began (s).
    pub stopped_at: Real,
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
    /// Deadline misses so far.
    pub misses: AtomicU64,
    /// Measurements lost so far.
    pub lost: AtomicU64,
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

/// Flies `control` against `rig` (see the module docs). `stop` is polled every sample (the
/// signal handler's flag); `live`, if given, is updated every sample.
pub fn fly(
    rig: &mut dyn Rig,
    control: &mut ControlPath,
    cfg: &FlyConfig,
    stop: &AtomicBool,
    live: Option<&Live>,
) -> Result<FlyOutcome, FlyError> {
    crate::clock::precise_timers();
    let info = rig.open()?;
    let ts = control.sample_period;
    if (info.sample_period - ts).abs() > 1e-9 {
        let _ = rig.stop();
        return Err(FlyError::Mismatch(format!(
            "the rig samples every {} s but the scenario's sim.sample_period is {} s",
            info.sample_period, ts
        )));
    }
    let result = catch_unwind(AssertUnwindSafe(|| {
        let mut l = Loop::new(&info, control, cfg, ts);
        l.run(rig, stop, live);
        l.finish()
    }));
    // However the loop ended, the rig's outputs go to 0 V.
    let stopped = rig.stop();
    let l = match result {
        Ok(l) => l,
        Err(panic) => resume_unwind(panic),
    };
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
        steps: l.trace.samples.len() as u64,
        deadline_misses: l.deadline_misses + l.missed_periods,
        missed_periods: l.missed_periods,
        arming_missed_periods: l.arming_missed_periods,
        lateness_ns: Percentiles::of(&l.lateness),
        compute_ns: Percentiles::of(&l.compute),
    };
    Ok(FlyOutcome {
        controlled_rows: l.controlled_rows.unwrap_or(l.trace.samples.len()),
        trace: l.trace,
        reason,
        stopped_at: l.stopped_at,
        rig: info,
        timing,
        wall_time: l.wall_ns as Real * 1e-9,
    })
}

/// What the loop leaves behind, owned.
struct Finished {
    trace: Trace,
    reason: Option<Termination>,
    stopped_at: Real,
    controlled_rows: Option<usize>,
    lateness: Histogram<u64>,
    compute: Histogram<u64>,
    deadline_misses: u64,
    missed_periods: u64,
    arming_missed_periods: u64,
    wall_ns: u64,
}

struct Loop<'a> {
    control: &'a mut ControlPath,
    cfg: &'a FlyConfig,
    ts: Real,
    ts_ns: u64,
    pacing: Pacing,
    supervisor: Supervisor,
    best_offset: Option<i128>,
    out: Finished,
}

impl<'a> Loop<'a> {
    fn new(info: &RigInfo, control: &'a mut ControlPath, cfg: &'a FlyConfig, ts: Real) -> Self {
        let supervisor = Supervisor::new(&cfg.safety, control.actuator.v_max(), ts);
        let rows = (cfg.duration / ts).ceil() as usize + supervisor.ramp_steps() as usize + 8;
        Loop {
            control,
            cfg,
            ts,
            ts_ns: (ts * 1e9).round() as u64,
            pacing: info.pacing,
            supervisor,
            best_offset: None,
            out: Finished {
                trace: Trace {
                    sample_period: ts,
                    samples: Vec::with_capacity(rows),
                },
                reason: None,
                stopped_at: 0.0,
                controlled_rows: None,
                lateness: latency_histogram(),
                compute: latency_histogram(),
                deadline_misses: 0,
                missed_periods: 0,
                arming_missed_periods: 0,
                wall_ns: 0,
            },
        }
    }

    fn finish(self) -> Finished {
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
            self.out.controlled_rows = Some(self.out.trace.samples.len());
        }
        self.supervisor.begin_stop();
    }

    fn encode(&self, v: [Real; 2]) -> Result<Command, String> {
        Ok(match self.cfg.encoding {
            Encoding::Float => Command::Float(v),
            Encoding::Levels => {
                let n = self.control.level_indices();
                let mut out = [0i16; 2];
                for i in 0..2 {
                    out[i] = n[i].and_then(|n| i16::try_from(n).ok()).ok_or_else(|| {
                        format!(
                            "channel {i}: {} V is not a level the level channel can carry",
                            v[i]
                        )
                    })?;
                }
                Command::Levels(out)
            }
        })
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
        // Arm: one sample, 0 V commanded, the supervisor's checks.
        let (first, _) = match self.read(rig, &mut pacer) {
            Ok(r) => r,
            Err(e) => {
                self.out.reason = Some(Termination::Stopped {
                    t: 0.0,
                    cause: lost_or_failed(e),
                });
                return;
            }
        };
        let y0 = self.control.measure_counts(first.counts, 1);
        let zero = self.control.hold(0.0, [0.0; 2]).v_app();
        let arm = self
            .encode(zero)
            .and_then(|c| rig.write(first.sample, &c, zero).map_err(|e| e.to_string()))
            .and_then(|_| rig.arm().map_err(|e| e.to_string()));
        if let Err(m) = arm {
            self.out.reason = Some(Termination::Stopped {
                t: 0.0,
                cause: StopCause::Failed(m),
            });
            return;
        }
        if let Err(e) = self.supervisor.arm(&y0) {
            let limit = match &e {
                crate::supervisor::ArmError::Outside { limit, .. } => *limit,
                crate::supervisor::ArmError::NotZero(_) => "arm",
            };
            self.out.reason = Some(Termination::Stopped {
                t: 0.0,
                cause: StopCause::Safety(limit),
            });
            return;
        }
        self.control.encoder_model.reset();
        let n_samples = (self.cfg.duration / self.ts).round() as u64;
        let mut sample0: Option<u64> = None;
        let mut last_sample = first.sample;
        let start = now_ns();
        loop {
            if stop.load(Ordering::Relaxed) && self.supervisor.state() == SupervisorState::Armed {
                let t = self.out.trace.samples.last().map_or(0.0, |s| s.t);
                self.stop(StopCause::Interrupted, t);
            }
            let (r, lateness) = match self.read(rig, &mut pacer) {
                Ok(x) => x,
                Err(e) => {
                    let t = self.out.trace.samples.last().map_or(0.0, |s| s.t);
                    self.stop(lost_or_failed(e), t);
                    self.blind_ramp(rig, last_sample);
                    break;
                }
            };
            let periods = r.sample.saturating_sub(last_sample).max(1);
            last_sample = r.sample;
            if self.pacing == Pacing::Rig && periods > 1 {
                self.out.missed_periods += periods - 1;
            }
            if sample0.is_none() {
                // everything skipped so far lies before the first row
                self.out.arming_missed_periods = self.out.missed_periods;
            }
            let k0 = *sample0.get_or_insert(r.sample);
            let t = (r.sample - k0) as Real * self.ts;
            let y = self
                .control
                .measure_counts(r.counts, periods.min(u64::from(u32::MAX)) as u32);
            if periods - 1 > u64::from(self.cfg.safety.max_lost) {
                self.stop(StopCause::RigLost, t);
            }
            if r.watchdog {
                self.stop(StopCause::Watchdog, t);
            }
            if r.sample - k0 >= n_samples {
                self.stop_with(Termination::Completed, t);
            }
            if self.supervisor.state() == SupervisorState::Armed
                && let Some(trip) = self.supervisor.check(&y)
            {
                self.stop(StopCause::Safety(trip.name()), t);
            }
            // One control step while armed, the supervisor as its stage; once stopping (or
            // after a non-finite number), the supervisor's ramp without a command.
            let step = if self.supervisor.state() == SupervisorState::Armed {
                match self.control.step(t, &y, None, &mut self.supervisor) {
                    Ok(step) => Some(step),
                    Err(e) => {
                        self.stop_with(e.into(), t);
                        None
                    }
                }
            } else {
                None
            };
            let step = step.unwrap_or_else(|| {
                let u = self.supervisor.filter([0.0; 2]);
                self.control.hold(t, u)
            });
            let v = step.v_app();
            let written = self
                .encode(v)
                .and_then(|c| rig.write(r.sample, &c, v).map_err(|e| e.to_string()));
            let done = now_ns();
            let compute = done.saturating_sub(r.received_ns);
            self.out.lateness.saturating_record(lateness.max(1));
            self.out.compute.saturating_record(compute.max(1));
            if lateness + compute > self.ts_ns {
                self.out.deadline_misses += 1;
            }
            let sample = Sample::new(t, [y.q1[0], y.q1[1], y.q2[0], y.q2[1]], &step);
            let z1 = sample.z1;
            self.out.trace.samples.push(sample);
            if let Some(live) = live {
                live.store(t, (z1[0] * z1[0] + z1[1] * z1[1]).sqrt(), v);
                live.steps.fetch_add(1, Ordering::Relaxed);
                live.misses.store(
                    self.out.deadline_misses + self.out.missed_periods,
                    Ordering::Relaxed,
                );
                live.lost.store(self.out.missed_periods, Ordering::Relaxed);
            }
            if let Err(e) = written {
                self.stop(StopCause::Failed(e), t);
                break;
            }
            if self.supervisor.state() == SupervisorState::Stopped {
                break;
            }
        }
        self.out.wall_ns = now_ns() - start;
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
            if let Ok(c) = self.encode(v) {
                let _ = rig.write(k, &c, v);
            }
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
