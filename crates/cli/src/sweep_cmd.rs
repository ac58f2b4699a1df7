//! `helictl sweep` and `helictl merge` (in progress).
use crate::errors::CliResult;

/// Arguments of `helictl sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// Sweep file.
    pub sweep: std::path::PathBuf,
}

/// Arguments of `helictl merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard directories or files.
    pub dirs: Vec<std::path::PathBuf>,
}

/// Runs `helictl sweep`.
pub fn sweep(_a: &SweepArgs, _quiet: bool) -> CliResult {
    Err(crate::errors::input(anyhow::anyhow!("not available yet")))
}

/// Runs `helictl merge`.
pub fn merge(_a: &MergeArgs, _quiet: bool) -> CliResult {
    Err(crate::errors::input(anyhow::anyhow!("not available yet")))
}
