//! PD baseline, Eq. 62: `u = −K_p z1 − K_d ż1`, optionally with gravity feed-forward.

use super::{Controller, ControllerContext, Diagnostics, gap};
use crate::error::{ParamError, finite};
use crate::plant::{PlantParams, State};
use crate::reference::RefSample;
use crate::{Real, Vec2};

/// PD gains (scenario `kind = "pd"` or `"pd-gravity"`). Paper: K_p = 36 I, K_d = 40 I.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct PdParams {
    /// Proportional gain per axis, diagonal of K_p (V/rad).
    pub kp: [Real; 2],
    /// Derivative gain per axis, diagonal of K_d (V·s/rad).
    pub kd: [Real; 2],
}

impl Default for PdParams {
    fn default() -> Self {
        PdParams {
            kp: [36.0, 36.0],
            kd: [40.0, 40.0],
        }
    }
}

/// The PD controller of Eq. 62. With `gravity`, adds `K⁻¹[m g l cos θ, 0]` from the nominal
/// model (the `pd-gravity` variant), which removes the steady pitch offset of the plain PD.
#[derive(Debug, Clone)]
pub struct Pd {
    params: PdParams,
    plant: PlantParams,
    ctx: ControllerContext,
    gravity: bool,
    diag: Diagnostics,
}

impl Pd {
    /// A PD controller; gains must be finite.
    pub fn new(p: &PdParams, ctx: &ControllerContext, gravity: bool) -> Result<Self, ParamError> {
        for v in p.kp {
            finite("kp", v)?;
        }
        for v in p.kd {
            finite("kd", v)?;
        }
        Ok(Pd {
            params: *p,
            plant: ctx.plant,
            ctx: *ctx,
            gravity,
            diag: Diagnostics::default(),
        })
    }
}

impl Controller for Pd {
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        let z1 = y.q1 - r.qd;
        let z1_dot = y.q2 - r.qd_dot;
        let mut u = Vec2::new(
            -self.params.kp[0] * z1[0] - self.params.kd[0] * z1_dot[0],
            -self.params.kp[1] * z1[1] - self.params.kd[1] * z1_dot[1],
        );
        if self.gravity {
            u += self.plant.gravity_voltages(y.q1[0]);
        }
        self.diag.v1 = 0.5 * z1.norm_squared();
        let c = self.ctx.constraint.c(t);
        self.diag.barrier_gap = gap(c, &z1);
        self.diag.c = Some(c);
        super::finite_command(u)
    }
    fn reset(&mut self) {
        self.diag = Diagnostics::default();
    }
    fn diagnostics(&self) -> Diagnostics {
        self.diag
    }
}
