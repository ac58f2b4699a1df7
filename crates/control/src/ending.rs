//! How a run ends, for every driver: the offline loop, a flight, a binding's loop. One type,
//! [`Termination`], whose [`Stopped`](Termination::Stopped) variant holds the causes only a
//! real-time run has ([`StopCause`]), and one report of a non-finite number where it arises
//! ([`NonFinite`]), so that the message "non-finite value of … at t" is written once.

use core::fmt;

use helictl_core::Real;
use serde::{Serialize, Serializer};

/// A non-finite number caught where it arose: the variable (`measurement[2]`, `u_cmd[0]`,
/// `theta`, …) and the sample time. Reported, never repaired: the step that met it is not
/// taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("non-finite value of {variable} at t = {t} s")]
pub struct NonFinite {
    /// Sample time at which it appeared (s).
    pub t: Real,
    /// The variable's name as traces and errors write it.
    pub variable: String,
}

/// A controller that is not built in failed at a step: its `step` reported a fault
/// ([`Controller::fault`](helictl_core::controller::Controller::fault): a plugin's non-zero
/// return, a callback's exception) or returned a non-finite command. The step's command is
/// discarded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("controller {controller} failed at t = {t} s: {message}")]
pub struct ControllerFault {
    /// Sample time of the failed step (s).
    pub t: Real,
    /// Who failed, as the control path labels it (`` `my-pd` (plugin mypd, …) ``).
    pub controller: String,
    /// What failed.
    pub message: String,
}

/// Why a control step was not taken: a non-finite measurement or built-in command, or a
/// fault of a user's controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A non-finite measurement, or a built-in's non-finite command.
    #[error(transparent)]
    NonFinite(#[from] NonFinite),
    /// A user's controller failed.
    #[error(transparent)]
    Controller(#[from] ControllerFault),
}

/// Why a real-time run was stopped before its end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopCause {
    /// SIGINT or SIGTERM.
    Interrupted,
    /// A supervisor limit tripped (`pitch`, `yaw`, `rate`), or the rig was outside a limit
    /// before arming.
    Safety(&'static str),
    /// The rig's watchdog expired.
    Watchdog,
    /// Measurements stopped arriving.
    RigLost,
    /// A rig call failed.
    Failed(String),
}

impl StopCause {
    /// The cause as `summary.json` names it (`interrupted`, `safety:pitch`, `watchdog`,
    /// `rig-lost`, `failed`).
    pub fn name(&self) -> String {
        match self {
            StopCause::Interrupted => "interrupted".into(),
            StopCause::Safety(l) => format!("safety:{l}"),
            StopCause::Watchdog => "watchdog".into(),
            StopCause::RigLost => "rig-lost".into(),
            StopCause::Failed(_) => "failed".into(),
        }
    }
}

impl fmt::Display for StopCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl Serialize for StopCause {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

/// Why a run ended (`summary.json` → `termination`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum Termination {
    /// All samples were computed.
    Completed,
    /// A non-finite number appeared in `variable` at time `t`.
    NonFinite {
        /// Sample time at which it appeared (s).
        t: Real,
        /// The variable (`theta`, `psi_dot`, `u_cmd[0]`, …).
        variable: String,
    },
    /// A real-time run was stopped before its end (a signal, the safety supervisor, the
    /// rig).
    Stopped {
        /// Sample time at which the stop began (s).
        t: Real,
        /// Why (`interrupted`, `safety:pitch`, … in `summary.json`).
        cause: StopCause,
    },
    /// A user's controller failed (see [`ControllerFault`]).
    Controller {
        /// Sample time of the failed step (s).
        t: Real,
        /// Who failed.
        controller: String,
        /// What failed.
        message: String,
    },
    /// The integrator failed (step size underflow, too many steps).
    Integrator {
        /// Sample time at which it failed (s).
        t: Real,
        /// The integrator's message.
        message: String,
    },
}

impl From<NonFinite> for Termination {
    fn from(e: NonFinite) -> Self {
        Termination::NonFinite {
            t: e.t,
            variable: e.variable,
        }
    }
}

impl From<ControllerFault> for Termination {
    fn from(e: ControllerFault) -> Self {
        Termination::Controller {
            t: e.t,
            controller: e.controller,
            message: e.message,
        }
    }
}

impl From<StepError> for Termination {
    fn from(e: StepError) -> Self {
        match e {
            StepError::NonFinite(e) => e.into(),
            StepError::Controller(e) => e.into(),
        }
    }
}

impl Termination {
    /// Whether the run computed every sample.
    pub fn is_complete(&self) -> bool {
        matches!(self, Termination::Completed)
    }

    /// The reason as a flight's `summary.json` names it (`stop_reason`): `completed`,
    /// `non-finite`, `integrator`, or the [`StopCause`]'s name.
    pub fn name(&self) -> String {
        match self {
            Termination::Completed => "completed".into(),
            Termination::NonFinite { .. } => "non-finite".into(),
            Termination::Controller { .. } => "controller".into(),
            Termination::Stopped { cause, .. } => cause.name(),
            Termination::Integrator { .. } => "integrator".into(),
        }
    }

    /// The reason in words for a person (a flight's `stop_message`): the non-finite
    /// variable and time, a failed call's message, or the name.
    pub fn message(&self) -> String {
        match self {
            Termination::NonFinite { t, variable } => NonFinite {
                t: *t,
                variable: variable.clone(),
            }
            .to_string(),
            Termination::Stopped {
                cause: StopCause::Failed(m),
                ..
            } => format!("failed: {m}"),
            Termination::Integrator { t, message } => {
                format!("integrator failed at t = {t} s: {message}")
            }
            Termination::Controller { .. } => self.to_string(),
            other => other.name(),
        }
    }

    /// The exit code of the process that ran it: 0 completed, 1 a failure (a failed rig
    /// call, the integrator, a user's controller), 3 stopped by the supervisor, the rig, a signal or a
    /// non-finite number.
    pub fn exit_code(&self) -> i32 {
        match self {
            Termination::Completed => 0,
            Termination::Stopped {
                cause: StopCause::Failed(_),
                ..
            }
            | Termination::Integrator { .. }
            | Termination::Controller { .. } => 1,
            _ => 3,
        }
    }
}

impl fmt::Display for Termination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Termination::Completed => write!(f, "completed"),
            Termination::NonFinite { t, variable } => {
                write!(f, "non-finite value of {variable} at t = {t} s")
            }
            Termination::Stopped { t, cause } => write!(f, "stopped at t = {t} s: {cause}"),
            Termination::Integrator { t, message } => {
                write!(f, "integrator failed at t = {t} s: {message}")
            }
            Termination::Controller {
                t,
                controller,
                message,
            } => write!(f, "controller {controller} failed at t = {t} s: {message}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_messages_and_exit_codes_of_every_ending() {
        let nf = Termination::from(NonFinite {
            t: 0.5,
            variable: "u_cmd[1]".into(),
        });
        assert_eq!(nf.message(), "non-finite value of u_cmd[1] at t = 0.5 s");
        assert_eq!(nf.to_string(), nf.message());
        assert_eq!((nf.name().as_str(), nf.exit_code()), ("non-finite", 3));
        let stopped = |cause| Termination::Stopped { t: 1.0, cause };
        let safety = stopped(StopCause::Safety("pitch"));
        assert_eq!(
            (safety.name().as_str(), safety.exit_code()),
            ("safety:pitch", 3)
        );
        let failed = stopped(StopCause::Failed("sendto: refused".into()));
        assert_eq!(failed.message(), "failed: sendto: refused");
        assert_eq!(failed.exit_code(), 1);
        assert_eq!(Termination::Completed.exit_code(), 0);
        // summary.json: the cause is its name, as a string
        let json = serde_json::to_string(&stopped(StopCause::RigLost)).unwrap();
        assert_eq!(json, r#"{"reason":"stopped","t":1.0,"cause":"rig-lost"}"#);
        let fault = Termination::from(StepError::from(ControllerFault {
            t: 0.25,
            controller: "`my-pd` (plugin mypd, /p/libmypd.so)".into(),
            message: "its step returned 7".into(),
        }));
        assert_eq!(
            fault.message(),
            "controller `my-pd` (plugin mypd, /p/libmypd.so) failed at t = 0.25 s: its step returned 7"
        );
        assert_eq!(
            (fault.name().as_str(), fault.exit_code()),
            ("controller", 1)
        );
    }
}
