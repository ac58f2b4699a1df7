//! `helictl plot` (in progress).
use crate::errors::CliResult;

/// Arguments of `helictl plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// trace.csv files.
    pub traces: Vec<std::path::PathBuf>,
}

/// Runs `helictl plot`.
pub fn plot(_a: &PlotArgs, _quiet: bool) -> CliResult {
    Err(crate::errors::input(anyhow::anyhow!("not available yet")))
}
