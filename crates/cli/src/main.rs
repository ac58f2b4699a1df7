//! `helictl`: run, compare, sweep and plot 2-DOF helicopter control scenarios, and
//! reproduce the paper's figures.

use helictl_commands::{
    commands, fly_cmd, identify_cmd, metrics_cmd, output, paper_cmd, plot_cmd, sweep_cmd, tune_cmd,
};

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Nonlinear adaptive control of a 2-DOF laboratory helicopter: the fixed-time NN
/// controller with input quantization and output constraints, its baselines, and the
/// paper's comparisons.
#[derive(Parser)]
#[command(name = "helictl", version, about)]
struct Cli {
    /// Print nothing but errors (and the tables a command exists to print).
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

// The doc comments of the arguments are clap's `--help` text, written for a terminal
// (`[[case]]`, `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Subcommand)]
enum Command {
    /// Run one controller of a scenario (the first, or --controller) and write
    /// trace.csv (or trace.parquet), summary.json and the resolved scenario.toml.
    Run(commands::RunArgs),
    /// Run every controller (and case) of a scenario; print and save a comparison table.
    Compare {
        /// Scenario file or preset name.
        scenario: String,
        /// Output directory (default: out/<scenario>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a value: --set key.path=value.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Trace file format: trace.csv, trace.parquet or trace.mcap (Foxglove, PlotJuggler).
        #[arg(long, value_enum, default_value_t)]
        format: output::TraceFormat,
        /// Replace the files of another run, flight or command found in the output folder
        /// (without it such a folder is refused; a rerun of the same run replaces its own).
        #[arg(long)]
        force: bool,
    },
    /// List the shipped scenario presets.
    Scenarios,
    /// Validate a scenario without running it.
    Check {
        /// Scenario file or preset name.
        scenario: String,
        /// Override a value: --set key.path=value.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Reproduce every figure of the paper with a self-contained HTML report.
    Paper(paper_cmd::PaperArgs),
    /// Plot trace files (trace.csv or trace.parquet, overlaid) as PNG or SVG.
    Plot(plot_cmd::PlotArgs),
    /// Run a parameter sweep (grid or Monte Carlo) in parallel, optionally one shard.
    Sweep(sweep_cmd::SweepArgs),
    /// Merge the shard files of one sweep.
    Merge(sweep_cmd::MergeArgs),
    /// Fly the scenario's controller against a rig in real time (in-process `--rig sim`, or
    /// a rig on the network `--rig udp://HOST:PORT`).
    Fly(fly_cmd::FlyArgs),
    /// Virtual rigs: `helictl rig serve SCENARIO --listen 127.0.0.1:PORT`.
    Rig(fly_cmd::RigArgs),
    /// Fit the plant parameters of Eq. 1-7 to a record (trace.csv of run or fly, or any CSV):
    /// plant.toml, identify.json and a figure.
    Identify(identify_cmd::IdentifyArgs),
    /// The metrics of summary.json (SPEC §8) for any trace with the columns they need
    /// (trace.csv/.parquet, a rig's log), as JSON.
    Metrics(metrics_cmd::MetricsArgs),
    /// Tune a controller's gains by CMA-ES on full simulations (optionally on Monte Carlo
    /// plants): best.toml, tune.csv and figures.
    Tune(tune_cmd::TuneArgs),
}

fn main() {
    restore_sigpipe();
    let cli = Cli::parse();
    let q = cli.quiet;
    let result = match &cli.command {
        Command::Run(a) => commands::cmd_run(a, q),
        Command::Compare {
            scenario,
            out,
            sets,
            format,
            force,
        } => commands::cmd_compare(scenario, out.as_deref(), sets, *format, *force, q),
        Command::Scenarios => commands::cmd_scenarios(),
        Command::Check { scenario, sets } => commands::cmd_check(scenario, sets),
        Command::Paper(a) => paper_cmd::paper(a, q),
        Command::Plot(a) => plot_cmd::plot(a, q),
        Command::Sweep(a) => sweep_cmd::sweep(a, q),
        Command::Merge(a) => sweep_cmd::merge(a, q),
        Command::Fly(a) => fly_cmd::fly(a, q),
        Command::Rig(a) => fly_cmd::rig(a, q),
        Command::Identify(a) => identify_cmd::identify(a, q),
        Command::Tune(a) => tune_cmd::tune(a, q),
        Command::Metrics(a) => metrics_cmd::metrics(a, q),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}

/// Dies quietly on a closed pipe (`helictl scenarios | head -1`) as command-line tools do,
/// instead of panicking on the failed write: Rust starts programs with SIGPIPE ignored.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: called first in main, before any thread exists; SIG_DFL is always valid.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
