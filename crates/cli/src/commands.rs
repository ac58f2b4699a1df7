//! `run`, `compare`, `check` and `scenarios`.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use helictl_scenario::{PRESETS, Scenario};
use helictl_sim::accuracy;
use helictl_sim::run::{self, RunResult, Summary};
use rayon::prelude::*;

use crate::errors::{CliResult, failed, input};
use crate::output::{SignalGuardedFile, TraceFormat, ensure_dir, write_json};
use crate::progress::Progress;

/// Loads, applies `--set`, and optionally picks one case and one controller.
pub fn load(
    spec: &str,
    sets: &[String],
    case: Option<&str>,
    controller: Option<&str>,
) -> CliResult<Scenario> {
    let mut s = Scenario::load(spec, sets).map_err(input)?;
    if let Some(c) = case {
        s = s.case(c).map_err(input)?;
    }
    if let Some(c) = controller {
        s.select_controller(c).map_err(input)?;
    }
    s.validate().map_err(input)?;
    Ok(s)
}

/// One (case, controller) job of a scenario.
pub struct Job {
    /// Case name, if the scenario has cases.
    pub case: Option<String>,
    /// The single-case scenario.
    pub scenario: Scenario,
    /// Index into its controllers.
    pub controller: usize,
    /// Run with a flight's safety supervisor between the controller and the actuator chain
    /// (`run --supervisor`).
    pub supervised: bool,
}

impl Job {
    /// `case/controller` or `controller`.
    pub fn label(&self) -> String {
        let c = &self.scenario.controllers[self.controller].name;
        match &self.case {
            Some(k) => format!("{k}/{c}"),
            None => c.clone(),
        }
    }
    /// Where its outputs go under `base`: `base[/case][/controller]`.
    pub fn dir(&self, base: &Path, with_controller: bool) -> PathBuf {
        let mut d = base.to_path_buf();
        if let Some(c) = &self.case {
            d.push(c);
        }
        if with_controller {
            d.push(&self.scenario.controllers[self.controller].name);
        }
        d
    }
    /// The scenario reduced to this job's controller, for `scenario.toml`.
    pub fn resolved(&self) -> Scenario {
        let mut s = self.scenario.clone();
        s.controllers = vec![s.controllers[self.controller].clone()];
        s
    }
}

/// Every (case, controller) pair of `s`.
pub fn jobs(s: &Scenario, only_first_controller: bool) -> CliResult<Vec<Job>> {
    let mut out = Vec::new();
    for (case, sc) in s.expand_cases().map_err(input)? {
        let n = if only_first_controller {
            1
        } else {
            sc.controllers.len()
        };
        for i in 0..n {
            out.push(Job {
                supervised: false,
                case: case.clone(),
                scenario: sc.clone(),
                controller: i,
            });
        }
    }
    Ok(out)
}

/// Runs one job with a delayed progress bar.
pub fn run_job(job: &Job, quiet: bool) -> CliResult<RunResult> {
    let mut progress = Progress::new(&job.label(), job.scenario.sim.samples(), quiet);
    run_observed(job, &mut progress)
}

/// Runs one job feeding `observer`, through the flight's safety supervisor when
/// `job.supervised`: armed at the initial state as a flight arms at its first measurement,
/// it clamps and slew-limits every command (`safety.v_max`, `safety.slew_rate`) exactly as
/// in flight, and `summary.json` counts what it changed. Its trips and stop ramp are the
/// flight's alone: offline there is no rig to stop.
fn run_observed(
    job: &Job,
    observer: &mut dyn helictl_sim::simulation::Observer,
) -> CliResult<RunResult> {
    let s = &job.scenario;
    let entry = &s.controllers[job.controller];
    let mut supervisor = None;
    if job.supervised {
        let mut sup =
            helictl_rig::supervisor::Supervisor::new(&s.safety, s.v_max(), s.sim.sample_period);
        let y0 = helictl_core::plant::State::from_array(s.initial.to_array());
        sup.arm(&y0)
            .map_err(|e| input(anyhow!("--supervisor: the supervisor does not arm: {e}")))?;
        supervisor = Some(sup);
    }
    let mut unchanged = helictl_control::path::Unchanged;
    let stage: &mut dyn helictl_control::path::CommandStage = match supervisor.as_mut() {
        Some(sup) => sup,
        None => &mut unchanged,
    };
    let never = std::sync::atomic::AtomicBool::new(false);
    let ran = run::run_staged(s, entry, Some(observer), &never, stage);
    Ok(ran.map_err(input)?.expect("`never` is never set"))
}

/// Runs one job with its trace's CSV text formatted and written to `path` under a
/// temporary name while the run goes on (`helictl_tracefile::csvio::StreamingCsv`); the pending
/// file is renamed into place by [`write_run`], or removed if the run fails or a SIGINT or
/// SIGTERM interrupts it ([`SignalGuardedFile`]). `path`'s directory is created first, and
/// removed again if the run fails before producing anything and the directory was new.
pub fn run_job_streaming(
    job: &Job,
    quiet: bool,
    path: &Path,
) -> CliResult<(RunResult, SignalGuardedFile, std::fs::File)> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let new_dir = !dir.exists();
    ensure_dir(dir).map_err(failed)?;
    let run = || -> CliResult<(RunResult, SignalGuardedFile, std::fs::File)> {
        let (pending, file) = SignalGuardedFile::create(path).map_err(failed)?;
        let mut progress = Progress::new(&job.label(), job.scenario.sim.samples(), quiet);
        let mut text = helictl_tracefile::csvio::StreamingCsv::to_sink(true, file);
        let mut both = helictl_sim::simulation::Observers(vec![&mut progress, &mut text]);
        let r = run_observed(job, &mut both)?;
        let file = text
            .finish()
            .with_context(|| format!("writing {}", path.display()))
            .map_err(failed)?;
        Ok((r, pending, file))
    };
    let result = run();
    if result.is_err() && new_dir {
        // only an empty directory is removed: nothing of a user's is lost
        let _ = std::fs::remove_dir(dir);
    }
    result
}

/// How [`write_run`] gets the trace file.
pub enum TraceOut {
    /// Written from the run's recorded trace, in this format.
    Format(TraceFormat),
    /// Written during the run ([`run_job_streaming`]): only renamed into place.
    Streamed(SignalGuardedFile, std::fs::File),
}

/// Writes `trace.csv` (or `trace.parquet`), `summary.json` and `scenario.toml` of one run
/// into `dir`.
pub fn write_run(dir: &Path, job: &Job, result: &RunResult, trace: TraceOut) -> CliResult {
    ensure_dir(dir).map_err(failed)?;
    // every file is written before any replaces an earlier run's: one set, or none
    let mut set = crate::output::FileSet::default();
    let format = match &trace {
        TraceOut::Format(format) => {
            let path = dir.join(format!("trace.{}", format.extension()));
            set.add_trace(&path, &result.trace, *format)
                .map_err(failed)?;
            *format
        }
        TraceOut::Streamed(..) => TraceFormat::Csv,
    };
    let mut summary = serde_json::to_string_pretty(&result.summary)
        .map_err(|e| failed(anyhow!("summary.json: {e}")))?;
    summary.push('\n');
    set.add(&dir.join("summary.json"), summary.as_bytes())
        .map_err(failed)?;
    let toml = job.resolved().to_resolved_toml();
    set.add(&dir.join("scenario.toml"), toml.as_bytes())
        .map_err(failed)?;
    if let TraceOut::Streamed(pending, file) = trace {
        pending.commit(file, false).map_err(failed)?;
    }
    set.commit().map_err(failed)?;
    // an earlier run's trace in another format is not this run's
    for other in [TraceFormat::Csv, TraceFormat::Parquet, TraceFormat::Mcap] {
        if other != format {
            let _ = std::fs::remove_file(dir.join(format!("trace.{}", other.extension())));
        }
    }
    Ok(())
}

fn default_out(s: &Scenario) -> PathBuf {
    PathBuf::from("out").join(s.name.replace('/', "_"))
}

/// `helictl run`'s arguments.
// The doc comments are clap's `--help` text, written for a terminal (`[[case]]`,
// `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Scenario file or preset name (see `helictl scenarios`).
    pub scenario: String,
    /// Controller name in the scenario (default: its first controller).
    #[arg(long)]
    pub controller: Option<String>,
    /// Only this [[case]] of the scenario (default: every case, one folder each).
    #[arg(long)]
    pub case: Option<String>,
    /// Output directory (default: out/<scenario>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a value: --set key.path=value (e.g. quantizer.kind=none,
    /// controller.proposed.k21=10).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Trace file format: trace.csv, trace.parquet or trace.mcap (Foxglove, PlotJuggler).
    #[arg(long, value_enum, default_value_t)]
    pub format: TraceFormat,
    /// Replace the files of another run, flight or command found in the output folder
    /// (without it such a folder is refused; a rerun of the same run replaces its own).
    #[arg(long)]
    pub force: bool,
    /// Put a flight's safety supervisor between the controller and the actuator chain:
    /// its clamp (safety.v_max) and slew limit (safety.slew_rate) shape every command as
    /// in `fly`, and summary.json counts what they changed.
    #[arg(long)]
    pub supervisor: bool,
}

/// `helictl run`.
pub fn cmd_run(a: &RunArgs, quiet: bool) -> CliResult {
    let (spec, sets, format, force) = (&a.scenario, &a.sets, a.format, a.force);
    let (case, controller) = (a.case.as_deref(), a.controller.as_deref());
    let s = load(spec, sets, case, controller)?;
    let mut list = jobs(&s, true)?;
    for j in &mut list {
        j.supervised = a.supervisor;
    }
    let base = a.out.clone().unwrap_or_else(|| default_out(&s));
    crate::outdir::holding(&base, || {
        refuse_other_runs(&list, &base, false, force)?;
        run_jobs(&list, &base, format, quiet)
    })
}

/// Refuses (before anything runs) run folders under `base` that hold another run's,
/// flight's or command's files, unless `force` ([`crate::outdir::foreign_in_run_dir`]); a
/// comparison's folder (`with_controller`) must not hold a single run's files either.
fn refuse_other_runs(list: &[Job], base: &Path, with_controller: bool, force: bool) -> CliResult {
    let mut foreign = Vec::new();
    for job in list {
        let toml = job.resolved().to_resolved_toml();
        foreign.extend(crate::outdir::foreign_in_run_dir(
            &job.dir(base, with_controller),
            &toml,
        ));
    }
    if with_controller {
        use crate::outdir::{OTHER_COMMAND_FILES, RUN_FILES, present};
        let whose = "a single run's (this folder is a comparison's)";
        foreign.extend(present(base, &RUN_FILES, whose));
        let others: Vec<&str> = OTHER_COMMAND_FILES
            .into_iter()
            .filter(|n| *n != "compare.json")
            .collect();
        foreign.extend(present(base, &others, "another command's output"));
    }
    crate::outdir::refuse_foreign(base, &foreign, force)
}

/// The runs of `helictl run` into `base`.
fn run_jobs(list: &[Job], base: &Path, format: TraceFormat, quiet: bool) -> CliResult {
    let mut incomplete = Vec::new();
    for job in list {
        let dir = job.dir(base, false);
        let (result, trace) = match format {
            TraceFormat::Csv => {
                let (r, pending, file) = run_job_streaming(job, quiet, &dir.join("trace.csv"))?;
                (r, TraceOut::Streamed(pending, file))
            }
            TraceFormat::Parquet | TraceFormat::Mcap => {
                (run_job(job, quiet)?, TraceOut::Format(format))
            }
        };
        write_run(&dir, job, &result, trace)?;
        if !quiet {
            print_summary_line(&job.label(), &result.summary);
            println!("  wrote {}", dir.display());
        }
        if !result.summary.complete {
            incomplete.push((job.label(), result.summary));
        }
    }
    fail_if_incomplete(&incomplete)
}

/// Exit code 1 naming every run that did not complete (their outputs are written already).
fn fail_if_incomplete(runs: &[(String, Summary)]) -> CliResult {
    let bad: Vec<String> = runs
        .iter()
        .filter(|(_, s)| !s.complete)
        .map(|(l, s)| format!("{l}: {}", s.termination))
        .collect();
    if bad.is_empty() {
        Ok(())
    } else {
        Err(failed(anyhow!(
            "run incomplete (trace kept, summary marked incomplete): {}",
            bad.join("; ")
        )))
    }
}

/// `helictl compare`.
pub fn cmd_compare(
    spec: &str,
    out: Option<&Path>,
    sets: &[String],
    format: TraceFormat,
    force: bool,
    quiet: bool,
) -> CliResult {
    let s = load(spec, sets, None, None)?;
    let list = jobs(&s, false)?;
    let base = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| default_out(&s));
    let _lock = crate::outdir::OutDir::claim(&base)?;
    refuse_other_runs(&list, &base, true, force)?;
    let results: Vec<CliResult<RunResult>> = list.par_iter().map(|j| run_job(j, quiet)).collect();
    let mut summaries = Vec::new();
    for (job, r) in list.iter().zip(results) {
        let r = r?;
        write_run(&job.dir(&base, true), job, &r, TraceOut::Format(format))?;
        summaries.push((job.label(), r.summary));
    }
    let table = comparison_table(&summaries);
    print!("{table}");
    let json: Vec<&Summary> = summaries.iter().map(|(_, s)| s).collect();
    write_json(&base.join("compare.json"), &json).map_err(failed)?;
    if !quiet {
        println!("wrote {}", base.display());
    }
    fail_if_incomplete(&summaries)
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3}"))
        .unwrap_or_else(|| "never".into())
}

/// The comparison table printed by `compare`.
pub fn comparison_table(rows: &[(String, Summary)]) -> String {
    let header = [
        "run",
        "RMS θ",
        "RMS ψ",
        "RMS θ 2nd half",
        "RMS ψ 2nd half",
        "max|z11|",
        "max|z12|",
        "min margin",
        "violations",
        "settle (s)",
        "energy",
        "switches",
        "complete",
    ];
    let mut cells: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
    for (label, s) in rows {
        let m = &s.metrics;
        cells.push(vec![
            label.clone(),
            format!("{:.3e}", m.theta.rms),
            format!("{:.3e}", m.psi.rms),
            format!("{:.3e}", m.theta.rms_last_half),
            format!("{:.3e}", m.psi.rms_last_half),
            format!("{:.3e}", m.theta.max_abs),
            format!("{:.3e}", m.psi.max_abs),
            format!("{:.3e}", m.min_margin),
            m.violations.to_string(),
            fmt_opt(m.settling_time),
            format!("{:.1}", m.theta.control_energy + m.psi.control_energy),
            (m.theta.switches + m.psi.switches).to_string(),
            if s.complete {
                "yes".into()
            } else {
                "NO".into()
            },
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            cells
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for (i, row) in cells.iter().enumerate() {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}", w = *w))
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
        if i == 0 {
            out.push_str(&"-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1)));
            out.push('\n');
        }
    }
    out
}

fn print_summary_line(label: &str, s: &Summary) {
    let m = &s.metrics;
    println!(
        "{label}: RMS z = [{:.3e}, {:.3e}] rad, min margin {:.3e} rad, {} violations, settling {}, {} quantizer switches, {:.0}x real time{}",
        m.theta.rms,
        m.psi.rms,
        m.min_margin,
        m.violations,
        fmt_opt(m.settling_time),
        m.theta.switches + m.psi.switches,
        s.real_time_factor,
        if s.complete {
            String::new()
        } else {
            format!(" — INCOMPLETE: {}", s.termination)
        }
    );
}

/// `helictl check`.
pub fn cmd_check(spec: &str, sets: &[String]) -> CliResult {
    let s = load(spec, sets, None, None)?;
    println!("{}: ok", s.name);
    if !s.description.is_empty() {
        println!("  {}", s.description);
    }
    println!(
        "  {} samples of {} s ({} s simulated), integrator {:?}",
        s.sim.samples(),
        s.sim.sample_period,
        s.sim.duration,
        s.sim.integrator
    );
    println!("  controllers: {}", s.controller_names().join(", "));
    if !s.cases.is_empty() {
        println!("  cases: {}", s.case_list());
    }
    integration_check(&s)?;
    for c in &s.controllers {
        if let Some(
            helictl_core::controller::ControllerParams::Proposed(p)
            | helictl_core::controller::ControllerParams::ProposedUnconstrained(p),
        ) = c.params()
        {
            println!(
                "  {}: fixed-time bound T_max = {:.3} s (Eq. 57, ε' = {})",
                c.name,
                p.fixed_time_bound(run::T_MAX_EPSILON),
                run::T_MAX_EPSILON
            );
        }
    }
    Ok(())
}

/// `helictl check`'s estimate of the integration error (SPEC §6 step 4): the largest
/// step-doubling estimate over every case and controller, printed, and a warning naming
/// `sim.substeps` and `sim.sample_period` when it is above [`accuracy::TOLERANCE`].
fn integration_check(s: &Scenario) -> CliResult {
    let mut worst: Option<(accuracy::IntegrationError, String)> = None;
    for (case, scenario) in s.expand_cases().map_err(input)? {
        for entry in &scenario.controllers {
            let Some(e) = accuracy::integration_error(&scenario, entry).map_err(input)? else {
                continue;
            };
            if worst.as_ref().is_none_or(|(w, _)| e.angle > w.angle) {
                let label = match &case {
                    Some(c) => format!("{c}/{}", entry.name),
                    None => entry.name.clone(),
                };
                worst = Some((e, label));
            }
        }
    }
    let Some((e, label)) = worst else {
        println!("  integration error: not estimated (dopri5 controls it with sim.rtol, sim.atol)");
        return Ok(());
    };
    println!(
        "  integration error (step doubling over the first {} s, RK4 step {} s): {:.1e} rad          ({label}, t = {} s)",
        e.window, e.step, e.angle, e.t
    );
    if e.angle > accuracy::TOLERANCE {
        eprintln!(
            "warning: the integration error of the angles is estimated at {:.1e} rad, above              {:.0e} rad: raise sim.substeps (now {}) or lower sim.sample_period (now {} s)              before trusting the run",
            e.angle,
            accuracy::TOLERANCE,
            s.sim.substeps,
            s.sim.sample_period
        );
    }
    Ok(())
}

/// `helictl scenarios`.
pub fn cmd_scenarios() -> CliResult {
    for (name, text) in PRESETS {
        let s = Scenario::from_toml(text, name, &[]).map_err(input)?;
        println!("{name:<20} {}", s.description);
    }
    Ok(())
}
