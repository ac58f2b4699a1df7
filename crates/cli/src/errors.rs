//! Exit codes: 2 for bad input (nothing written), 1 for a run that failed, 3 for a
//! real-time run stopped by its supervisor, its rig or a signal.

use std::fmt;

/// A command's failure, classified for the exit code.
#[derive(Debug)]
pub enum CliError {
    /// The user's input is wrong (scenario, arguments, files): exit code 2, no output.
    Input(anyhow::Error),
    /// The input was fine but a run failed (non-finite state, I/O while writing): exit 1.
    Failed(anyhow::Error),
    /// A real-time run was stopped by its safety supervisor, the rig or a signal: exit 3.
    Stopped(anyhow::Error),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Stopped(_) => 3,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Input(e) | CliError::Failed(e) | CliError::Stopped(e) => write!(f, "{e:#}"),
        }
    }
}

/// `Result` of a command.
pub type CliResult<T = ()> = Result<T, CliError>;

/// Marks an error as bad input.
pub fn input<E: Into<anyhow::Error>>(e: E) -> CliError {
    CliError::Input(e.into())
}

/// Marks an error as a failed run.
pub fn failed<E: Into<anyhow::Error>>(e: E) -> CliError {
    CliError::Failed(e.into())
}
