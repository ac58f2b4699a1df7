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
    /// Schedule `[t, V_f, V_d]` (s, V, V), times strictly increasing, at most
    /// `MAX_STEPS` (64).
    #[cfg_attr(feature = "serde", serde(deserialize_with = "steps_at_most_max"))]
    pub steps: heapless::Vec<[Real; 3], MAX_STEPS>,
}

/// Reads a schedule, refusing one longer than `MAX_STEPS` with the limit in the message.
#[cfg(feature = "serde")]
fn steps_at_most_max<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<heapless::Vec<[Real; 3], MAX_STEPS>, D::Error> {
    struct Steps;
    impl<'de> serde::de::Visitor<'de> for Steps {
        type Value = heapless::Vec<[Real; 3], MAX_STEPS>;
        fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
            write!(f, "a sequence of at most {MAX_STEPS} steps [t, V_f, V_d]")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(
            self,
            mut seq: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = heapless::Vec::new();
            let mut n = 0usize;
            while let Some(step) = seq.next_element::<[Real; 3]>()? {
                n += 1;
                if out.push(step).is_err() {
                    while seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                        n += 1;
                    }
                    return Err(serde::de::Error::custom(format_args!(
                        "{n} steps is more than the {MAX_STEPS} a schedule may hold"
                    )));
                }
            }
            Ok(out)
        }
    }
    d.deserialize_seq(Steps)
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
