//! Run metrics of SPEC §8 as pure functions of a recorded [`Trace`].
//!
//! Notation: the trace has `n` samples `k = 0, …, n−1` at times `t_k`, sample period `Ts`,
//! duration `T = n·Ts`; for an axis `i` (θ or ψ), `z_k = z1_i(t_k)` is the tracking error of
//! Eq. 24, `u_k = u_cmd_i(t_k)` and `v_k = v_app_i(t_k)`; `‖z1_k‖` is the Euclidean norm of both
//! components and `c_k = c(t_k)` the constraint bound of Eq. 28.
//!
//! Integrals use the rectangle rule on the zero-order-hold grid: sample `k` stands for
//! `[t_k, t_k + Ts)`, the period over which the inputs recorded with it were held, so every
//! sample weighs `Ts`. An empty trace gives zeros and `None`, never NaN.

use helictl_core::Real;
use serde::{Deserialize, Serialize};

use helictl_control::trace::{Sample, Trace};

/// One of the two axes of the helicopter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Pitch θ: component 0 of `z1`, `u_cmd` and `v_app`.
    Theta,
    /// Yaw ψ: component 1.
    Psi,
}

impl Axis {
    /// Both axes, in component order.
    pub const ALL: [Axis; 2] = [Axis::Theta, Axis::Psi];

    /// The component index of this axis (θ = 0, ψ = 1).
    pub fn index(self) -> usize {
        match self {
            Axis::Theta => 0,
            Axis::Psi => 1,
        }
    }
}

/// Length of the start window of the `*_start` metrics (s): the first seconds of a run, where
/// the paper compares "oscillations at the beginning" (Fig. 4).
///
/// Two seconds cover the transient of every controller on the paper's scenarios (the proposed
/// control settles in 1.4–2.2 s on `paper-sim` and `paper-ic`) and are short against the
/// reference's period of 2π s, so the window holds the start and little of the steady state.
pub const START_WINDOW: Real = 2.0;

/// Length of the centred moving mean of [`ripple_rms`] (s).
///
/// A tenth of a second passes the reference's trend unchanged (a 0.1 s box filter attenuates
/// a 1 rad/s sine by 0.04 %) and averages out whatever changes faster than 10 Hz: quantizer
/// chatter, the barrier's and the rate filter's fast dynamics.
pub const RIPPLE_WINDOW: Real = 0.1;

/// Settings of the metrics that need a threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsConfig {
    /// Half-width of the settling band on `|z1_i|` (rad). Default 0.005.
    pub settle_band: Real,
    /// Saturation level per axis (V): a sample with `|u_cmd_i| ≥ v_max_i` counts as
    /// saturated. Default `[24, 24]`, the motor limit `V_max`.
    pub v_max: [Real; 2],
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            settle_band: 0.005,
            v_max: [24.0, 24.0],
        }
    }
}

/// The value of one metric, as [`AxisMetrics::values`] gives it: the visitor of the one list
/// of metric fields that the sweep's columns and the report's rows are made from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue {
    /// A real number.
    Real(Real),
    /// A real number that may be absent (a settling time that never happened).
    Optional(Option<Real>),
    /// A count.
    Count(u64),
}

impl MetricValue {
    /// The value as a real number (`None` for an absent one).
    pub fn as_real(self) -> Option<Real> {
        match self {
            MetricValue::Real(x) => Some(x),
            MetricValue::Optional(x) => x,
            MetricValue::Count(n) => Some(n as Real),
        }
    }
}

impl From<Real> for MetricValue {
    fn from(x: Real) -> Self {
        MetricValue::Real(x)
    }
}

impl From<Option<Real>> for MetricValue {
    fn from(x: Option<Real>) -> Self {
        MetricValue::Optional(x)
    }
}

impl From<u64> for MetricValue {
    fn from(n: u64) -> Self {
        MetricValue::Count(n)
    }
}

/// Serialized as the field it was read from (`f64`, `Option<f64>`, `u64`), so a table made
/// of [`MetricValue`]s reads as one made of the fields.
impl Serialize for MetricValue {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            MetricValue::Real(x) => s.serialize_f64(*x),
            MetricValue::Optional(x) => x.serialize(s),
            MetricValue::Count(n) => s.serialize_u64(*n),
        }
    }
}

/// Defines [`AxisMetrics`] and, from the same list of fields, its names and its visitor:
/// a metric added to the struct is a column of `sweep.csv`, `metrics.csv` and `metrics.json`
/// without another edit.
macro_rules! axis_metrics {
    (
        $(#[$sattr:meta])*
        pub struct AxisMetrics {
            $( $(#[$fattr:meta])* pub $f:ident : $t:ty, )*
        }
    ) => {
        $(#[$sattr])*
        pub struct AxisMetrics {
            $( $(#[$fattr])* pub $f: $t, )*
        }

        impl AxisMetrics {
            /// The number of metrics of an axis.
            pub const COUNT: usize = [$(stringify!($f)),*].len();
            /// The metrics' names (their field and serde names), in the order of the struct.
            pub const NAMES: [&'static str; Self::COUNT] = [$(stringify!($f)),*];
            /// The names as columns of a table of both axes, per axis of [`Axis::ALL`]:
            /// `theta.rms`, … (`sweep.csv`).
            pub const DOTTED: [[&'static str; Self::COUNT]; 2] = [
                [$(concat!("theta.", stringify!($f))),*],
                [$(concat!("psi.", stringify!($f))),*],
            ];
            /// The same with an underscore: `theta_rms`, … (`metrics.csv`, `metrics.json`).
            pub const UNDERSCORED: [[&'static str; Self::COUNT]; 2] = [
                [$(concat!("theta_", stringify!($f))),*],
                [$(concat!("psi_", stringify!($f))),*],
            ];
            /// Every metric's value, in the order of [`NAMES`](Self::NAMES).
            pub fn values(&self) -> [MetricValue; Self::COUNT] {
                [$( MetricValue::from(self.$f) ),*]
            }
        }
    };
}

axis_metrics! {
/// The metrics of one axis; see the function of the same name for each definition.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisMetrics {
    /// [`rms`] of `z1_i` (rad).
    pub rms: Real,
    /// [`iae`] (rad·s).
    pub iae: Real,
    /// [`ise`] (rad²·s).
    pub ise: Real,
    /// [`itae`] (rad·s²).
    pub itae: Real,
    /// [`max_abs`] of `z1_i` (rad).
    pub max_abs: Real,
    /// [`rms_last_half`] of `z1_i` (rad).
    pub rms_last_half: Real,
    /// [`settling_time`] into [`MetricsConfig::settle_band`] (s); `None` if never settled.
    pub settling_time: Option<Real>,
    /// [`control_energy`]: energy of the applied voltage `v_app_i`, `∫ v_app² dt` (V²·s);
    /// at most `v_max²·T`.
    pub control_energy: Real,
    /// [`command_energy`]: energy of the unsaturated command `u_cmd_i`, `∫ u_cmd² dt`
    /// (V²·s); unbounded (it grows without limit as the error nears the barrier).
    #[serde(default)]
    pub command_energy: Real,
    /// [`switches`] of `v_app_i`.
    pub switches: u64,
    /// [`switches_per_s`] (1/s).
    pub switches_per_s: Real,
    /// [`saturated_fraction`] of `u_cmd_i` against [`MetricsConfig::v_max`], in `[0, 1]`.
    pub saturated_fraction: Real,
    /// [`tv_per_s`]: total variation of `z1_i` per second over the run (rad/s).
    pub tv_per_s: Real,
    /// [`tv_per_s_start`]: total variation of `z1_i` per second over the first
    /// [`START_WINDOW`] (rad/s).
    pub tv_per_s_start: Real,
    /// [`sign_changes_start`]: sign changes of `z1_i` in the first [`START_WINDOW`].
    pub sign_changes_start: u64,
    /// [`ripple_rms`] of `u_cmd_i` about its [`RIPPLE_WINDOW`] moving mean (V).
    pub u_ripple_rms: Real,
    /// [`ripple_rms`] of `v_app_i` about its [`RIPPLE_WINDOW`] moving mean (V).
    pub v_ripple_rms: Real,
    /// [`v_tv_per_s`]: total variation of `v_app_i` per second over the run (V/s).
    pub v_tv_per_s: Real,
}
}

/// All metrics of a run (the metric part of `summary.json`, SPEC §8).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Metrics {
    /// Pitch axis.
    pub theta: AxisMetrics,
    /// Yaw axis.
    pub psi: AxisMetrics,
    /// Settling time of both axes, `max(t_s,θ, t_s,ψ)`; `None` if either never settles (s).
    pub settling_time: Option<Real>,
    /// [`min_margin`] `min_k (c_k − ‖z1_k‖)` (rad); 0 for an empty trace.
    pub min_margin: Real,
    /// [`violations`]: number of samples with `‖z1_k‖ ≥ c_k`.
    pub violations: u64,
    /// [`first_violation`]: time of the first sample with `‖z1_k‖ ≥ c_k` (s).
    pub first_violation: Option<Real>,
    /// [`duration`] `T = n·Ts` (s).
    pub duration: Real,
    /// Number of samples `n`.
    pub samples: usize,
}

fn z(s: &Sample, axis: Axis) -> Real {
    s.z1[axis.index()]
}

fn z_norm(s: &Sample) -> Real {
    s.z1[0].hypot(s.z1[1])
}

/// `Σ values`, starting from +0 so that an empty sum prints as `0.0`, not `-0.0`.
fn sum(values: impl Iterator<Item = Real>) -> Real {
    values.fold(0.0, |acc, v| acc + v)
}

/// `sum / n`, or 0 when `n = 0`.
fn mean(sum: Real, n: usize) -> Real {
    if n == 0 { 0.0 } else { sum / n as Real }
}

/// Duration of the trace, `T = n·Ts` (s).
pub fn duration(trace: &Trace) -> Real {
    trace.samples.len() as Real * trace.sample_period
}

/// Root mean square of the tracking error, `RMS = sqrt( (1/n) Σ_k z_k² )`; 0 if `n = 0`.
pub fn rms(trace: &Trace, axis: Axis) -> Real {
    let n = trace.samples.len();
    mean(sum(trace.samples.iter().map(|s| z(s, axis).powi(2))), n).sqrt()
}

/// Integral of the absolute error, `IAE = Σ_k |z_k| Ts`.
pub fn iae(trace: &Trace, axis: Axis) -> Real {
    sum(trace.samples.iter().map(|s| z(s, axis).abs())) * trace.sample_period
}

/// Integral of the squared error, `ISE = Σ_k z_k² Ts`.
pub fn ise(trace: &Trace, axis: Axis) -> Real {
    sum(trace.samples.iter().map(|s| z(s, axis).powi(2))) * trace.sample_period
}

/// Integral of the time-weighted absolute error, `ITAE = Σ_k t_k |z_k| Ts`.
///
/// For a constant `|z| = a` on `t_k = k·Ts` this is `a·Ts²·n(n−1)/2 = a·(T² − T·Ts)/2`.
pub fn itae(trace: &Trace, axis: Axis) -> Real {
    sum(trace.samples.iter().map(|s| s.t * z(s, axis).abs())) * trace.sample_period
}

/// Largest absolute error, `max_k |z_k|`; 0 if `n = 0`.
pub fn max_abs(trace: &Trace, axis: Axis) -> Real {
    trace
        .samples
        .iter()
        .map(|s| z(s, axis).abs())
        .fold(0.0, Real::max)
}

/// RMS over the last half of the run, `sqrt( (1/m) Σ_{k: t_k ≥ T/2} z_k² )` with `m` the
/// number of such samples; 0 if there are none.
pub fn rms_last_half(trace: &Trace, axis: Axis) -> Real {
    let half = 0.5 * duration(trace);
    let (sum, m) = trace
        .samples
        .iter()
        .filter(|s| s.t >= half)
        .fold((0.0, 0usize), |(sum, m), s| {
            (sum + z(s, axis).powi(2), m + 1)
        });
    mean(sum, m).sqrt()
}

/// Settling time into a band: the first sample time `t_s = t_j` such that `|z_k| ≤ band` for
/// every `k ≥ j`.
///
/// `None` if the last sample is outside the band (never settles) or the trace is empty; a NaN
/// error counts as outside.
pub fn settling_time(trace: &Trace, axis: Axis, band: Real) -> Option<Real> {
    let outside = |s: &Sample| {
        let a = z(s, axis).abs();
        a > band || a.is_nan()
    };
    match trace.samples.iter().rposition(outside) {
        None => trace.samples.first().map(|s| s.t),
        Some(j) => trace.samples.get(j + 1).map(|s| s.t),
    }
}

/// Smallest constraint margin, `min_k (c_k − ‖z1_k‖)` (rad); 0 for an empty trace.
///
/// Negative when the constraint `‖z1‖ < c` of Eq. 28 was violated.
pub fn min_margin(trace: &Trace) -> Real {
    trace
        .samples
        .iter()
        .map(|s| s.c - z_norm(s))
        .reduce(Real::min)
        .unwrap_or(0.0)
}

/// Number of samples that violate the constraint, `#{k : ‖z1_k‖ ≥ c_k}`.
pub fn violations(trace: &Trace) -> u64 {
    trace.samples.iter().filter(|s| z_norm(s) >= s.c).count() as u64
}

/// Time `t_k` of the first sample with `‖z1_k‖ ≥ c_k`; `None` if there is none.
pub fn first_violation(trace: &Trace) -> Option<Real> {
    trace.samples.iter().find(|s| z_norm(s) >= s.c).map(|s| s.t)
}

/// Control energy of the applied voltage, `∫ v_app_i² dt ≈ Σ_k v_k² Ts` (V²·s): what the
/// motor receives, so at most `v_max²·T`.
pub fn control_energy(trace: &Trace, axis: Axis) -> Real {
    sum(trace.samples.iter().map(|s| s.v_app[axis.index()].powi(2))) * trace.sample_period
}

/// Energy of the controller's command before saturation and quantization,
/// `∫ u_cmd_i² dt ≈ Σ_k u_k² Ts` (V²·s).
pub fn command_energy(trace: &Trace, axis: Axis) -> Real {
    sum(trace.samples.iter().map(|s| s.u_cmd[axis.index()].powi(2))) * trace.sample_period
}

/// Number of quantizer switches of the applied voltage, `#{k ≥ 1 : v_k ≠ v_{k−1}}`.
pub fn switches(trace: &Trace, axis: Axis) -> u64 {
    let i = axis.index();
    trace
        .samples
        .windows(2)
        .filter(|w| w[1].v_app[i] != w[0].v_app[i])
        .count() as u64
}

/// Switching rate, `switches / T` (1/s); 0 if `T = 0`.
pub fn switches_per_s(trace: &Trace, axis: Axis) -> Real {
    let t = duration(trace);
    if t > 0.0 {
        switches(trace, axis) as Real / t
    } else {
        0.0
    }
}

/// Fraction of the run spent saturated, `#{k : |u_k| ≥ v_max} / n`; 0 if `n = 0`.
///
/// Measured on the commanded input: the fraction of periods in which the controller asked for
/// at least the motor limit.
pub fn saturated_fraction(trace: &Trace, axis: Axis, v_max: Real) -> Real {
    let i = axis.index();
    let count = trace
        .samples
        .iter()
        .filter(|s| s.u_cmd[i].abs() >= v_max)
        .count();
    mean(count as Real, trace.samples.len())
}

/// Total variation of the tracking error per second, `TV = Σ_{k ≥ 1} |z_k − z_{k−1}| / T`
/// (rad/s); 0 if `T = 0`.
///
/// How far the error travels per second, whichever way: the standard measure of how much a
/// signal oscillates (for a sine `A sin(ωt)` over whole periods it is `2Aω/π`, four
/// amplitudes per period), and zero for a constant error however large.
pub fn tv_per_s(trace: &Trace, axis: Axis) -> Real {
    let tv = sum(trace
        .samples
        .windows(2)
        .map(|w| (z(&w[1], axis) - z(&w[0], axis)).abs()));
    per_s(tv, duration(trace))
}

/// [`tv_per_s`] over the start window: `Σ_{k ≥ 1, t_k < W} |z_k − z_{k−1}| / (m·Ts)` with
/// `W` = [`START_WINDOW`] and `m` the number of samples with `t_k < W` (the whole run if it is
/// shorter); 0 if `m = 0`.
pub fn tv_per_s_start(trace: &Trace, axis: Axis) -> Real {
    let tv = sum(trace
        .samples
        .windows(2)
        .filter(|w| w[1].t < START_WINDOW)
        .map(|w| (z(&w[1], axis) - z(&w[0], axis)).abs()));
    let m = trace.samples.iter().filter(|s| s.t < START_WINDOW).count();
    per_s(tv, m as Real * trace.sample_period)
}

/// Sign changes of the tracking error in the start window, `#{k ≥ 1 : t_k < W,
/// z_k·z_{k−1} < 0}` with `W` = [`START_WINDOW`]: each is the error crossing zero, two per
/// period of an oscillation. A sample exactly at zero (or NaN) starts no change.
pub fn sign_changes_start(trace: &Trace, axis: Axis) -> u64 {
    trace
        .samples
        .windows(2)
        .filter(|w| w[1].t < START_WINDOW && opposite_signs(z(&w[1], axis), z(&w[0], axis)))
        .count() as u64
}

/// `a·b < 0` in exact arithmetic: the signs compared, since the floating-point product of
/// two errors below 10⁻¹⁶² in size underflows to zero.
fn opposite_signs(a: Real, b: Real) -> bool {
    (a < 0.0 && b > 0.0) || (a > 0.0 && b < 0.0)
}

/// Total variation of the applied voltage per second, `Σ_{k ≥ 1} |v_k − v_{k−1}| / T` (V/s);
/// 0 if `T = 0`: the quantizer's switches weighted by the size of each step.
pub fn v_tv_per_s(trace: &Trace, axis: Axis) -> Real {
    let i = axis.index();
    let tv = sum(trace
        .samples
        .windows(2)
        .map(|w| (w[1].v_app[i] - w[0].v_app[i]).abs()));
    per_s(tv, duration(trace))
}

/// `x / t`, or 0 when `t` is not positive.
fn per_s(x: Real, t: Real) -> Real {
    if t > 0.0 { x / t } else { 0.0 }
}

/// The largest [`ripple_half_width`], 2⁴⁰ samples: a window longer than any trace (whose
/// ripple is then 0), for periods below about 5·10⁻¹⁴ s.
pub const MAX_RIPPLE_HALF_WIDTH: usize = 1 << 40;

/// Half-width `h` (samples) of the [`RIPPLE_WINDOW`] moving mean at sample period `ts`:
/// `h = round(W / (2 Ts))`, a window of `m = 2h + 1` samples; 0 for a period that is not
/// positive and finite, or so small (below about 10⁻³⁰⁹ s) that `W / (2 Ts)` overflows. At
/// most [`MAX_RIPPLE_HALF_WIDTH`], so that `2h + 1` cannot overflow.
pub fn ripple_half_width(ts: Real) -> usize {
    let h = (RIPPLE_WINDOW / (2.0 * ts)).round();
    if ts > 0.0 && h.is_finite() && h >= 0.0 {
        (h as usize).min(MAX_RIPPLE_HALF_WIDTH)
    } else {
        0
    }
}

/// Sum of the window `x_lo, …, x_{lo+2h}` (`m = 2h + 1` values) from the previous window's
/// sum `prev`: summed afresh when `fresh` (every `m`-th window, `lo` a multiple of `m`), else
/// `prev + x_{lo+2h} − x_{lo−1}`. Starting afresh every `m` windows keeps the running sum's
/// rounding from accumulating over a long run, at the cost of one more pass.
fn window_sum(prev: Real, lo: usize, m: usize, fresh: bool, x: impl Fn(usize) -> Real) -> Real {
    if fresh {
        sum((lo..lo + m).map(&x))
    } else {
        prev + x(lo + m - 1) - x(lo - 1)
    }
}

/// Ripple of a signal about its moving mean: `sqrt( (1/(n − 2h)) Σ_{k=h}^{n−h−1}
/// (x_k − x̄_k)² )` with `x̄_k = (1/m) Σ_{j=k−h}^{k+h} x_j` the centred moving mean over
/// `m = 2h + 1` samples (`h` = [`ripple_half_width`]); only samples whose whole window lies
/// in the run count; 0 if there are none.
///
/// The moving mean keeps what the signal does slowly (following the reference) and the
/// ripple is the RMS of what is left: the size of the fluctuations, in the signal's unit.
/// A constant or a ramp has none; a sine whose period is the window has ripple `A/√2`.
pub fn ripple_rms(x: &[Real], h: usize) -> Real {
    let m = 2 * h + 1;
    let n = x.len();
    if n < m {
        return 0.0;
    }
    let mut win = 0.0;
    let mut sq = 0.0;
    let mut fresh_at = 0;
    for lo in 0..=n - m {
        let fresh = lo == fresh_at;
        if fresh {
            fresh_at += m;
        }
        win = window_sum(win, lo, m, fresh, |j| x[j]);
        let dev = x[lo + h] - win / m as Real;
        sq += dev * dev;
    }
    mean(sq, n - 2 * h).sqrt()
}

/// [`ripple_rms`] of the commanded input `u_cmd_i` (V).
pub fn u_ripple_rms(trace: &Trace, axis: Axis) -> Real {
    ripple_of(trace, |s| s.u_cmd[axis.index()])
}

/// [`ripple_rms`] of the applied voltage `v_app_i` (V).
pub fn v_ripple_rms(trace: &Trace, axis: Axis) -> Real {
    ripple_of(trace, |s| s.v_app[axis.index()])
}

/// [`ripple_rms`] of one column of the trace, at the window of its sample period.
fn ripple_of(trace: &Trace, column: impl Fn(&Sample) -> Real) -> Real {
    let values: Vec<Real> = trace.samples.iter().map(column).collect();
    ripple_rms(&values, ripple_half_width(trace.sample_period))
}

/// All metrics of one axis.
pub fn axis_metrics(trace: &Trace, axis: Axis, cfg: &MetricsConfig) -> AxisMetrics {
    AxisMetrics {
        rms: rms(trace, axis),
        iae: iae(trace, axis),
        ise: ise(trace, axis),
        itae: itae(trace, axis),
        max_abs: max_abs(trace, axis),
        rms_last_half: rms_last_half(trace, axis),
        settling_time: settling_time(trace, axis, cfg.settle_band),
        control_energy: control_energy(trace, axis),
        command_energy: command_energy(trace, axis),
        switches: switches(trace, axis),
        switches_per_s: switches_per_s(trace, axis),
        saturated_fraction: saturated_fraction(trace, axis, cfg.v_max[axis.index()]),
        tv_per_s: tv_per_s(trace, axis),
        tv_per_s_start: tv_per_s_start(trace, axis),
        sign_changes_start: sign_changes_start(trace, axis),
        u_ripple_rms: u_ripple_rms(trace, axis),
        v_ripple_rms: v_ripple_rms(trace, axis),
        v_tv_per_s: v_tv_per_s(trace, axis),
    }
}

/// Per-axis running sums of [`compute`]'s single pass.
#[derive(Default)]
struct AxisAcc {
    sq: Real,
    abs: Real,
    t_abs: Real,
    max_abs: Real,
    sq_half: Real,
    energy: Real,
    command_energy: Real,
    switches: u64,
    saturated: usize,
    last_outside: Option<usize>,
    tv: Real,
    tv_start: Real,
    sign_changes_start: u64,
    v_tv: Real,
    u_win: Real,
    u_ripple_sq: Real,
    v_win: Real,
    v_ripple_sq: Real,
}

/// The ripple windows of [`compute`]'s single pass: half-width `h` ([`ripple_half_width`]),
/// `m = 2h + 1` samples, and the next window summed afresh (see [`window_sum`]).
struct RippleWindows {
    h: usize,
    m: usize,
    fresh_at: usize,
}

/// Sample `k` of [`compute`]'s pass, with the previous one and the parts of the run it is in.
struct PassSample<'a> {
    samples: &'a [Sample],
    k: usize,
    s: &'a Sample,
    /// `t ≥ duration / 2` ([`rms_last_half`]).
    second_half: bool,
    /// `t <` [`START_WINDOW`] ([`tv_per_s_start`], [`sign_changes_start`]).
    start: bool,
}

/// What [`compute`]'s [`AxisAcc::finish`] divides by: the run's length in samples and
/// seconds and the numbers of samples of each part of it.
struct PassTotals<'a> {
    samples: &'a [Sample],
    n: usize,
    ts: Real,
    /// [`duration`].
    t: Real,
    in_half: usize,
    in_start: usize,
    /// Samples whose whole ripple window lies in the run.
    centred: usize,
}

impl AxisAcc {
    /// Adds sample `p.k` of axis `i` to the sums: the error's ([`rms`], [`iae`], [`itae`],
    /// [`max_abs`], [`rms_last_half`]), the inputs' ([`control_energy`],
    /// [`command_energy`], [`saturated_fraction`]), the settling band's ([`settling_time`])
    /// and, from the second sample on, the differences' ([`add_differences`](Self::add_differences))
    /// and, once a window is complete, the ripple's ([`add_ripple`](Self::add_ripple)).
    #[inline]
    fn add(&mut self, p: &PassSample, i: usize, w: &RippleWindows, cfg: &MetricsConfig) {
        let (s, k) = (p.s, p.k);
        let zi = s.z1[i];
        let abs = zi.abs();
        self.sq += zi.powi(2);
        self.abs += abs;
        self.t_abs += s.t * abs;
        self.max_abs = self.max_abs.max(abs);
        if p.second_half {
            self.sq_half += zi.powi(2);
        }
        self.energy += s.v_app[i].powi(2);
        self.command_energy += s.u_cmd[i].powi(2);
        if k > 0 {
            self.add_differences(p, i);
        }
        if k + 1 >= w.m {
            self.add_ripple(p.samples, k, i, w);
        }
        if s.u_cmd[i].abs() >= cfg.v_max[i] {
            self.saturated += 1;
        }
        if abs > cfg.settle_band || abs.is_nan() {
            self.last_outside = Some(k);
        }
    }

    /// The differences of sample `p.k > 0` of axis `i` from the previous one: the applied
    /// voltage's switches ([`switches`]) and total variation ([`v_tv_per_s`]), the error's
    /// total variation ([`tv_per_s`]) and, in the start window, its total variation and sign
    /// changes ([`tv_per_s_start`], [`sign_changes_start`]).
    #[inline]
    fn add_differences(&mut self, p: &PassSample, i: usize) {
        let s = p.s;
        let zi = s.z1[i];
        let prev = &p.samples[p.k - 1];
        if s.v_app[i] != prev.v_app[i] {
            self.switches += 1;
        }
        let step = (zi - prev.z1[i]).abs();
        self.tv += step;
        if p.start {
            self.tv_start += step;
            if opposite_signs(zi, prev.z1[i]) {
                self.sign_changes_start += 1;
            }
        }
        self.v_tv += (s.v_app[i] - prev.v_app[i]).abs();
    }

    /// The ripple ([`u_ripple_rms`], [`v_ripple_rms`]) of the window `[k − 2h, k]`, complete
    /// at sample `k`: the squared deviation of its centre `k − h` from its mean.
    #[inline]
    fn add_ripple(&mut self, samples: &[Sample], k: usize, i: usize, w: &RippleWindows) {
        let (h, m) = (w.h, w.m);
        // the window [k − 2h, k] is complete: its centre is k − h
        let lo = k + 1 - m;
        let fresh = lo == w.fresh_at;
        self.u_win = window_sum(self.u_win, lo, m, fresh, |j| samples[j].u_cmd[i]);
        self.v_win = window_sum(self.v_win, lo, m, fresh, |j| samples[j].v_app[i]);
        let c = &samples[lo + h];
        let du = c.u_cmd[i] - self.u_win / m as Real;
        let dv = c.v_app[i] - self.v_win / m as Real;
        self.u_ripple_sq += du * du;
        self.v_ripple_sq += dv * dv;
    }

    /// The axis's metrics from its sums over the whole run.
    fn finish(&self, r: &PassTotals) -> AxisMetrics {
        let (n, ts, t) = (r.n, r.ts, r.t);
        let switches = self.switches;
        AxisMetrics {
            rms: mean(self.sq, n).sqrt(),
            iae: self.abs * ts,
            ise: self.sq * ts,
            itae: self.t_abs * ts,
            max_abs: self.max_abs,
            rms_last_half: mean(self.sq_half, r.in_half).sqrt(),
            settling_time: match self.last_outside {
                None => r.samples.first().map(|s| s.t),
                Some(j) => r.samples.get(j + 1).map(|s| s.t),
            },
            control_energy: self.energy * ts,
            command_energy: self.command_energy * ts,
            switches,
            switches_per_s: if t > 0.0 { switches as Real / t } else { 0.0 },
            saturated_fraction: mean(self.saturated as Real, n),
            tv_per_s: per_s(self.tv, t),
            tv_per_s_start: per_s(self.tv_start, r.in_start as Real * ts),
            sign_changes_start: self.sign_changes_start,
            u_ripple_rms: mean(self.u_ripple_sq, r.centred).sqrt(),
            v_ripple_rms: mean(self.v_ripple_sq, r.centred).sqrt(),
            v_tv_per_s: per_s(self.v_tv, t),
        }
    }
}

/// All metrics of a run, in one pass over the trace.
///
/// Each value equals the function that defines it above ([`axis_metrics`], [`min_margin`],
/// [`violations`], [`first_violation`]) bit for bit: the sums are accumulated in the same
/// order. One pass matters because a trace outgrows the caches (128 bytes a sample) and
/// the separate definitions read it two dozen times.
pub fn compute(trace: &Trace, cfg: &MetricsConfig) -> Metrics {
    let samples = &trace.samples;
    let n = samples.len();
    let ts = trace.sample_period;
    let half = 0.5 * duration(trace);
    let mut acc = [AxisAcc::default(), AxisAcc::default()];
    let mut in_half = 0usize;
    let mut in_start = 0usize;
    let h = ripple_half_width(ts);
    let m = 2 * h + 1;
    let mut windows = RippleWindows { h, m, fresh_at: 0 };
    let mut min_margin: Option<Real> = None;
    let mut violations = 0u64;
    let mut first_violation = None;
    for (k, s) in samples.iter().enumerate() {
        let second_half = s.t >= half;
        in_half += usize::from(second_half);
        let start = s.t < START_WINDOW;
        in_start += usize::from(start);
        let p = PassSample {
            samples,
            k,
            s,
            second_half,
            start,
        };
        for (i, a) in acc.iter_mut().enumerate() {
            a.add(&p, i, &windows, cfg);
        }
        if k + 1 >= m && k + 1 - m == windows.fresh_at {
            windows.fresh_at += m;
        }
        let norm = z_norm(s);
        let margin = s.c - norm;
        min_margin = Some(min_margin.map_or(margin, |m| m.min(margin)));
        if norm >= s.c {
            violations += 1;
            first_violation.get_or_insert(s.t);
        }
    }
    let t = duration(trace);
    let totals = PassTotals {
        samples,
        n,
        ts,
        t,
        in_half,
        in_start,
        // samples whose whole ripple window lies in the run
        centred: if n >= m { n - 2 * h } else { 0 },
    };
    let theta = acc[0].finish(&totals);
    let psi = acc[1].finish(&totals);
    let settling_time = match (theta.settling_time, psi.settling_time) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    Metrics {
        theta,
        psi,
        settling_time,
        min_margin: min_margin.unwrap_or(0.0),
        violations,
        first_violation,
        duration: t,
        samples: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const TS: Real = 0.01;

    /// A trace on `t_k = k·Ts` whose sample `k` is `make(k, &mut sample)`.
    fn trace_with(n: usize, make: impl FnMut(usize, &mut Sample)) -> Trace {
        helictl_testkit::trace::trace_with(n, TS, make)
    }

    fn close(a: Real, b: Real) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn constant_error() {
        let (a, n) = (0.3, 200);
        let tr = trace_with(n, |_, s| s.z1 = [-a, 0.0]);
        let big_t = n as Real * TS;
        assert!(close(duration(&tr), 2.0));
        assert!(close(rms(&tr, Axis::Theta), a));
        assert!(close(iae(&tr, Axis::Theta), a * big_t));
        assert!(close(ise(&tr, Axis::Theta), a * a * big_t));
        // Grid formula: a·Ts²·n(n−1)/2 = a·(T² − T·Ts)/2.
        assert!(close(
            itae(&tr, Axis::Theta),
            a * TS * TS * (n * (n - 1)) as Real / 2.0
        ));
        assert!(close(
            itae(&tr, Axis::Theta),
            a * (big_t * big_t - big_t * TS) / 2.0
        ));
        assert!(close(max_abs(&tr, Axis::Theta), a));
        assert!(close(rms_last_half(&tr, Axis::Theta), a));
        assert_eq!(rms(&tr, Axis::Psi), 0.0);
        assert_eq!(settling_time(&tr, Axis::Theta, 0.005), None);
        assert_eq!(settling_time(&tr, Axis::Psi, 0.005), Some(0.0));
    }

    #[test]
    fn ramp_error() {
        // z_k = k: Σ|z| = n(n−1)/2, Σz² = (n−1)n(2n−1)/6, Σ t|z| = Ts Σk².
        let n = 100;
        let tr = trace_with(n, |k, s| s.z1 = [0.0, k as Real]);
        let nf = n as Real;
        let sum_k = nf * (nf - 1.0) / 2.0;
        let sum_k2 = (nf - 1.0) * nf * (2.0 * nf - 1.0) / 6.0;
        assert!(close(iae(&tr, Axis::Psi), sum_k * TS));
        assert!(close(ise(&tr, Axis::Psi), sum_k2 * TS));
        assert!(close(itae(&tr, Axis::Psi), sum_k2 * TS * TS));
        assert!(close(rms(&tr, Axis::Psi), (sum_k2 / nf).sqrt()));
        assert_eq!(max_abs(&tr, Axis::Psi), nf - 1.0);
        // Last half: t_k ≥ T/2 = 0.5 s, i.e. k = 50..99.
        let last: Real = (50..100).map(|k| (k * k) as Real).sum();
        assert!(close(rms_last_half(&tr, Axis::Psi), (last / 50.0).sqrt()));
    }

    #[test]
    fn settling_time_is_after_the_last_exit() {
        let band = 0.005;
        // Inside, outside at k = 50 (late overshoot), then inside to the end.
        let tr = trace_with(100, |k, s| s.z1[0] = if k == 50 { -0.006 } else { 0.001 });
        assert_eq!(settling_time(&tr, Axis::Theta, band), Some(51.0 * TS));
        // Exactly on the band edge counts as inside.
        let tr = trace_with(10, |k, s| s.z1[0] = if k < 3 { 1.0 } else { band });
        assert_eq!(settling_time(&tr, Axis::Theta, band), Some(3.0 * TS));
        // Outside at the last sample: never settles.
        let tr = trace_with(10, |k, s| s.z1[0] = if k == 9 { 0.01 } else { 0.0 });
        assert_eq!(settling_time(&tr, Axis::Theta, band), None);
        // NaN counts as outside.
        let tr = trace_with(10, |k, s| s.z1[0] = if k == 4 { Real::NAN } else { 0.0 });
        assert_eq!(settling_time(&tr, Axis::Theta, band), Some(5.0 * TS));
    }

    #[test]
    fn both_axes_settling_is_the_later_one() {
        let tr = trace_with(100, |k, s| {
            s.z1 = [
                if k < 20 { 0.1 } else { 0.0 },
                if k < 70 { -0.1 } else { 0.0 },
            ]
        });
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(m.theta.settling_time, Some(20.0 * TS));
        assert_eq!(m.psi.settling_time, Some(70.0 * TS));
        assert_eq!(m.settling_time, Some(70.0 * TS));
        let tr = trace_with(100, |_, s| s.z1 = [0.0, 0.1]);
        assert_eq!(compute(&tr, &MetricsConfig::default()).settling_time, None);
    }

    #[test]
    fn constraint_margin_and_violations() {
        let c = 0.02;
        // ‖z1‖ = 5·r for z1 = [3r, 4r]; exact boundary at k = 4 (z1 = [c, 0]) counts.
        let tr = trace_with(10, |k, s| {
            s.c = c;
            s.z1 = match k {
                4 => [c, 0.0],
                7 => [3.0 * 0.005, 4.0 * 0.005], // ‖z1‖ = 0.025 > c
                _ => [0.0, 0.001],
            };
        });
        assert_eq!(violations(&tr), 2);
        assert_eq!(first_violation(&tr), Some(4.0 * TS));
        assert!(close(min_margin(&tr), c - 0.025));
        let ok = trace_with(10, |_, s| {
            s.c = c;
            s.z1 = [0.006, 0.008]; // ‖z1‖ = 0.01
        });
        assert_eq!(violations(&ok), 0);
        assert_eq!(first_violation(&ok), None);
        assert!(close(min_margin(&ok), 0.01));
    }

    #[test]
    fn inputs_energy_switches_saturation() {
        // v_app: 0,0,1,1,0,... changes at k = 2, 4, 6, 8 → 4 switches over T = 0.1 s.
        let tr = trace_with(10, |k, s| {
            s.u_cmd = [
                2.0,
                if k < 3 {
                    30.0
                } else {
                    -24.0 * (k as Real / 10.0)
                },
            ];
            s.v_app = [if (k / 2) % 2 == 1 { 1.0 } else { 0.0 }, 5.0];
        });
        // Energy of the applied voltage (four samples at 1 V), and of the command (2 V).
        assert!(close(control_energy(&tr, Axis::Theta), 4.0 * TS));
        assert!(close(command_energy(&tr, Axis::Theta), 4.0 * 10.0 * TS));
        assert_eq!(switches(&tr, Axis::Theta), 4);
        assert!(close(switches_per_s(&tr, Axis::Theta), 40.0));
        assert_eq!(switches(&tr, Axis::Psi), 0);
        // |u| ≥ 24 at k = 0, 1, 2 (30 V); k = 3..9 give 24·k/10 < 24.
        assert!(close(saturated_fraction(&tr, Axis::Psi, 24.0), 0.3));
        // The limit itself counts as saturated.
        assert!(close(saturated_fraction(&tr, Axis::Theta, 2.0), 1.0));
        assert_eq!(saturated_fraction(&tr, Axis::Theta, 2.5), 0.0);
        let m = compute(
            &tr,
            &MetricsConfig {
                settle_band: 0.005,
                v_max: [1.0, 20.0],
            },
        );
        assert_eq!(m.theta.saturated_fraction, 1.0);
        // k = 0..2 (30 V) and k = 9 (|−21.6| ≥ 20).
        assert!(close(m.psi.saturated_fraction, 0.4));
    }

    /// `A cos(2πk/P)`, `P` samples a period.
    fn cosine(a: Real, p: usize, k: usize) -> Real {
        a * (2.0 * std::f64::consts::PI * k as Real / p as Real).cos()
    }

    #[test]
    fn oscillation_of_a_sine() {
        // 4 whole periods of P = 100 samples plus one sample, so the run ends on a peak: the
        // error travels 4 amplitudes a period, 16 A in all.
        let (a, p) = (0.02, 100);
        let n = 4 * p + 1;
        let tr = trace_with(n, |k, s| s.z1 = [cosine(a, p, k), 0.0]);
        let big_t = n as Real * TS;
        assert!(close(tv_per_s(&tr, Axis::Theta), 16.0 * a / big_t));
        // The continuous-time answer 2Aω/π, up to the one extra sample.
        let omega = 2.0 * std::f64::consts::PI / (p as Real * TS);
        let continuous = 2.0 * a * omega / std::f64::consts::PI;
        assert!((tv_per_s(&tr, Axis::Theta) / continuous - 400.0 / 401.0).abs() < 1e-12);
        // Start window t < 2 s: samples 0..199, peaks at 0, 100 and troughs at 50, 150, then
        // up to sample 199 short of the next peak.
        let start = 6.0 * a + (a + cosine(a, p, 199));
        assert!(close(
            tv_per_s_start(&tr, Axis::Theta),
            start / (200.0 * TS)
        ));
        // Zeros at k = 25, 75, 125, 175 within the window: two sign changes a period.
        assert_eq!(sign_changes_start(&tr, Axis::Theta), 4);
        // No error on ψ: nothing oscillates.
        assert_eq!(tv_per_s(&tr, Axis::Psi), 0.0);
        assert_eq!(sign_changes_start(&tr, Axis::Psi), 0);
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(m.theta.sign_changes_start, 4);
        assert!(close(m.theta.tv_per_s, 16.0 * a / big_t));
    }

    #[test]
    fn oscillation_of_a_step_and_a_constant() {
        // z steps from −a to +a at k = 30: one crossing of 2a, inside the start window.
        let a = 0.01;
        let tr = trace_with(300, |k, s| s.z1 = [if k < 30 { -a } else { a }, 0.3]);
        assert!(close(tv_per_s(&tr, Axis::Theta), 2.0 * a / 3.0));
        assert!(close(tv_per_s_start(&tr, Axis::Theta), 2.0 * a / 2.0));
        assert_eq!(sign_changes_start(&tr, Axis::Theta), 1);
        // The same step after the start window counts in the whole run only.
        let late = trace_with(300, |k, s| s.z1[0] = if k < 250 { -a } else { a });
        assert!(close(tv_per_s(&late, Axis::Theta), 2.0 * a / 3.0));
        assert_eq!(tv_per_s_start(&late, Axis::Theta), 0.0);
        assert_eq!(sign_changes_start(&late, Axis::Theta), 0);
        // A constant error, however large, does not oscillate.
        assert_eq!(tv_per_s(&tr, Axis::Psi), 0.0);
        assert_eq!(tv_per_s_start(&tr, Axis::Psi), 0.0);
        assert_eq!(sign_changes_start(&tr, Axis::Psi), 0);
        // A step of the applied voltage: its height over T.
        let v = trace_with(100, |k, s| s.v_app = [if k < 40 { 2.0 } else { 6.0 }, 5.0]);
        assert!(close(v_tv_per_s(&v, Axis::Theta), 4.0 / 1.0));
        assert_eq!(v_tv_per_s(&v, Axis::Psi), 0.0);
    }

    #[test]
    fn one_pass_ripple_restarts_its_window_sums_as_the_definition_does() {
        // 3000 samples of a rough signal, 272 windows of m = 11: the running window sum is
        // summed afresh every m windows by both, so the one-pass value is the definition's to
        // the bit (a running sum carried over the whole run would drift from it by rounding).
        let mut next = helictl_testkit::seq::lcg(0x2545_f491_4f6c_dd1d);
        let tr = trace_with(3000, |_, s| {
            s.u_cmd = [(helictl_testkit::seq::unit_of(next()) - 0.5) * 60.0, 0.0];
        });
        let m = compute(&tr, &MetricsConfig::default());
        let want = u_ripple_rms(&tr, Axis::Theta);
        assert!(want > 10.0, "{want}");
        assert_eq!(m.theta.u_ripple_rms.to_bits(), want.to_bits());
        // At Ts = 0.2 s the window is one sample (h = 0, every window summed afresh): the
        // signal is its own moving mean, and the ripple is 0 exactly.
        let wide = Trace {
            sample_period: 0.2,
            samples: tr.samples[..500].to_vec(),
        };
        assert_eq!(ripple_half_width(0.2), 0);
        assert_eq!(u_ripple_rms(&wide, Axis::Theta), 0.0);
        assert_eq!(
            compute(&wide, &MetricsConfig::default()).theta.u_ripple_rms,
            0.0
        );
    }

    #[test]
    fn an_error_on_the_band_edge_is_settled() {
        // |z| ≤ band is inside: an error of exactly the band from k = 10 on settles at t_10
        let band = MetricsConfig::default().settle_band;
        let tr = trace_with(50, |k, s| s.z1 = [if k < 10 { 0.1 } else { band }, -band]);
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(settling_time(&tr, Axis::Theta, band), Some(10.0 * TS));
        assert_eq!(m.theta.settling_time, Some(10.0 * TS));
        assert_eq!(m.psi.settling_time, Some(0.0));
        assert_eq!(m.settling_time, Some(10.0 * TS));
    }

    #[test]
    fn the_start_window_ends_before_its_end_time() {
        // Ts = 0.01: t_200 = 2.0 exactly, the first sample outside [0, W). A step of the error
        // from −0.1 to +0.1 there is a change of the run, not of its start.
        assert_eq!(200.0 * TS, START_WINDOW);
        let tr = trace_with(400, |k, s| s.z1 = [if k < 200 { -0.1 } else { 0.1 }, 0.0]);
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(tv_per_s_start(&tr, Axis::Theta), 0.0);
        assert_eq!(sign_changes_start(&tr, Axis::Theta), 0);
        assert_eq!(
            (m.theta.tv_per_s_start, m.theta.sign_changes_start),
            (0.0, 0)
        );
        assert!(close(m.theta.tv_per_s, 0.2 / 4.0));
        // one sample earlier it is inside: 0.2 over the 200 samples (2 s) of the window
        let early = trace_with(400, |k, s| s.z1 = [if k < 199 { -0.1 } else { 0.1 }, 0.0]);
        let m = compute(&early, &MetricsConfig::default());
        assert!(close(tv_per_s_start(&early, Axis::Theta), 0.2 / 2.0));
        assert!(close(m.theta.tv_per_s_start, 0.2 / 2.0));
        assert_eq!(m.theta.sign_changes_start, 1);
    }

    #[test]
    fn a_sign_change_is_a_crossing_not_a_touch_of_zero() {
        // z: 1, 0, −1, 0, 0, 1, −1e−200, 1e−200 (θ) in the start window. Through a sample at
        // exactly 0 there is no change (1 → 0 → −1 counts none); from 1 to −1e−200 and back
        // are two, though their products underflow to −0.
        let theta = [1.0, 0.0, -1.0, 0.0, 0.0, 1.0, -1e-200, 1e-200];
        let tr = trace_with(theta.len(), |k, s| s.z1 = [theta[k], 0.0]);
        assert_eq!(sign_changes_start(&tr, Axis::Theta), 2);
        // an error that is 0 throughout changes sign nowhere
        assert_eq!(sign_changes_start(&tr, Axis::Psi), 0);
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(
            (m.theta.sign_changes_start, m.psi.sign_changes_start),
            (2, 0)
        );
        // NaN starts no change either
        let nan = trace_with(3, |k, s| s.z1 = [[1.0, Real::NAN, -1.0][k], 0.0]);
        assert_eq!(sign_changes_start(&nan, Axis::Theta), 0);
    }

    #[test]
    fn ripple_of_a_sine_a_step_a_constant_and_a_ramp() {
        // Ts = 0.01 s: h = round(0.1 / 0.02) = 5, a window of m = 11 samples.
        let h = ripple_half_width(TS);
        assert_eq!(h, 5);
        // periods with no window: not positive, not finite, or so small that W/(2Ts) is ∞
        for ts in [
            0.0,
            -0.0,
            -TS,
            Real::NAN,
            Real::INFINITY,
            Real::from_bits(1),
            1e-310,
        ] {
            assert_eq!(ripple_half_width(ts), 0, "Ts = {ts:e}");
        }
        // tiny periods: a window longer than any trace, and 2h + 1 does not overflow
        assert_eq!(ripple_half_width(1e-308), MAX_RIPPLE_HALF_WIDTH);
        assert_eq!(ripple_half_width(1e-15), MAX_RIPPLE_HALF_WIDTH);
        assert_eq!(ripple_half_width(0.1 / (1u64 << 41) as Real), 1 << 40);
        assert_eq!(
            ripple_half_width(0.1 / ((1u64 << 41) - 2) as Real),
            (1 << 40) - 1
        );
        let tiny = Trace {
            sample_period: 1e-308,
            samples: trace_with(50, |k, s| s.u_cmd = [k as Real, 1.0]).samples,
        };
        assert_eq!(
            compute(&tiny, &MetricsConfig::default()).theta.u_ripple_rms,
            0.0
        );
        // a run exactly one window long has one centred sample: a spike of 1 at the centre
        // of 11 samples deviates from its window's mean 1/11 by 10/11
        let one = trace_with(2 * h + 1, |k, s| {
            s.u_cmd[0] = if k == h { 1.0 } else { 0.0 }
        });
        let want = 1.0 - 1.0 / 11.0;
        assert!(close(u_ripple_rms(&one, Axis::Theta), want));
        assert!(close(
            compute(&one, &MetricsConfig::default()).theta.u_ripple_rms,
            want
        ));
        // one sample shorter, no window fits
        let short = trace_with(2 * h, |k, s| s.u_cmd[0] = if k == h { 1.0 } else { 0.0 });
        assert_eq!(u_ripple_rms(&short, Axis::Theta), 0.0);
        assert_eq!(
            compute(&short, &MetricsConfig::default())
                .theta
                .u_ripple_rms,
            0.0
        );
        let m = 2 * h + 1;
        // A sine whose period is the window: its moving mean is zero, the ripple its RMS A/√2.
        let a = 3.0;
        let n = 2 * h + 7 * m;
        let sine: Vec<Real> = (0..n)
            .map(|k| a * (2.0 * std::f64::consts::PI * k as Real / m as Real).sin())
            .collect();
        assert!((ripple_rms(&sine, h) - a / 2f64.sqrt()).abs() < 1e-12);
        // A step of height V: only the 2h centres whose window straddles it deviate, by
        // j·V/m for j = 1..h on either side.
        let big_v = 4.0;
        let n = 200;
        let step: Vec<Real> = (0..n).map(|k| if k < 90 { 0.0 } else { big_v }).collect();
        let sq: Real = (1..=h)
            .map(|j| (j as Real * big_v / m as Real).powi(2))
            .sum();
        let expected = (2.0 * sq / (n - 2 * h) as Real).sqrt();
        assert!(close(ripple_rms(&step, h), expected), "{expected}");
        // A constant and a ramp follow their moving mean exactly: no ripple.
        assert_eq!(ripple_rms(&[5.0; 50], h), 0.0);
        assert!(ripple_rms(&[0.3; 50], h) < 1e-15);
        let ramp: Vec<Real> = (0..50).map(|k| k as Real).collect();
        assert!(ripple_rms(&ramp, h) < 1e-12);
        // Shorter than one window: nothing to measure.
        assert_eq!(ripple_rms(&[1.0, -1.0, 1.0], h), 0.0);
        // On a trace, of u_cmd and of v_app separately, and the same in compute().
        let tr = trace_with(200, |k, s| {
            s.u_cmd = [step[k], 1.0];
            s.v_app = [5.0, step[k]];
        });
        assert!(close(u_ripple_rms(&tr, Axis::Theta), expected));
        assert_eq!(u_ripple_rms(&tr, Axis::Psi), 0.0);
        assert_eq!(v_ripple_rms(&tr, Axis::Theta), 0.0);
        assert!(close(v_ripple_rms(&tr, Axis::Psi), expected));
        let c = compute(&tr, &MetricsConfig::default());
        assert!(close(c.theta.u_ripple_rms, expected));
        assert!(close(c.psi.v_ripple_rms, expected));
        // No usable period: no window.
        assert_eq!(ripple_half_width(0.0), 0);
        assert_eq!(ripple_half_width(Real::NAN), 0);
        assert_eq!(ripple_half_width(-1.0), 0);
    }

    #[test]
    fn empty_trace_is_all_zero() {
        let tr = Trace {
            sample_period: 1e-3,
            samples: Vec::new(),
        };
        let m = compute(&tr, &MetricsConfig::default());
        assert_eq!(m, Metrics::default());
        let json = serde_json::to_string(&m).unwrap();
        assert!(!json.contains("NaN") && !json.contains("-0.0"), "{json}");
        assert_eq!(Metrics::default().min_margin, 0.0);
    }

    #[test]
    fn serde_names_and_config_defaults() {
        let tr = trace_with(5, |_, s| s.z1 = [0.001, 0.0]);
        let m = compute(&tr, &MetricsConfig::default());
        let v: serde_json::Value = serde_json::to_value(&m).unwrap();
        for key in [
            "theta",
            "psi",
            "settling_time",
            "min_margin",
            "violations",
            "first_violation",
            "duration",
            "samples",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        for key in [
            "rms",
            "iae",
            "ise",
            "itae",
            "max_abs",
            "rms_last_half",
            "settling_time",
            "control_energy",
            "command_energy",
            "switches",
            "switches_per_s",
            "saturated_fraction",
            "tv_per_s",
            "tv_per_s_start",
            "sign_changes_start",
            "u_ripple_rms",
            "v_ripple_rms",
            "v_tv_per_s",
        ] {
            assert!(v["theta"].get(key).is_some(), "missing theta.{key}");
        }
        let back: Metrics = serde_json::from_value(v).unwrap();
        assert_eq!(back, m);

        let cfg: MetricsConfig = toml::from_str("settle_band = 0.01").unwrap();
        assert_eq!(cfg.settle_band, 0.01);
        assert_eq!(cfg.v_max, [24.0, 24.0]);
        let err = toml::from_str::<MetricsConfig>("settle = 0.01").unwrap_err();
        assert!(err.to_string().contains("settle"), "{err}");
    }

    /// The one list of axis metrics: the names, the serde fields, the visitor's values and the
    /// table names all come from the struct definition, so a field added to it is in all of
    /// them (and in sweep.csv and metrics.csv, whose columns are made of them).
    #[test]
    fn names_and_values_are_the_struct_fields() {
        let tr = trace_with(300, |k, s| {
            s.z1 = [0.01 * (k as Real * 0.05).sin(), -0.02];
            s.u_cmd = [30.0 * (k as Real * 0.1).cos(), 1.0];
        });
        let m = compute(&tr, &MetricsConfig::default());
        let json = serde_json::to_value(&m.theta).unwrap();
        let obj = json.as_object().unwrap();
        let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        let mut names = AxisMetrics::NAMES.to_vec();
        let mut sorted = keys.clone();
        names.sort_unstable();
        sorted.sort_unstable();
        assert_eq!(sorted, names, "NAMES are the serde fields");
        for (name, value) in AxisMetrics::NAMES.iter().zip(m.theta.values()) {
            assert_eq!(serde_json::to_value(value).unwrap(), obj[*name], "{name}");
            assert_eq!(value.as_real(), obj[*name].as_f64(), "{name}");
        }
        for (i, axis) in ["theta", "psi"].iter().enumerate() {
            for (k, name) in AxisMetrics::NAMES.iter().enumerate() {
                assert_eq!(AxisMetrics::DOTTED[i][k], format!("{axis}.{name}"));
                assert_eq!(AxisMetrics::UNDERSCORED[i][k], format!("{axis}_{name}"));
            }
        }
    }

    fn arb_trace() -> impl Strategy<Value = Trace> {
        (
            1e-4..0.1f64,
            prop::collection::vec(
                (
                    prop::array::uniform2(-1.0..1.0f64),
                    prop::array::uniform2(-30.0..30.0f64),
                    prop::array::uniform2(0..3u8),
                    0.0..1.0f64,
                ),
                0..300,
            ),
        )
            .prop_map(|(ts, rows)| Trace {
                sample_period: ts,
                samples: rows
                    .into_iter()
                    .enumerate()
                    .map(|(k, (z1, u_cmd, lv, c))| Sample {
                        t: k as Real * ts,
                        z1,
                        u_cmd,
                        v_app: lv.map(|l| Real::from(l) - 1.0),
                        c,
                        ..Sample::default()
                    })
                    .collect(),
            })
    }

    proptest! {
        #[test]
        fn invariants(tr in arb_trace()) {
            let cfg = MetricsConfig::default();
            let m = compute(&tr, &cfg);
            let n = tr.samples.len();
            let slack = 1.0 + 1e-12;
            for (axis, am) in [(Axis::Theta, &m.theta), (Axis::Psi, &m.psi)] {
                prop_assert!(am.rms <= am.max_abs * slack);
                prop_assert!(am.rms_last_half <= am.max_abs * slack);
                prop_assert!(am.iae <= am.max_abs * m.duration * slack);
                prop_assert!(am.ise <= am.max_abs * am.max_abs * m.duration * slack);
                prop_assert!(am.itae <= am.iae * m.duration * slack);
                prop_assert!(am.switches <= n.saturating_sub(1) as u64);
                prop_assert!((0.0..=1.0).contains(&am.saturated_fraction));
                prop_assert!(am.tv_per_s >= 0.0 && am.tv_per_s_start >= 0.0);
                // each step is at most 2·max|z|
                prop_assert!(am.tv_per_s * m.duration
                    <= 2.0 * am.max_abs * n.saturating_sub(1) as Real * slack);
                prop_assert!(am.sign_changes_start <= n.saturating_sub(1) as u64);
                // the ripple equals the moving mean computed window by window
                let h = ripple_half_width(tr.sample_period);
                let naive = |x: &[Real]| {
                    let w = 2 * h + 1;
                    if x.len() < w {
                        return 0.0;
                    }
                    let sq: Real = (h..x.len() - h)
                        .map(|k| {
                            let mean = x[k - h..=k + h].iter().sum::<Real>() / w as Real;
                            (x[k] - mean).powi(2)
                        })
                        .sum();
                    (sq / (x.len() - 2 * h) as Real).sqrt()
                };
                let u: Vec<Real> = tr.samples.iter().map(|s| s.u_cmd[axis.index()]).collect();
                let v: Vec<Real> = tr.samples.iter().map(|s| s.v_app[axis.index()]).collect();
                prop_assert!((am.u_ripple_rms - naive(&u)).abs() <= 1e-9 * (1.0 + naive(&u)));
                prop_assert!((am.v_ripple_rms - naive(&v)).abs() <= 1e-9 * (1.0 + naive(&v)));
                if let Some(ts) = am.settling_time {
                    prop_assert!(ts >= 0.0 && ts <= tr.samples[n - 1].t);
                    prop_assert!(tr.samples.iter().filter(|s| s.t >= ts)
                        .all(|s| s.z1[axis.index()].abs() <= cfg.settle_band));
                }
                prop_assert_eq!(am, &axis_metrics(&tr, axis, &cfg));
            }
            // the one-pass computation equals the defining functions bit for bit
            prop_assert_eq!(m.min_margin.to_bits(), min_margin(&tr).to_bits());
            prop_assert_eq!(m.violations, violations(&tr));
            prop_assert_eq!(m.first_violation, first_violation(&tr));
            prop_assert!(m.violations <= n as u64);
            prop_assert_eq!(m.violations > 0, m.first_violation.is_some());
            prop_assert_eq!(m.violations > 0, m.min_margin <= 0.0 && n > 0);
            let json = serde_json::to_string(&m).unwrap();
            prop_assert!(!json.contains("NaN"));
        }
    }
}
