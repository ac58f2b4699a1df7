//! `helictl tune SCENARIO --controller NAME --param KEY=LO..HI …`: CMA-ES over a
//! controller's gains on full simulations (the math is `helictl_study::tune`), written as
//! `best.toml`, `tune.csv`, `tune.json` and two figures (and, with `--from-identify`,
//! `plants.csv`: the drawn plants), with a table of the starting vs the tuned gains on
//! held-out draws.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use helictl_core::Real;
use helictl_study::sweep::{Sweep, fmt_real};
use helictl_study::tune::{
    self, Draws, IdentifiedDraws, Objective, ParamRange, Robust, TuneConfig, TuneResult,
};
use indicatif::ProgressBar;

use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic, write_atomic_with, write_json};

/// Arguments of `helictl tune`.
// The doc comments of the arguments are clap's `--help` text, written for a terminal
// (`[[case]]`, `<scenario>`), not rustdoc Markdown.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(clap::Args)]
pub struct TuneArgs {
    /// Scenario file or preset; or a sweep file, whose scenario, `set`, seed and [[random]]
    /// axes are used (the Monte Carlo plants of --draws).
    pub scenario: String,
    /// The controller to tune (its name in the scenario).
    #[arg(long)]
    pub controller: String,
    /// A gain and its range: --param kp[0]=1..200 (FIELD, FIELD[i], or
    /// controller.NAME.FIELD[i]; a range spanning a decade is searched on a log scale).
    #[arg(long = "param", value_name = "KEY=LO..HI", required = true)]
    pub params: Vec<String>,
    /// The objective, metric=weight,… over the sweep.csv metric columns (default
    /// theta.rms=1,psi.rms=1,theta.control_energy=1e-5,psi.control_energy=1e-5).
    #[arg(long)]
    pub objective: Option<String>,
    /// CMA-ES seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// CMA-ES generations.
    #[arg(long, default_value_t = 20)]
    pub generations: usize,
    /// CMA-ES population (default 4 + ⌊3 ln n⌋).
    #[arg(long)]
    pub population: Option<usize>,
    /// Monte Carlo plants every candidate is evaluated on (needs [[random]] axes or
    /// --from-identify).
    #[arg(long, default_value_t = 1)]
    pub draws: u64,
    /// Held-out plants the winner and the starting gains are scored on (default: as many
    /// as --draws, at least 4 with random plants).
    #[arg(long)]
    pub holdout: Option<u64>,
    /// Optimize the mean or the worst case over the draws.
    #[arg(long, value_parser = ["mean", "worst"], default_value = "mean")]
    pub robust: String,
    /// Draw the plants from an identification's covariance (DIR/identify.json).
    #[arg(long, value_name = "DIR")]
    pub from_identify: Option<PathBuf>,
    /// Override a scenario value: --set key.path=value.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory (default: out/tune).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Whether `spec` is a sweep file (a TOML file with a top-level `scenario` key).
fn is_sweep_file(spec: &str) -> bool {
    let p = Path::new(spec);
    p.is_file()
        && std::fs::read_to_string(p)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .is_some_and(|t| t.contains_key("scenario"))
}

/// The base sweep: the sweep file with `controllers = [NAME]` and the --set values appended
/// to its `set`, or a scenario wrapped as one.
fn base(a: &TuneArgs) -> CliResult<Sweep> {
    if is_sweep_file(&a.scenario) {
        let path = Path::new(&a.scenario);
        let text = std::fs::read_to_string(path).map_err(input)?;
        let mut t: toml::Table = text.parse().map_err(input)?;
        let mut set: Vec<toml::Value> = t
            .get("set")
            .and_then(|v| v.as_array())
            .cloned()
            .unwrap_or_default();
        set.extend(a.sets.iter().map(|s| toml::Value::String(s.clone())));
        t.insert("set".into(), toml::Value::Array(set));
        t.insert(
            "controllers".into(),
            toml::Value::Array(vec![toml::Value::String(a.controller.clone())]),
        );
        t.remove("grid");
        // the sweep format wants a draw count with [[random]] axes; tune takes its own
        if t.contains_key("random") && !t.contains_key("monte_carlo") {
            let mut mc = toml::Table::new();
            mc.insert("draws".into(), toml::Value::Integer(1));
            t.insert("monte_carlo".into(), toml::Value::Table(mc));
        }
        let text = toml::to_string(&t).map_err(input)?;
        let dir = path.parent().unwrap_or(Path::new(""));
        Sweep::from_toml(&text, &a.scenario, dir).map_err(input)
    } else {
        tune::base_sweep(&a.scenario, &a.sets, &a.controller, a.seed).map_err(input)
    }
}

/// `helictl tune`.
pub fn tune(a: &TuneArgs, quiet: bool) -> CliResult {
    let sweep = base(a)?;
    let params = a
        .params
        .iter()
        .map(|p| ParamRange::parse(&a.controller, p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(input)?;
    let objective = match &a.objective {
        Some(o) => Objective::parse(o).map_err(input)?,
        None => Objective::default(),
    };
    let source = match &a.from_identify {
        Some(d) => Draws::Identified(IdentifiedDraws::load(d).map_err(input)?),
        None if !sweep.random.is_empty() => Draws::Random,
        None => Draws::Nominal,
    };
    if source == Draws::Nominal && a.draws > 1 {
        return Err(input(anyhow!(
            "--draws {}: the plants are drawn from a sweep file's [[random]] axes (give a sweep file as SCENARIO) or --from-identify DIR; without either there is one plant",
            a.draws
        )));
    }
    let holdout = a.holdout.unwrap_or(if source == Draws::Nominal {
        1
    } else {
        a.draws.max(4)
    });
    let cfg = TuneConfig {
        sweep,
        controller: a.controller.clone(),
        params,
        objective,
        seed: a.seed,
        generations: a.generations,
        population: a.population,
        draws: a.draws,
        holdout,
        robust: if a.robust == "worst" {
            Robust::Worst
        } else {
            Robust::Mean
        },
        source,
    };
    let pool = crate::pool::worker_pool(a.jobs)?;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(cfg.total_runs());
        b.set_style(crate::progress::style());
        b.set_message(format!("tune {}", a.controller));
        b
    };
    let tick = || bar.inc(1);
    let result = pool
        .install(|| tune::tune(&cfg, Some(&tick)))
        .map_err(input)?;
    bar.finish_and_clear();
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out/tune"));
    ensure_dir(&out).map_err(failed)?;
    write_atomic(
        &out.join("best.toml"),
        result
            .overlay_toml(&cfg.sweep.scenario, &a.controller)
            .as_bytes(),
    )
    .map_err(failed)?;
    write_csv(&out.join("tune.csv"), &result).map_err(failed)?;
    if let Draws::Identified(d) = &cfg.source {
        write_plants(&out.join("plants.csv"), d, &cfg).map_err(failed)?;
    }
    write_json(&out.join("tune.json"), &result).map_err(failed)?;
    helictl_report::tune_plot::render(&result, &out).map_err(failed)?;
    print_table(&result, &cfg, &out, quiet);
    Ok(())
}

fn write_csv(path: &Path, r: &TuneResult) -> anyhow::Result<()> {
    write_atomic_with(path, |w| {
        let mut c = csv::Writer::from_writer(w);
        let mut head = vec!["generation".to_string(), "index".to_string()];
        head.extend(r.params.iter().map(|p| p.label.clone()));
        head.extend(
            [
                "score",
                "feasible",
                "violations",
                "mean",
                "worst",
                "theta.rms",
                "psi.rms",
                "energy",
            ]
            .map(String::from),
        );
        c.write_record(&head)?;
        for e in &r.evaluations {
            let mut row = vec![e.generation.to_string(), e.index.to_string()];
            row.extend(e.values.iter().map(|v| fmt_real(*v)));
            row.extend([
                fmt_real(e.score),
                e.feasible.to_string(),
                e.violations.to_string(),
                fmt_real(e.mean),
                fmt_real(e.worst),
                fmt_real(e.theta_rms),
                fmt_real(e.psi_rms),
                fmt_real(e.energy),
            ]);
            c.write_record(&row)?;
        }
        c.flush()?;
        Ok(())
    })
}

/// `plants.csv` of `--from-identify`: the drawn values of the identified parameters, one
/// row per Monte Carlo plant (training draws `0..N`, then held-out draws `N..N+H`).
fn write_plants(path: &Path, d: &IdentifiedDraws, cfg: &TuneConfig) -> anyhow::Result<()> {
    write_atomic_with(path, |w| {
        let mut c = csv::Writer::from_writer(w);
        let mut head = vec!["draw".to_string(), "role".to_string()];
        head.extend(d.names.iter().cloned());
        c.write_record(&head)?;
        for draw in 0..cfg.draws + cfg.holdout {
            let role = if draw < cfg.draws {
                "training"
            } else {
                "held-out"
            };
            let mut row = vec![draw.to_string(), role.to_string()];
            row.extend(d.sample(cfg.sweep.seed, draw).into_iter().map(fmt_real));
            c.write_record(&row)?;
        }
        c.flush()?;
        Ok(())
    })
}

fn print_table(r: &TuneResult, cfg: &TuneConfig, out: &Path, quiet: bool) {
    let g = |v: &[Real]| {
        r.params
            .iter()
            .zip(v)
            .map(|(p, x)| format!("{}={x:.4}", p.label))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let n = cfg.holdout;
    println!("held-out draws: {n} (robust: {:?})", cfg.robust);
    println!(
        "{:<8} {:>13} {:>13} {:>10} {:>15}  gains",
        "", "mean obj", "worst obj", "infeasible", "max violations"
    );
    for (name, h) in [("start", &r.holdout_start), ("tuned", &r.holdout_best)] {
        println!(
            "{:<8} {:>13.6e} {:>13.6e} {:>10} {:>15}  {}",
            name,
            h.mean,
            h.worst,
            h.infeasible,
            h.max_violations,
            g(&h.values)
        );
    }
    if !quiet {
        println!("  {}", r.set_line());
        println!("  wrote {}", out.display());
    }
}
