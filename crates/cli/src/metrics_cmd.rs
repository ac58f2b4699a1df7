//! `helictl metrics`: the SPEC §8 metrics of any trace (the `metrics` object of
//! `summary.json`), from a trace file or a run's folder, with the scenario beside it or the
//! one given.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use helictl_scenario::Scenario;
use helictl_tracefile::anytrace::{self, MetricsContext};

use crate::errors::{CliResult, failed, input};
use crate::output::write_atomic;

/// `helictl metrics TRACE [--scenario FILE] [--out FILE]`.
// clap's `--help` text, written for a terminal.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Args)]
pub struct MetricsArgs {
    /// A trace (trace.csv, trace.parquet, or any CSV/Parquet with the columns t, z11, z12 (or
    /// theta, theta_d, psi, psi_d), c, u1, u2, qu1, qu2), or a run's folder.
    pub trace: PathBuf,
    /// The scenario (file or preset) for the sample period, c(t), the settling band and
    /// v_max; default: scenario.toml beside the trace, if there is one.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Write the metrics (JSON) to this file instead of printing them.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The scenario of a trace: `--scenario`, else `scenario.toml` beside the trace, else none.
fn scenario_of(args: &MetricsArgs, trace: &Path) -> CliResult<Option<Scenario>> {
    let spec = match &args.scenario {
        Some(s) => s.clone(),
        None => {
            let beside = trace
                .parent()
                .unwrap_or(Path::new("."))
                .join("scenario.toml");
            if !beside.is_file() {
                return Ok(None);
            }
            beside.display().to_string()
        }
    };
    let s = Scenario::load(&spec, &[])
        .with_context(|| format!("the scenario of the trace ({spec})"))
        .map_err(input)?;
    Ok(Some(s))
}

/// `helictl metrics`.
pub fn metrics(args: &MetricsArgs, quiet: bool) -> CliResult {
    let trace = anytrace::trace_file(&args.trace).map_err(input)?;
    let ctx = match scenario_of(args, &trace)? {
        Some(s) => MetricsContext::of_scenario(&s),
        None => MetricsContext::default(),
    };
    let m = anytrace::metrics_of_file(&trace, &ctx).map_err(input)?;
    let mut text = serde_json::to_string_pretty(&m).map_err(failed)?;
    text.push('\n');
    match &args.out {
        Some(out) => {
            write_atomic(out, text.as_bytes()).map_err(failed)?;
            if !quiet {
                eprintln!("wrote {}", out.display());
            }
        }
        None => print!("{text}"),
    }
    Ok(())
}
