//! Recorded trajectories: one [`Sample`] per control period (SPEC §6 step 5, §8).

use helictl_core::Real;

use crate::path::Step;

/// The names of the mandatory `trace.csv` columns, in order (SPEC §8).
pub const TRACE_HEADER: [&str; 14] = [
    "t",
    "theta",
    "psi",
    "theta_dot",
    "psi_dot",
    "theta_d",
    "psi_d",
    "z11",
    "z12",
    "c",
    "u1",
    "u2",
    "qu1",
    "qu2",
];

/// Optional diagnostic columns written after [`TRACE_HEADER`].
pub const DIAGNOSTIC_HEADER: [&str; 2] = ["theta_hat_norm", "delta_hat"];

/// The number of columns of a row: [`TRACE_HEADER`] then [`DIAGNOSTIC_HEADER`].
pub const COLUMNS: usize = TRACE_HEADER.len() + DIAGNOSTIC_HEADER.len();

/// One row of a trace: the state at `t_k`, the reference at `t_k`, and the inputs held over
/// `[t_k, t_{k+1})`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Sample time `t_k = k·Ts` (s).
    pub t: Real,
    /// The state `[θ, ψ, θ̇, ψ̇]` at `t_k` (rad, rad/s): offline the true plant's, on a
    /// flight the measurement (the rig's true state is not known to the controller).
    pub x: [Real; 4],
    /// Reference `q_d(t_k) = [θ_d, ψ_d]` (rad).
    pub qd: [Real; 2],
    /// Tracking error `z1 = q1 − q_d` (Eq. 24) from [`x`](Self::x) (rad).
    pub z1: [Real; 2],
    /// Constraint bound `c(t_k)` (Eq. 28) (rad).
    pub c: Real,
    /// Controller output `u_cmd` (V).
    pub u_cmd: [Real; 2],
    /// Applied voltage `v_app` after saturation, quantization and the motor limit (V).
    pub v_app: [Real; 2],
    /// ‖Θ̂‖ (Frobenius) of the controller's NN weights; 0 for controllers without one.
    pub theta_hat_norm: Real,
    /// δ̂ of Eq. 39; 0 for controllers without one.
    pub delta_hat: Real,
}

impl Sample {
    /// The row of sample time `t` with state `x` (offline the true state, on a flight the
    /// measurement) and the control step taken there: `z1 = x[0..2] − q_d` (Eq. 24).
    #[inline]
    pub fn new(t: Real, x: [Real; 4], step: &Step) -> Sample {
        let qd = step.reference().qd;
        let d = step.diagnostics();
        Sample {
            t,
            x,
            qd: [qd[0], qd[1]],
            z1: [x[0] - qd[0], x[1] - qd[1]],
            c: step.c(),
            u_cmd: step.u_cmd(),
            v_app: step.v_app(),
            theta_hat_norm: d.theta_hat_norm,
            delta_hat: d.delta_hat,
        }
    }

    /// The row's values in the order of [`TRACE_HEADER`] then [`DIAGNOSTIC_HEADER`].
    pub fn columns(&self) -> [Real; TRACE_HEADER.len() + DIAGNOSTIC_HEADER.len()] {
        [
            self.t,
            self.x[0],
            self.x[1],
            self.x[2],
            self.x[3],
            self.qd[0],
            self.qd[1],
            self.z1[0],
            self.z1[1],
            self.c,
            self.u_cmd[0],
            self.u_cmd[1],
            self.v_app[0],
            self.v_app[1],
            self.theta_hat_norm,
            self.delta_hat,
        ]
    }

    /// The names of [`Sample::columns`]' values: [`TRACE_HEADER`] then
    /// [`DIAGNOSTIC_HEADER`].
    pub fn column_names() -> [&'static str; COLUMNS] {
        core::array::from_fn(|i| {
            TRACE_HEADER
                .get(i)
                .copied()
                .unwrap_or_else(|| DIAGNOSTIC_HEADER[i - TRACE_HEADER.len()])
        })
    }
}

/// A recorded run: samples in time order plus the sample period.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Control period `Ts` (s).
    pub sample_period: Real,
    /// One sample per control period, in time order.
    pub samples: Vec<Sample>,
}
