//! Open-loop voltages: a constant or a step schedule, for model checks and identification.

use super::{Controller, Diagnostics};
use crate::error::{ParamError, finite};
use crate::plant::State;
use crate::reference::RefSample;
use crate::{Real, Vec2};

/// Most steps a schedule may hold.
pub const MAX_STEPS: usize = 64;

/// Open-loop input (scenario `kind = "open-loop"`): `voltage` until the first step, then
/// `steps = [[t, V_f, V_d], ...]` each from its time on (times increasing).
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct OpenLoopParams {
    /// Constant voltages `[V_f, V_d]` (V), applied before the first step (0 if omitted).
    pub voltage: [Real; 2],
    /// Schedule `[t, V_f, V_d]` (s, V, V), times strictly increasing.
    pub steps: heapless::Vec<[Real; 3], MAX_STEPS>,
}

/// The open-loop "controller".
#[derive(Debug, Clone)]
pub struct OpenLoop {
    params: OpenLoopParams,
}

impl OpenLoop {
    /// Checks finiteness and increasing step times.
    pub fn new(p: &OpenLoopParams) -> Result<Self, ParamError> {
        finite("voltage", p.voltage[0])?;
        finite("voltage", p.voltage[1])?;
        let mut last = Real::NEG_INFINITY;
        for s in &p.steps {
            for &v in s {
                finite("steps", v)?;
            }
            if s[0] <= last {
                return Err(ParamError::OutOfRange {
                    field: "steps",
                    value: s[0],
                    valid: "step times strictly increasing",
                });
            }
            last = s[0];
        }
        Ok(OpenLoop { params: p.clone() })
    }
}

impl Controller for OpenLoop {
    fn step(&mut self, t: Real, _y: &State, _r: &RefSample) -> Vec2 {
        let mut v = self.params.voltage;
        for s in &self.params.steps {
            if s[0] <= t {
                v = [s[1], s[2]];
            } else {
                break;
            }
        }
        Vec2::new(v[0], v[1])
    }
    fn reset(&mut self) {}
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
}
