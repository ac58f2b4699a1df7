//! `helictl paper --readings N`: how much each verdict of the claims table depends on what
//! the paper leaves unstated.
//!
//! The readings file (`sweeps/paper-readings.toml`, a sweep file) lists every unstated
//! choice as an axis. A reading is one draw of every axis (the sweep's draws: ChaCha8 keyed
//! by the seed and the reading id alone, so independent of shards and threads); running it
//! reruns every run the claims table reads (paper-sim, its logarithmic-quantizer variant,
//! the paper-ic cases, paper-exp and paper-exp-relaxed, with their controllers) with the
//! reading's values applied to the scenarios each axis names, and evaluates every claim
//! with the table's own rule ([`report::claims`]; the feasibility map
//! of claim 6a is not run: no verdict reads it, only the "why" texts).
//!
//! Outputs: `claims-readings.json` ([`output`]), `claims-readings.png`/`.svg` ([`figure`])
//! and a section of `report.html` ([`text`]). A shard (`--shard-index/--shard-count` or the
//! scheduler variables the sweep reads) writes `claims-readings-shard-I-of-N.json` only;
//! `--merge` reads those instead of running the readings, to the same
//! `claims-readings.json`.

pub mod figure;
pub mod output;
pub mod plan;
pub mod stats;
pub mod text;

use anyhow::{Context, anyhow};
use helictl_report::{self as report, MetricsRow};
use helictl_sim::run;
use rayon::prelude::*;
use toml::{Table, Value};

use super::{Loaded, PaperArgs, STUDIES, load, run_key, scenario_facts};
use crate::errors::{CliResult, failed, input};
use crate::output::{ensure_dir, write_atomic};
use crate::sweep_cmd::resolve_shard;
use output::{Reading, Results};
use plan::Plan;

/// The scenarios of the claims table, in the order of `helictl paper` (its quanser study is
/// read by no claim).
pub const READING_STUDIES: [&str; 5] = [
    "paper-sim",
    "paper-sim-logarithmic",
    "paper-ic",
    "paper-exp",
    "paper-exp-relaxed",
];

/// File stem of the figure.
pub const STEM: &str = "claims-readings";

/// Runs `helictl paper --readings N` in a pool of `--jobs` threads (every core without it).
pub fn command(a: &PaperArgs, n: u64, quiet: bool) -> CliResult {
    let pool = crate::pool::worker_pool(a.jobs)?;
    pool.install(|| in_pool(a, n, quiet))
}

fn in_pool(a: &PaperArgs, n: u64, quiet: bool) -> CliResult {
    let start = std::time::Instant::now();
    let plan = load_plan(a, n)?;
    let shard = if a.merge.is_empty() {
        resolve_shard(a.shard_index, a.shard_count, &|v| std::env::var(v).ok())
            .map_err(|e| input(anyhow!(e)))?
    } else if a.shard_index.is_some() || a.shard_count.is_some() {
        return Err(input(anyhow!(
            "--merge reads every shard; drop --shard-index/--shard-count"
        )));
    } else {
        None
    };
    ensure_dir(&a.out).map_err(failed)?;
    if let Some(s) = shard {
        let ids: Vec<u64> = (s.index..plan.count).step_by(s.count as usize).collect();
        let (today, readings) = evaluate_all(&plan, &a.sets, &ids)?;
        let text =
            output::partial_json(&plan, (s.index, s.count), &today, &readings).map_err(failed)?;
        let path = a.out.join(output::partial_name(s.index, s.count));
        write_atomic(&path, text.as_bytes()).map_err(failed)?;
        if !quiet {
            println!(
                "wrote {} ({} of {} readings, shard {} of {} from {}) in {:.1} s",
                path.display(),
                readings.len(),
                plan.count,
                s.index,
                s.count,
                s.source,
                start.elapsed().as_secs_f64()
            );
        }
        return Ok(());
    }
    let (today, readings) = if a.merge.is_empty() {
        evaluate_all(&plan, &a.sets, &(0..plan.count).collect::<Vec<_>>())?
    } else {
        output::merge(&plan, &a.merge).map_err(input)?
    };
    let results = Results {
        plan: &plan,
        today,
        readings,
    };
    let summaries = results.summaries();
    let json = results.json(&summaries).map_err(failed)?;
    write_atomic(&a.out.join(format!("{STEM}.json")), json.as_bytes()).map_err(failed)?;
    let png = figure::render(&summaries, &a.out.join(STEM)).map_err(failed)?;
    let md = format!("{}\n", text::markdown(&summaries));
    write_atomic(&a.out.join(format!("{STEM}.md")), md.as_bytes()).map_err(failed)?;
    let section = text::section(&results, &summaries, png);
    if !quiet {
        print!("{}", text::terminal(&summaries, plan.count));
    }
    super::main_paper(
        a,
        quiet,
        Some(&section),
        &std::sync::atomic::AtomicBool::new(false),
    )
}

/// Today's scenarios and the readings file checked against them.
fn load_plan(a: &PaperArgs, n: u64) -> CliResult<Plan> {
    let loaded = studies(&a.sets)?;
    let tables: Vec<(&str, Table)> = loaded
        .iter()
        .map(|l| {
            let t: Table = l
                .scenario
                .to_resolved_toml()
                .parse()
                .expect("resolved scenarios parse");
            (l.study.name, t)
        })
        .collect();
    Plan::load(a.readings_file.as_deref(), Some(n), &tables).map_err(input)
}

/// The studies of the claims table with the user's `--set` and `extra` overrides (per
/// study, by name).
fn studies_with(
    user_sets: &[String],
    extra: &dyn Fn(&str) -> Vec<String>,
) -> CliResult<Vec<Loaded>> {
    STUDIES
        .iter()
        .filter(|s| READING_STUDIES.contains(&s.name))
        .map(|s| {
            let mut sets = user_sets.to_vec();
            sets.extend(extra(s.name));
            load(s, &sets)
        })
        .collect()
}

/// The studies of the claims table as `helictl paper` loads them.
fn studies(user_sets: &[String]) -> CliResult<Vec<Loaded>> {
    studies_with(user_sets, &|_| Vec::new())
}

/// The studies of one reading: its values applied to the scenarios each axis names.
fn reading_studies(
    plan: &Plan,
    user_sets: &[String],
    values: &[Value],
    what: &str,
) -> CliResult<Vec<Loaded>> {
    studies_with(user_sets, &|name| plan.overrides(name, values))
        .map_err(|e| input(anyhow!("{what}: {e}")))
}

/// Runs every run of `loaded` and evaluates the claims table on them: `(claim id, holds)`.
pub fn verdicts(loaded: &[Loaded]) -> CliResult<Vec<(String, bool)>> {
    let tasks: Vec<(&Loaded, &crate::commands::Job)> = loaded
        .iter()
        .flat_map(|l| l.jobs.iter().map(move |j| (l, j)))
        .collect();
    let rows: Vec<MetricsRow> = tasks
        .par_iter()
        .map(|(l, job)| {
            let key = run_key(l.study.name, job);
            let r = run::run(
                &job.scenario,
                &job.scenario.controllers[job.controller],
                None,
            )
            .with_context(|| format!("run {key}"))
            .map_err(input)?;
            Ok(MetricsRow::new(
                key,
                l.study.name,
                job.case.as_deref(),
                &r.summary,
            ))
        })
        .collect::<CliResult<_>>()?;
    let claims = report::claims(&rows, &scenario_facts(loaded), None);
    Ok(claims.into_iter().map(|c| (c.id, c.holds)).collect())
}

/// Today's reading and the readings `ids`: every scenario loaded (and so checked) first,
/// then run in parallel.
fn evaluate_all(
    plan: &Plan,
    user_sets: &[String],
    ids: &[u64],
) -> CliResult<(Reading, Vec<Reading>)> {
    let today_values = plan.today();
    let today_loaded = reading_studies(plan, user_sets, &today_values, "today's reading")?;
    let planned: Vec<(u64, Vec<Value>, Vec<Loaded>)> = ids
        .iter()
        .map(|&r| {
            let values = plan.values(r);
            let loaded = reading_studies(plan, user_sets, &values, &format!("reading {r}"))?;
            Ok((r, values, loaded))
        })
        .collect::<CliResult<_>>()?;
    let today = Reading {
        id: None,
        verdicts: verdicts(&today_loaded)?,
        values: today_values,
    };
    let readings = planned
        .into_par_iter()
        .map(|(r, values, loaded)| {
            Ok(Reading {
                id: Some(r),
                verdicts: verdicts(&loaded)?,
                values,
            })
        })
        .collect::<CliResult<_>>()?;
    Ok((today, readings))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reading equal to today's SPEC choices, applied as overrides through the readings
    /// path, reproduces the claims table of `helictl paper` verdict for verdict.
    #[test]
    fn todays_reading_reproduces_the_claims_table() {
        let plain = studies(&[]).unwrap();
        let tables: Vec<(&str, Table)> = plain
            .iter()
            .map(|l| (l.study.name, l.scenario.to_resolved_toml().parse().unwrap()))
            .collect();
        let plan = Plan::load(None, Some(4), &tables).unwrap();
        let today = reading_studies(&plan, &[], &plan.today(), "today").unwrap();
        for (a, b) in plain.iter().zip(&today) {
            assert_eq!(
                a.scenario.to_resolved_toml(),
                b.scenario.to_resolved_toml(),
                "today's values change scenario {}",
                a.study.name
            );
        }
        let table = verdicts(&plain).unwrap();
        assert_eq!(verdicts(&today).unwrap(), table);
        let failing: Vec<&str> = table
            .iter()
            .filter(|(_, h)| !h)
            .map(|(id, _)| id.as_str())
            .collect();
        assert_eq!(
            failing,
            ["3", "6a", "9", "11a", "12a", "12b", "13a", "15a"],
            "today's table"
        );
        assert_eq!(table.len(), 21);
    }

    /// Shards of a readings run, written as partial files and merged, give the
    /// `claims-readings.json` of the unsharded run byte for byte (short runs: the
    /// machinery, not the verdicts, is under test).
    #[test]
    fn sharded_and_unsharded_readings_give_the_same_json() {
        let sets = vec!["sim.duration=0.2".to_string()];
        let plain = studies(&sets).unwrap();
        let tables: Vec<(&str, Table)> = plain
            .iter()
            .map(|l| (l.study.name, l.scenario.to_resolved_toml().parse().unwrap()))
            .collect();
        let plan = Plan::load(None, Some(5), &tables).unwrap();
        let json = |today, readings| {
            let r = Results {
                plan: &plan,
                today,
                readings,
            };
            r.json(&r.summaries()).unwrap()
        };
        let (today, all) = evaluate_all(&plan, &sets, &[0, 1, 2, 3, 4]).unwrap();
        let whole = json(today, all);
        let dir = tempfile::tempdir().unwrap();
        for i in 0..2u64 {
            let ids: Vec<u64> = (i..5).step_by(2).collect();
            let (t, r) = evaluate_all(&plan, &sets, &ids).unwrap();
            let text = output::partial_json(&plan, (i, 2), &t, &r).unwrap();
            std::fs::write(dir.path().join(output::partial_name(i, 2)), text).unwrap();
        }
        let (t, r) = output::merge(&plan, &[dir.path().to_path_buf()]).unwrap();
        assert_eq!(json(t, r), whole);
        std::fs::remove_file(dir.path().join(output::partial_name(1, 2))).unwrap();
        let e = output::merge(&plan, &[dir.path().to_path_buf()]).unwrap_err();
        assert!(e.to_string().contains("shard 1 of 2 is missing"), "{e}");
    }
}
