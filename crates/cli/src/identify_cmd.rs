//! `helictl identify DATA.csv`: fit the plant of Eq. 1–7 to a record (the math is
//! `helictl_study::identify`), write `plant.toml`, `identify.json` and the figure, print the
//! estimates.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use helictl_core::Real;
use helictl_core::plant::PlantPreset;
use helictl_report::identify_plot::{self, IdentifyFigure};
use helictl_scenario::Scenario;
use helictl_study::identify::{
    self, Columns, Fit, Identification, IdentifyConfig, Record, Refinement,
};
use serde::Serialize;

use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic, write_json};

/// Arguments of `helictl identify`.
#[derive(clap::Args)]
pub struct IdentifyArgs {
    /// The record: a CSV with time, measured θ and ψ and the applied voltages V_f, V_d (a
    /// helictl trace.csv of `run` or `fly` is read as is).
    pub data: PathBuf,
    /// Known values, weighed and measured: --known m=1.3872,l=0.186 (default: the record's
    /// scenario's, else the prior's).
    #[arg(long, value_name = "m=..,l=..")]
    pub known: Option<String>,
    /// The prior (each parameter's scale; J_d when the yaw axis is not identifiable):
    /// quanser or paper (default: the record's scenario's plant, else quanser).
    #[arg(long, value_parser = ["quanser", "paper"])]
    pub prior: Option<String>,
    /// Column names, ROLE=NAME for the roles t, theta, psi, v_f, v_d (default t, theta, psi,
    /// qu1, qu2: those of trace.csv).
    #[arg(long, value_name = "ROLE=NAME,..")]
    pub columns: Option<String>,
    /// The record's scenario, for the closed-loop re-simulation (default: scenario.toml
    /// beside the record, when present).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Refine by re-simulating the record's closed loop (its scenario's controller,
    /// reference, excitation, sensor model and quantizer) instead of the open-loop
    /// segments; needs the scenario and a controller that is not open loop. Off by default:
    /// on encoder-quantized records it is measured to be less accurate (docs/identify.md).
    #[arg(long)]
    pub closed_loop: bool,
    /// Closed-loop re-simulations of the record that estimate the segments' bias (the
    /// controller turns the encoder's error into voltages), subtracted from the estimate;
    /// used when the record's scenario is known and has an encoder sensor; 0: no
    /// correction.
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub bias_replicates: usize,
    /// Output directory (default: out/identify).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `identify.json`: the identification plus where it came from and the closed-loop fit.
#[derive(Serialize)]
struct Report<'a> {
    data: String,
    scenario: Option<String>,
    #[serde(flatten)]
    identification: &'a Identification,
    /// Fit of the closed-loop re-simulation with the identified plant (scenario known).
    closed_loop_fit: Option<Fit>,
}

fn parse_known(spec: &str) -> CliResult<(Option<Real>, Option<Real>)> {
    let (mut m, mut l) = (None, None);
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (k, v) = item
            .split_once('=')
            .ok_or_else(|| input(anyhow!("--known: `{item}` is not NAME=VALUE (names: m, l)")))?;
        let x: Real = v
            .trim()
            .parse()
            .ok()
            .filter(|x: &Real| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| {
                input(anyhow!(
                    "--known: {k} = `{}` must be a finite number >= 0",
                    v.trim()
                ))
            })?;
        match k.trim() {
            "m" => m = Some(x),
            "l" => l = Some(x),
            other => {
                return Err(input(anyhow!(
                    "--known: `{other}` is not a known quantity (m: mass in kg, l: arm in m); the other parameters are estimated"
                )));
            }
        }
    }
    Ok((m, l))
}

/// `helictl identify`.
pub fn identify(a: &IdentifyArgs, quiet: bool) -> CliResult {
    let columns = match &a.columns {
        Some(c) => Columns::default().with_overrides(c).map_err(input)?,
        None => Columns::default(),
    };
    crate::output::check_input_size(&a.data).map_err(input)?;
    let file = std::fs::File::open(&a.data)
        .map_err(|e| input(anyhow!("cannot read {}: {e}", a.data.display())))?;
    let rec = Record::read_csv(std::io::BufReader::new(file), &columns)
        .map_err(|e| input(anyhow!("{}: {e}", a.data.display())))?;
    crate::output::check_time_order(&a.data, &rec.t).map_err(input)?;
    rec.check()
        .map_err(|e| input(anyhow!("{}: {e}", a.data.display())))?;
    let beside = a
        .data
        .parent()
        .map(|d| d.join("scenario.toml"))
        .filter(|p| p.is_file());
    let scenario_src = a
        .scenario
        .clone()
        .or_else(|| beside.map(|p| p.display().to_string()));
    let scenario = match &scenario_src {
        Some(s) => {
            let sc = Scenario::load(s, &[]).map_err(input)?;
            sc.validate().map_err(input)?;
            Some(sc)
        }
        None => None,
    };
    let preset = match a.prior.as_deref() {
        Some("paper") => PlantPreset::Paper,
        Some(_) => PlantPreset::Quanser,
        None => scenario
            .as_ref()
            .map_or(PlantPreset::Quanser, |s| s.plant.preset),
    };
    let mut cfg = IdentifyConfig::new(preset);
    if a.prior.is_none()
        && let Some(s) = &scenario
    {
        cfg.prior = s.plant.params();
        cfg.m = cfg.prior.m;
        cfg.l = cfg.prior.l;
    }
    if let Some(k) = &a.known {
        let (m, l) = parse_known(k)?;
        cfg.m = m.unwrap_or(cfg.m);
        cfg.l = l.unwrap_or(cfg.l);
    }
    cfg.closed_loop = a.closed_loop;
    cfg.bias_replicates = a.bias_replicates;
    let id = identify::identify_with(&rec, &cfg, scenario.as_ref()).map_err(|e| match e {
        identify::IdentifyError::Fit { .. } => failed(anyhow!("{}: {e}", a.data.display())),
        e => input(anyhow!("{}: {e}", a.data.display())),
    })?;
    let closed = match &scenario {
        Some(s) => Some(identify::resimulate(s, &id.params, &rec).map_err(failed)?),
        None => None,
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/identify"));
    ensure_dir(&out).map_err(failed)?;
    let source = a.data.display().to_string();
    write_atomic(&out.join("plant.toml"), id.plant_toml(&source).as_bytes()).map_err(failed)?;
    let report = Report {
        data: source.clone(),
        scenario: scenario_src.clone(),
        identification: &id,
        closed_loop_fit: closed.as_ref().map(|c| c.1.clone()),
    };
    write_json(&out.join("identify.json"), &report).map_err(failed)?;
    let cl = closed.as_ref().map(|(r, _)| {
        let n = rec.len();
        let mut v = [vec![Real::NAN; n], vec![Real::NAN; n]];
        for (k, s) in r.trace.samples.iter().take(n).enumerate() {
            v[0][k] = s.x[0];
            v[1][k] = s.x[1];
        }
        v
    });
    let fig = IdentifyFigure {
        t: &rec.t,
        measured: [&rec.theta, &rec.psi],
        segments: [&id.simulated[0], &id.simulated[1]],
        closed_loop: cl,
        nrmse: (id.segments_fit.nrmse, closed.as_ref().map(|c| c.1.nrmse)),
    };
    identify_plot::render(&fig, &out.join("identify")).map_err(failed)?;
    if !quiet {
        print_table(&id, closed.as_ref().map(|c| &c.1), &out);
    }
    Ok(())
}

fn print_table(id: &Identification, closed: Option<&Fit>, out: &Path) {
    println!(
        "identified with m = {} kg, l = {} m known (prior: {})",
        id.known[0], id.known[1], id.prior_preset
    );
    println!(
        "{:<6} {:>14} {:>12} {:>9} {:>14}",
        "param", "estimate", "std error", "rel", "prior"
    );
    for e in &id.estimates {
        if e.fixed {
            println!(
                "{:<6} {:>14.6e} {:>12} {:>9} {:>14.6e}",
                e.name, e.value, "fixed", "-", e.prior
            );
        } else {
            println!(
                "{:<6} {:>14.6e} {:>12.3e} {:>8.2}% {:>14.6e}",
                e.name,
                e.value,
                e.std_error,
                100.0 * e.rel_std_error,
                e.prior
            );
        }
    }
    if !id.identifiability.yaw_identifiable {
        for r in &id.ratios {
            println!("{:<22} {:>14.6e} ± {:.3e}", r.name, r.value, r.std_error);
        }
    }
    println!("{}", id.identifiability.message);
    println!("refinement: {}", id.refinement_note);
    let what = match id.refinement {
        Refinement::ClosedLoop => "closed-loop refinement",
        Refinement::OpenLoopSegments | Refinement::OpenLoopSegmentsBiasCorrected => {
            "segment simulations"
        }
    };
    println!(
        "condition number {:.3e}; NRMSE θ {:.3e}, ψ {:.3e} ({what})",
        id.condition_number, id.fit.nrmse[0], id.fit.nrmse[1]
    );
    if let Some(c) = closed {
        println!(
            "closed-loop re-simulation with the identified plant: NRMSE θ {:.3e}, ψ {:.3e}",
            c.nrmse[0], c.nrmse[1]
        );
    }
    println!("  wrote {}", out.display());
}
