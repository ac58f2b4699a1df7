//! The figures of `helictl tune`: convergence (every evaluation's score and the best so far
//! per generation) and error vs applied-voltage energy over all evaluations, as PNG and SVG.

use std::path::{Path, PathBuf};

use helictl_core::Real;
use helictl_study::tune::{Evaluation, TuneResult};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::identify_plot::{Chart, chart_spanning, legend, render_both};
use crate::plot::FONT_FAMILY;

const FEASIBLE: RGBColor = RGBColor(31, 119, 180);
const INFEASIBLE: RGBColor = RGBColor(200, 200, 200);
const START: RGBColor = RGBColor(214, 39, 40);
const BEST: RGBColor = RGBColor(44, 160, 44);

/// A chart of the tune figures' layout on `root`: `caption`, axes described by `desc`
/// (x, y), spanning `series`.
fn chart_on<'a, DB>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
    desc: (&str, &str),
    series: &[&[(Real, Real)]],
) -> anyhow::Result<Chart<'a, DB>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let mut chart = chart_spanning(root, caption, [30, 20, 60, 110], series)?;
    chart
        .configure_mesh()
        .x_desc(desc.0)
        .y_desc(desc.1)
        .label_style((FONT_FAMILY, 20))
        .axis_desc_style((FONT_FAMILY, 22))
        .draw()?;
    Ok(chart)
}

/// Draws the evaluations whose `point` is finite as filled circles, the infeasible ones
/// first, in the legend as `labels` (infeasible, feasible).
fn evaluations<'a, DB>(
    chart: &mut Chart<'a, DB>,
    r: &TuneResult,
    point: impl Fn(&Evaluation) -> (Real, Real),
    labels: [&str; 2],
) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
{
    for (feasible, color, label) in [(false, INFEASIBLE, labels[0]), (true, FEASIBLE, labels[1])] {
        let points = r
            .evaluations
            .iter()
            .filter(|e| e.feasible == feasible)
            .map(&point)
            .filter(finite);
        chart
            .draw_series(points.map(|p| Circle::new(p, 4, color.filled())))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
    }
    Ok(())
}

/// Both coordinates are finite.
fn finite(p: &(Real, Real)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

fn draw_convergence<DB>(root: &DrawingArea<DB, Shift>, r: &TuneResult) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let pts: Vec<(Real, Real)> = r
        .evaluations
        .iter()
        .filter(|e| e.score.is_finite())
        .map(|e| (e.generation as Real, e.score))
        .collect();
    let best: Vec<(Real, Real)> = r
        .convergence
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_finite())
        .map(|(g, s)| (g as Real, *s))
        .collect();
    let mut chart = chart_on(
        root,
        "helictl tune: objective per evaluation and best so far",
        (
            "generation (0: the starting gains)",
            "objective (mean or worst over the draws)",
        ),
        &[&pts, &best],
    )?;
    // a generation is finite: the points kept are those of a finite score
    let score = |e: &Evaluation| (e.generation as Real, e.score);
    evaluations(
        &mut chart,
        r,
        score,
        ["infeasible evaluation", "feasible evaluation"],
    )?;
    chart
        .draw_series(LineSeries::new(best.iter().copied(), BEST.stroke_width(3)))?
        .label("best so far")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BEST.stroke_width(3)));
    legend(&mut chart, 20)
}

fn draw_tradeoff<DB>(root: &DrawingArea<DB, Shift>, r: &TuneResult) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let point = |e: &Evaluation| (e.energy, e.theta_rms + e.psi_rms);
    let all: Vec<(Real, Real)> = r.evaluations.iter().map(point).filter(finite).collect();
    let mut chart = chart_on(
        root,
        "helictl tune: tracking error vs applied-voltage energy, every evaluation",
        (
            "∫(V_f² + V_d²) dt, mean over the draws (V²·s)",
            "RMS z11 + RMS z12, mean over the draws (rad)",
        ),
        &[&all],
    )?;
    evaluations(&mut chart, r, point, ["infeasible", "feasible"])?;
    for (e, c, label) in [
        (&r.start, START, "starting gains"),
        (&r.best, BEST, "tuned gains"),
    ] {
        let p = point(e);
        if finite(&p) {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(p, 12, c.filled())))?
                .label(label)
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 8, c.filled()));
        }
    }
    legend(&mut chart, 20)
}

/// Writes `dir/tune_convergence.{png,svg}` and `dir/tune_tradeoff.{png,svg}`.
pub fn render(r: &TuneResult, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let (a, b) = render_both(
        &dir.join("tune_convergence"),
        |d| draw_convergence(d, r),
        |d| draw_convergence(d, r),
    )?;
    let (c, d) = render_both(
        &dir.join("tune_tradeoff"),
        |x| draw_tradeoff(x, r),
        |x| draw_tradeoff(x, r),
    )?;
    Ok(vec![a, b, c, d])
}
