//! `helictl paper` (in progress).
use crate::errors::CliResult;

/// Arguments of `helictl paper`.
#[derive(clap::Args)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    pub out: std::path::PathBuf,
}

/// Runs `helictl paper`.
pub fn paper(_a: &PaperArgs, _quiet: bool) -> CliResult {
    Err(crate::errors::input(anyhow::anyhow!("not available yet")))
}
