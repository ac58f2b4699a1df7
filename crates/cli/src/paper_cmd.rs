//! `helictl paper`: reruns the paper's scenarios and reproduces its Figs. 3–10, plus the same
//! experiment figures with the relaxed constraint, the Quanser comparison and the quantizer
//! comparison, with every run's metrics, the table "paper's claim — measured" and one
//! self-contained `report.html`.
//!
//! Output layout under `--out`:
//! `fig*.png` / `fig*.svg` (and `quanser`, `quantizer`), `runs/<scenario>/[<case>/]<controller>/`
//! (trace.csv, summary.json, scenario.toml), `metrics.json`, `metrics.csv`, `claims.json`,
//! `claims.md`, `report.html`, and the feasibility map of claim 6a: `feasibility.json` (every
//! cell with the `helictl run` command that repeats it) and `feasibility.png` / `.svg`.

#[path = "readings/mod.rs"]
mod readings;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, anyhow};
use helictl_report::plot::{FigureSpec, Layout, Series, render_both};
use helictl_report::{self as report, feasibility_plot};
use helictl_scenario::Scenario;
use helictl_sim::run::{self, RunResult};
use rayon::prelude::*;

use crate::commands::{Job, TraceOut, jobs, write_run};
use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic, write_atomic_with, write_json};
use helictl_study::sweep::fmt_real;
use report::{Cell, FeasibilityMap, MetricsRow, ReportFigure, ReportSection, ScenarioFacts, Start};

/// Arguments of `helictl paper`.
#[derive(clap::Args)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Replace the files of a run, flight or sweep found in the output folder (without it
    /// such a folder is refused; an earlier report there is replaced).
    #[arg(long)]
    pub force: bool,
    /// Override a value in every scenario, e.g. --set sim.duration=4 for a quick run; each
    /// override must be valid for all of them.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also rerun the claims table under N readings of what the paper leaves unstated (drawn
    /// from the readings file): claims-readings.json, its figure and a report section.
    #[arg(long, value_name = "N")]
    pub readings: Option<u64>,
    /// The readings file (default: the shipped sweeps/paper-readings.toml).
    #[arg(long, value_name = "FILE", requires = "readings")]
    pub readings_file: Option<PathBuf>,
    /// Worker threads of the readings and the runs (default: every core).
    #[arg(long, requires = "readings")]
    pub jobs: Option<usize>,
    /// Run only the readings r with r mod N = I, into claims-readings-shard-I-of-N.json
    /// (default: from the scheduler's environment, as `helictl sweep`).
    #[arg(long, value_name = "I", requires = "readings")]
    pub shard_index: Option<u64>,
    /// The number of shards N.
    #[arg(long, value_name = "N", requires = "readings")]
    pub shard_count: Option<u64>,
    /// Take the readings from these shards' partial files (or folders holding them) instead
    /// of running them.
    #[arg(long, value_name = "FILE_OR_DIR", num_args = 1.., requires = "readings")]
    pub merge: Vec<PathBuf>,
}

impl PaperArgs {
    /// The arguments of `helictl paper --out OUT [--set S]… [--force]`, without the readings:
    /// what the Python package's `helictl.paper` runs.
    pub fn report(out: PathBuf, sets: Vec<String>, force: bool) -> PaperArgs {
        PaperArgs {
            out,
            force,
            sets,
            readings: None,
            readings_file: None,
            jobs: None,
            shard_index: None,
            shard_count: None,
            merge: Vec::new(),
        }
    }
}

/// File stem of the feasibility map's figure.
const MAP_STEM: &str = "feasibility";

/// One scenario as the report uses it.
struct Study {
    /// Name in the report and folder under `runs/`.
    name: &'static str,
    /// The preset it is made from.
    preset: &'static str,
    /// Overrides on top of the user's `--set`.
    sets: &'static [&'static str],
    /// Only this controller (default: all of the preset's).
    controller: Option<&'static str>,
    /// Description replacing the preset's.
    description: Option<&'static str>,
}

const STUDIES: [Study; 6] = [
    Study {
        name: "paper-sim",
        preset: "paper-sim",
        sets: &[],
        controller: None,
        description: None,
    },
    Study {
        name: "paper-sim-logarithmic",
        preset: "paper-sim",
        sets: &["quantizer.kind=logarithmic"],
        controller: Some("proposed"),
        description: Some(
            "paper-sim, proposed control, with a logarithmic quantizer (same u_min and ε) in \
             place of the hysteresis quantizer of Eq. 8: how much the hysteresis saves in \
             switching (claim 4)",
        ),
    },
    Study {
        name: "paper-ic",
        preset: "paper-ic",
        sets: &[],
        controller: None,
        description: None,
    },
    Study {
        name: "paper-exp",
        preset: "paper-exp",
        sets: &[],
        controller: None,
        description: None,
    },
    Study {
        name: "paper-exp-relaxed",
        preset: "paper-exp-relaxed",
        sets: &[],
        controller: None,
        description: None,
    },
    Study {
        name: "quanser",
        preset: "quanser",
        sets: &[],
        controller: None,
        description: None,
    },
];

/// The scenario and controller of the feasibility map (claim 6a).
const MAP_SCENARIO: &str = "paper-exp";
/// The controller the map reruns.
const MAP_CONTROLLER: &str = "proposed";
/// The map's encoder resolutions, as multiples of the scenario's own.
const MAP_COUNTS: [u32; 3] = [1, 4, 16];
/// The map's rate-filter cut-offs, as multiples of the scenario's own.
const MAP_CUTOFFS: [f64; 4] = [0.5, 1.0, 2.5, 5.0];

/// One run of the feasibility map, before it is run.
struct MapJob {
    start: Start,
    counts: Option<[u32; 2]>,
    cutoff: Option<f64>,
    /// Overrides after the user's.
    sets: Vec<String>,
    scenario: Scenario,
}

/// `[a, b]` as a TOML value that reads back to the same numbers.
fn pair(v: [f64; 2]) -> String {
    format!("[{}, {}]", fmt_real(v[0]), fmt_real(v[1]))
}

/// The scenario of one map run: the map's scenario with the user's and the cell's overrides,
/// its controller only.
fn map_scenario(user_sets: &[String], sets: &[String]) -> CliResult<Scenario> {
    let all: Vec<String> = user_sets.iter().chain(sets).cloned().collect();
    let context = || {
        format!(
            "feasibility map run of {MAP_SCENARIO} with {}",
            sets.join(" ")
        )
    };
    let mut s = Scenario::load(MAP_SCENARIO, &all)
        .with_context(context)
        .map_err(input)?;
    s.select_controller(MAP_CONTROLLER)
        .with_context(context)
        .map_err(input)?;
    s.validate().with_context(context).map_err(input)?;
    Ok(s)
}

/// The map's runs: every start × cut-off × resolution of the grid, then the ideal sensor
/// per start; with the scenario's own resolution and cut-off.
fn map_jobs(user_sets: &[String]) -> CliResult<(Vec<MapJob>, [u32; 2], f64)> {
    let base = map_scenario(user_sets, &[])?;
    let (paper_counts, paper_cutoff) = (base.sensor.counts_per_rev, base.sensor.rate_cutoff_hz);
    let r0 = base.reference.sample(0.0);
    let mut out = Vec::new();
    for start in Start::ALL {
        let initial = match start {
            Start::Rest => vec![
                "initial.q1=[0.0, 0.0]".to_string(),
                "initial.q2=[0.0, 0.0]".to_string(),
            ],
            Start::Reference => vec![
                format!("initial.q1={}", pair([r0.qd[0], r0.qd[1]])),
                format!("initial.q2={}", pair([r0.qd_dot[0], r0.qd_dot[1]])),
            ],
        };
        let mut settings: Vec<(Option<[u32; 2]>, Option<f64>)> = Vec::new();
        for f in MAP_CUTOFFS {
            for k in MAP_COUNTS {
                let counts = [paper_counts[0] * k, paper_counts[1] * k];
                settings.push((Some(counts), Some(paper_cutoff * f)));
            }
        }
        settings.push((None, None));
        for (counts, cutoff) in settings {
            let mut sets = initial.clone();
            match (counts, cutoff) {
                (Some(c), Some(f)) => {
                    sets.push("sensor.kind=encoder".into());
                    sets.push(format!("sensor.counts_per_rev=[{}, {}]", c[0], c[1]));
                    sets.push(format!("sensor.rate_cutoff_hz={}", fmt_real(f)));
                }
                _ => sets.push("sensor.kind=ideal".into()),
            }
            let scenario = map_scenario(user_sets, &sets)?;
            out.push(MapJob {
                start,
                counts,
                cutoff,
                sets,
                scenario,
            });
        }
    }
    Ok((out, paper_counts, paper_cutoff))
}

/// The command that repeats a map run alone.
fn map_command(user_sets: &[String], sets: &[String]) -> String {
    let mut c = format!("helictl run {MAP_SCENARIO} --controller {MAP_CONTROLLER}");
    for s in user_sets.iter().chain(sets) {
        if s.contains(' ') {
            c.push_str(&format!(" --set '{s}'"));
        } else {
            c.push_str(&format!(" --set {s}"));
        }
    }
    c
}

/// Runs the map (in parallel) and collects its cells.
fn run_map(user_sets: &[String], stop: &AtomicBool) -> CliResult<FeasibilityMap> {
    let (jobs, paper_counts, paper_cutoff) = map_jobs(user_sets)?;
    let cells: Vec<Cell> = jobs
        .par_iter()
        .map(|j| {
            let what = format!("feasibility map run {}", j.sets.join(" "));
            let r = run_for_report(&j.scenario, &j.scenario.controllers[0], stop, &what)?;
            Ok(Cell::new(
                j.start,
                j.counts,
                j.cutoff,
                j.sets.clone(),
                map_command(user_sets, &j.sets),
                &r.summary,
            ))
        })
        .collect::<CliResult<_>>()?;
    let constraint = jobs
        .first()
        .map(|j| report::constraint_text(&j.scenario.constraint))
        .unwrap_or_default();
    let (ideal, cells): (Vec<Cell>, Vec<Cell>) =
        cells.into_iter().partition(|c| c.counts_per_rev.is_none());
    Ok(FeasibilityMap {
        scenario: MAP_SCENARIO.to_string(),
        controller: MAP_CONTROLLER.to_string(),
        constraint,
        counts: MAP_COUNTS
            .iter()
            .map(|k| [paper_counts[0] * k, paper_counts[1] * k])
            .collect(),
        cutoffs: MAP_CUTOFFS.iter().map(|f| paper_cutoff * f).collect(),
        paper_counts,
        paper_cutoff,
        cells,
        ideal,
    })
}

/// A study's scenario and its runs.
struct Loaded {
    study: &'static Study,
    scenario: Scenario,
    jobs: Vec<Job>,
}

/// The run folder key `scenario/[case/]controller` of a job.
fn run_key(study: &str, job: &Job) -> String {
    let c = &job.scenario.controllers[job.controller].name;
    match &job.case {
        Some(k) => format!("{study}/{k}/{c}"),
        None => format!("{study}/{c}"),
    }
}

fn load(study: &'static Study, user_sets: &[String]) -> CliResult<Loaded> {
    let mut sets = user_sets.to_vec();
    sets.extend(study.sets.iter().map(|s| s.to_string()));
    let context = || format!("scenario {} (for `helictl paper`)", study.name);
    let mut s = Scenario::load(study.preset, &sets)
        .with_context(context)
        .map_err(input)?;
    if let Some(c) = study.controller {
        s.select_controller(c)
            .with_context(context)
            .map_err(input)?;
    }
    s.name = study.name.to_string();
    if let Some(d) = study.description {
        s.description = d.to_string();
    }
    s.validate().with_context(context).map_err(input)?;
    let jobs = jobs(&s, false)?;
    Ok(Loaded {
        study,
        scenario: s,
        jobs,
    })
}

/// The legend name of a controller.
fn display_name(controller: &str) -> String {
    match controller {
        "pd" => "PD".into(),
        "pd-gravity" => "PD + gravity".into(),
        "proposed-unconstrained" => "proposed, no constraint".into(),
        other => other.into(),
    }
}

/// A figure to draw: which runs, in which layout.
struct FigurePlan {
    stem: String,
    study: &'static str,
    title: String,
    caption: String,
    layout: Layout,
    /// (run key, legend label)
    runs: Vec<(String, String)>,
}

/// The runs of `study` with one of `controllers` (all if empty), labelled by controller, or
/// by case when the study has cases.
fn pick(loaded: &[Loaded], study: &str, controllers: &[&str]) -> Vec<(String, String)> {
    let Some(l) = loaded.iter().find(|l| l.study.name == study) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let wanted: Vec<&str> = if controllers.is_empty() {
        l.scenario
            .controllers
            .iter()
            .map(|c| c.name.as_str())
            .collect()
    } else {
        controllers.to_vec()
    };
    for name in wanted {
        for job in &l.jobs {
            let c = &job.scenario.controllers[job.controller].name;
            if c != name {
                continue;
            }
            let label = match &job.case {
                Some(k) if controllers.len() == 1 => k.clone(),
                Some(k) => format!("{k} {}", display_name(c)),
                None => display_name(c),
            };
            out.push((run_key(study, job), label));
        }
    }
    out
}

impl FigurePlan {
    /// A plan of `runs` (run key, legend label) drawn as `stem` in the section of `study`.
    fn new(
        stem: &str,
        study: &'static str,
        layout: Layout,
        title: String,
        caption: String,
        runs: Vec<(String, String)>,
    ) -> FigurePlan {
        FigurePlan {
            stem: stem.to_string(),
            study,
            title,
            caption,
            layout,
            runs,
        }
    }
}

/// The constraint of `study` as text (empty when the study is not loaded).
fn constraint(loaded: &[Loaded], study: &str) -> String {
    loaded
        .iter()
        .find(|l| l.study.name == study)
        .map(|l| report::constraint_text(&l.scenario.constraint))
        .unwrap_or_default()
}

/// `runs` with every legend label replaced by `label`.
fn relabel(v: Vec<(String, String)>, label: &str) -> Vec<(String, String)> {
    v.into_iter()
        .map(|(k, _)| (k, label.to_string()))
        .collect::<Vec<_>>()
}

/// The simulation figures of Sec. IV: Figs. 3–5 and the quantizer comparison (claim 4).
fn simulation_plans(loaded: &[Loaded]) -> Vec<FigurePlan> {
    vec![
        FigurePlan::new(
            "fig3",
            "paper-sim",
            Layout::Sim6,
            "Fig. 3 — proposed and PD controls (paper-sim)".into(),
            "Fig. 3. Simulation results of the proposed and PD controls: (a) θ, (b) ψ, \
             (c) z11, (d) z12 with ±c, (e) control inputs u1, u2, (f) quantized inputs \
             Q(u1), Q(u2)."
                .into(),
            pick(loaded, "paper-sim", &["proposed", "pd"]),
        ),
        FigurePlan::new(
            "fig4",
            "paper-sim",
            Layout::Sim6,
            "Fig. 4 — proposed and finite-time controls (paper-sim)".into(),
            "Fig. 4. Simulation results of the proposed and finite-time controls, panels as \
             in Fig. 3."
                .into(),
            pick(loaded, "paper-sim", &["proposed", "finite-time"]),
        ),
        FigurePlan::new(
            "quantizer",
            "paper-sim-logarithmic",
            Layout::Sim6,
            "Proposed control: hysteresis vs logarithmic quantizer (paper-sim)".into(),
            "The proposed control on paper-sim with the hysteresis quantizer (Eq. 8) and with \
             a logarithmic quantizer of the same levels (claim 4)."
                .into(),
            [
                relabel(pick(loaded, "paper-sim", &["proposed"]), "hysteresis"),
                relabel(
                    pick(loaded, "paper-sim-logarithmic", &["proposed"]),
                    "logarithmic",
                ),
            ]
            .concat(),
        ),
        FigurePlan::new(
            "fig5",
            "paper-ic",
            Layout::Sim6,
            format!(
                "Fig. 5 — initial conditions (paper-ic, funnel {})",
                constraint(loaded, "paper-ic")
            ),
            format!(
                "Fig. 5. Simulation results of different initial conditions, panels as in \
                 Fig. 3; the dashed ±c(t) is the funnel {}.",
                constraint(loaded, "paper-ic")
            ),
            pick(loaded, "paper-ic", &["proposed"]),
        ),
    ]
}

/// The experiment figures of Sec. V, Figs. 7–10, of `study` (file stems ending in `suffix`).
fn experiment_plans(loaded: &[Loaded], study: &'static str, suffix: &str) -> Vec<FigurePlan> {
    let c = constraint(loaded, study);
    // (figure number, layout, title, caption, the controllers it draws)
    let figures: [(u32, Layout, String, String, &[&str]); 4] = [
        (
            7,
            Layout::Exp4,
            format!("Fig. 7 — proposed control ({study}, {c})"),
            format!(
                "Fig. 7 ({study}). Results of the proposed control: (a) θ, (b) ψ, (c) z11 and \
                 z12 with ±c ({c}), (d) input voltages V_f and V_d."
            ),
            &["proposed"],
        ),
        (
            8,
            Layout::Exp4,
            format!("Fig. 8 — proposed control without output constraint ({study}, bound {c})"),
            format!(
                "Fig. 8 ({study}). Results of the proposed control without output constraint; \
                 the bound ±c ({c}) is drawn but not enforced, so any violation shows."
            ),
            &["proposed-unconstrained"],
        ),
        (
            9,
            Layout::Exp4,
            format!("Fig. 9 — finite-time control ({study}, {c})"),
            format!("Fig. 9 ({study}). Results of the finite-time control, panels as in Fig. 7."),
            &["finite-time"],
        ),
        (
            10,
            Layout::Compare2,
            format!("Fig. 10 — proposed vs finite-time control ({study}, {c})"),
            format!(
                "Fig. 10 ({study}). Comparison of the proposed and finite-time controls: (a) \
                 errors z11 and z12 with ±c, (b) input voltages V_f and V_d."
            ),
            &["proposed", "finite-time"],
        ),
    ];
    figures
        .into_iter()
        .map(|(n, layout, title, caption, controllers)| {
            FigurePlan::new(
                &format!("fig{n}{suffix}"),
                study,
                layout,
                title,
                caption,
                pick(loaded, study, controllers),
            )
        })
        .collect()
}

/// The figures of the report, in its order; a figure none of whose runs were made is left
/// out.
fn figure_plans(loaded: &[Loaded]) -> Vec<FigurePlan> {
    let mut plans = simulation_plans(loaded);
    for (study, suffix) in [("paper-exp", ""), ("paper-exp-relaxed", "-relaxed")] {
        plans.extend(experiment_plans(loaded, study, suffix));
    }
    plans.push(FigurePlan::new(
        "quanser",
        "quanser",
        Layout::Sim6,
        "Quanser parameters — every controller (quanser)".into(),
        "The paper-sim comparison on the Quanser 2-DOF Helicopter parameters: every \
         controller of the quanser scenario, panels as in Fig. 3."
            .into(),
        pick(loaded, "quanser", &[]),
    ));
    plans.retain(|p| !p.runs.is_empty());
    plans
}

/// One run of `helictl paper`: its study, its job and its run key.
type Task<'a> = (&'a Loaded, &'a Job, String);

/// Runs `helictl paper` (with `--readings`, also the claims over the readings).
pub fn paper(a: &PaperArgs, quiet: bool) -> CliResult {
    match a.readings {
        None => paper_until(a, quiet, &AtomicBool::new(false)),
        Some(n) => readings::command(a, n, quiet),
    }
}

/// `helictl paper` without the readings, abandoned once `stop` is set (every run looks at it
/// after each sample): nothing is written then but the folder, and the error is
/// [`CliError::Stopped`](crate::errors::CliError::Stopped). For a caller that can be
/// interrupted, as the Python package is.
pub fn paper_until(a: &PaperArgs, quiet: bool, stop: &AtomicBool) -> CliResult {
    main_paper(a, quiet, None, stop)
}

/// Runs controller `entry` of `scenario` for the report, abandoned when `stop` is set.
fn run_for_report(
    scenario: &Scenario,
    entry: &helictl_scenario::ControllerEntry,
    stop: &AtomicBool,
    what: &dyn std::fmt::Display,
) -> CliResult<RunResult> {
    let ran = run::run_until(scenario, entry, None, stop)
        .with_context(|| what.to_string())
        .map_err(input)?;
    ran.ok_or_else(|| {
        crate::errors::CliError::Stopped(anyhow!("helictl paper was interrupted at {what}"))
    })
}

/// The runs, figures, tables and report of `helictl paper`, with the readings section when
/// it is given.
fn main_paper(
    a: &PaperArgs,
    quiet: bool,
    readings: Option<&report::ReadingsSection>,
    stop: &AtomicBool,
) -> CliResult {
    let start = Instant::now();
    let loaded: Vec<Loaded> = STUDIES
        .iter()
        .map(|s| load(s, &a.sets))
        .collect::<CliResult<_>>()?;
    let tasks: Vec<Task> = loaded
        .iter()
        .flat_map(|l| l.jobs.iter().map(move |j| (l, j, run_key(l.study.name, j))))
        .collect();

    let _lock = crate::outdir::OutDir::claim(&a.out)?;
    refuse_other_outputs(&a.out, a.force)?;
    let (results, map) = run_all(&tasks, &a.sets, stop)?;
    let by_key: BTreeMap<&str, &RunResult> = tasks
        .iter()
        .map(|(_, _, k)| k.as_str())
        .zip(&results)
        .collect();

    let out = &a.out;
    let runs_dir = out.join("runs");
    ensure_dir(&runs_dir).map_err(failed)?;
    let rows: Vec<MetricsRow> = tasks
        .iter()
        .zip(&results)
        .map(|((l, job, key), r)| {
            MetricsRow::new(key.clone(), l.study.name, job.case.as_deref(), &r.summary)
        })
        .collect();

    let plans = figure_plans(&loaded);
    let (pngs, map_png) = write_and_draw(&tasks, &results, &plans, &by_key, &map, out)?;
    let map_figure = map_figure(&map, map_png);

    let claims = report::claims(&rows, &scenario_facts(&loaded), Some(&map));
    write_tables(out, &rows, &claims, &map)?;

    let sections = sections(&loaded, &plans, pngs);
    let mut command = format!("helictl paper --out {}", out.display());
    for s in &a.sets {
        command.push_str(&format!(" --set {s}"));
    }
    if let Some(n) = a.readings {
        command.push_str(&format!(" --readings {n}"));
    }
    let settle_band = loaded
        .first()
        .map(|l| l.scenario.metrics.settle_band)
        .unwrap_or_default();
    let html = report::html(&report::Report {
        command,
        rows: &rows,
        claims: &claims,
        sections: &sections,
        settle_band,
        feasibility: Some(&map_figure),
        readings,
    });
    write_atomic(&out.join("report.html"), html.as_bytes()).map_err(failed)?;

    if !quiet {
        print!("{}", report::claims_text(&claims));
        println!(
            "wrote {} ({} runs and {} feasibility-map runs, {} figures) in {:.1} s; open {}",
            out.display(),
            rows.len(),
            map.cells.len() + map.ideal.len(),
            plans.len() + 1,
            start.elapsed().as_secs_f64(),
            out.join("report.html").display()
        );
    }
    all_complete(&rows)
}

/// Runs every task and, alongside, the feasibility map (claim 6a); the results in the
/// tasks' order.
fn run_all(
    tasks: &[Task],
    user_sets: &[String],
    stop: &AtomicBool,
) -> CliResult<(Vec<RunResult>, FeasibilityMap)> {
    let (results, map) = rayon::join(
        || {
            tasks
                .par_iter()
                .map(|(_, job, key)| {
                    let entry = &job.scenario.controllers[job.controller];
                    run_for_report(&job.scenario, entry, stop, &format!("run {key}"))
                })
                .collect::<CliResult<Vec<RunResult>>>()
        },
        || run_map(user_sets, stop),
    );
    Ok((results?, map?))
}

/// Writes every run under `out/runs/` (mostly trace.csv) and draws the figures of `plans`
/// and the feasibility map, which are independent; returns the figures' PNG bytes and the
/// map's.
fn write_and_draw(
    tasks: &[Task],
    results: &[RunResult],
    plans: &[FigurePlan],
    by_key: &BTreeMap<&str, &RunResult>,
    map: &FeasibilityMap,
    out: &Path,
) -> CliResult<(Vec<Vec<u8>>, Vec<u8>)> {
    let runs_dir = out.join("runs");
    let (written, (pngs, map_png)) = rayon::join(
        || {
            tasks
                .par_iter()
                .zip(results.par_iter())
                .map(|((_, job, key), r)| {
                    write_run(
                        &runs_dir.join(key),
                        job,
                        r,
                        TraceOut::Format(crate::output::TraceFormat::Csv),
                    )
                })
                .collect::<CliResult<Vec<()>>>()
        },
        || {
            rayon::join(
                || {
                    plans
                        .par_iter()
                        .map(|p| draw(p, by_key, out).map_err(failed))
                        .collect::<CliResult<Vec<Vec<u8>>>>()
                },
                || feasibility_plot::render(map, &out.join(MAP_STEM)).map_err(failed),
            )
        },
    );
    written?;
    let pngs = pngs?;
    Ok((pngs, map_png?))
}

/// The feasibility map's figure in the report, with its caption.
fn map_figure(map: &FeasibilityMap, png: Vec<u8>) -> ReportFigure {
    ReportFigure {
        stem: MAP_STEM.to_string(),
        caption: format!(
            "Feasibility map (claim 6a): samples of the {MAP_CONTROLLER} control on \
             {MAP_SCENARIO} with ‖z1‖ ≥ c ({}) for encoder resolutions {} and rate-filter \
             cut-offs {} Hz, from rest and started on the reference; the paper's setting is \
             outlined, the ideal sensor below each panel.",
            map.constraint,
            map.counts
                .iter()
                .map(|c| format!("{}/{}", c[0], c[1]))
                .collect::<Vec<_>>()
                .join(", "),
            map.cutoffs
                .iter()
                .map(|f| f.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        png,
    }
}

/// What the claims need of each scenario: its constraint as text and its settling band.
fn scenario_facts(loaded: &[Loaded]) -> BTreeMap<String, ScenarioFacts> {
    loaded
        .iter()
        .map(|l| {
            (
                l.study.name.to_string(),
                ScenarioFacts {
                    constraint: report::constraint_text(&l.scenario.constraint),
                    settle_band: l.scenario.metrics.settle_band,
                },
            )
        })
        .collect()
}

/// Writes `metrics.json`, `metrics.csv`, `claims.json`, `feasibility.json` and `claims.md`.
fn write_tables(
    out: &Path,
    rows: &[MetricsRow],
    claims: &[report::Claim],
    map: &FeasibilityMap,
) -> CliResult {
    write_json(&out.join("metrics.json"), &rows).map_err(failed)?;
    write_atomic_with(&out.join("metrics.csv"), |w| {
        let mut csv = csv::Writer::from_writer(w);
        for r in rows {
            csv.serialize(r)?;
        }
        csv.flush()?;
        Ok(())
    })
    .map_err(failed)?;
    write_json(&out.join("claims.json"), &claims).map_err(failed)?;
    write_json(&out.join("feasibility.json"), map).map_err(failed)?;
    let markdown = report::claims_markdown(claims);
    write_atomic(&out.join("claims.md"), markdown.as_bytes()).map_err(failed)?;
    Ok(())
}

/// The report's section of each study, with the figures of `plans` (drawn as `pngs`) in
/// the section of their study.
fn sections(loaded: &[Loaded], plans: &[FigurePlan], pngs: Vec<Vec<u8>>) -> Vec<ReportSection> {
    let mut sections: Vec<ReportSection> = loaded
        .iter()
        .map(|l| ReportSection {
            name: l.study.name.to_string(),
            description: l.scenario.description.clone(),
            constraint: report::constraint_text(&l.scenario.constraint),
            toml: l.scenario.to_resolved_toml(),
            figures: Vec::new(),
        })
        .collect();
    for (p, png) in plans.iter().zip(pngs) {
        if let Some(s) = sections.iter_mut().find(|s| s.name == p.study) {
            s.figures.push(ReportFigure {
                stem: p.stem.clone(),
                caption: p.caption.clone(),
                png,
            });
        }
    }
    sections
}

/// Ok when every run completed, else the error naming the incomplete runs (their outputs
/// are written, the claims on them marked as not holding).
fn all_complete(rows: &[MetricsRow]) -> CliResult {
    let bad: Vec<String> = rows
        .iter()
        .filter(|r| !r.complete)
        .map(|r| format!("{}: {}", r.run, r.termination))
        .collect();
    if bad.is_empty() {
        Ok(())
    } else {
        Err(failed(anyhow!(
            "some runs were incomplete (outputs written, claims on them marked as not \
             holding): {}",
            bad.join("; ")
        )))
    }
}

/// Draws one figure as PNG and SVG into `out` and returns the PNG bytes for the report.
fn draw(
    plan: &FigurePlan,
    by_key: &BTreeMap<&str, &RunResult>,
    out: &Path,
) -> anyhow::Result<Vec<u8>> {
    let series: Vec<Series> = plan
        .runs
        .iter()
        .map(|(key, label)| {
            let r = by_key
                .get(key.as_str())
                .ok_or_else(|| anyhow!("figure {}: run {key} was not made", plan.stem))?;
            Ok(Series {
                label,
                trace: &r.trace,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let spec = FigureSpec {
        title: &plan.title,
        layout: plan.layout,
        series: &series,
    };
    Ok(render_both(&spec, &out.join(&plan.stem))?.png_bytes)
}

/// Refuses (before anything runs) a report folder holding a run's, flight's, comparison's or
/// sweep's files at its top, unless `force`: the report's own files are replaced.
fn refuse_other_outputs(out: &Path, force: bool) -> CliResult {
    use crate::outdir::{OTHER_COMMAND_FILES, RUN_FILES, present};
    let own = ["claims.json", "report.html"];
    let names: Vec<&str> = RUN_FILES
        .into_iter()
        .chain(OTHER_COMMAND_FILES.into_iter().filter(|n| !own.contains(n)))
        .collect();
    let whose = "a run's, flight's or another command's output";
    crate::outdir::refuse_foreign(out, &present(out, &names, whose), force)
}
