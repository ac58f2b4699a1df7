//! The figures of `helictl tune`: convergence (every evaluation's score and the best so far
//! per generation) and error vs applied-voltage energy over all evaluations, as PNG and SVG.

use std::path::{Path, PathBuf};

use helictl_core::Real;
use helictl_study::tune::TuneResult;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::identify_plot::{range_of, render_both};
use crate::plot::FONT_FAMILY;

const FEASIBLE: RGBColor = RGBColor(31, 119, 180);
const INFEASIBLE: RGBColor = RGBColor(200, 200, 200);
const START: RGBColor = RGBColor(214, 39, 40);
const BEST: RGBColor = RGBColor(44, 160, 44);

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
    let (x0, x1) = range_of(&[&pts, &best], 0);
    let (y0, y1) = range_of(&[&pts, &best], 1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            "helictl tune: objective per evaluation and best so far",
            (FONT_FAMILY, 30),
        )
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("generation (0: the starting gains)")
        .y_desc("objective (mean or worst over the draws)")
        .label_style((FONT_FAMILY, 20))
        .axis_desc_style((FONT_FAMILY, 22))
        .draw()?;
    let feasible: Vec<(Real, Real)> = r
        .evaluations
        .iter()
        .filter(|e| e.feasible && e.score.is_finite())
        .map(|e| (e.generation as Real, e.score))
        .collect();
    let infeasible: Vec<(Real, Real)> = r
        .evaluations
        .iter()
        .filter(|e| !e.feasible && e.score.is_finite())
        .map(|e| (e.generation as Real, e.score))
        .collect();
    chart
        .draw_series(
            infeasible
                .iter()
                .map(|p| Circle::new(*p, 4, INFEASIBLE.filled())),
        )?
        .label("infeasible evaluation")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, INFEASIBLE.filled()));
    chart
        .draw_series(
            feasible
                .iter()
                .map(|p| Circle::new(*p, 4, FEASIBLE.filled())),
        )?
        .label("feasible evaluation")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, FEASIBLE.filled()));
    chart
        .draw_series(LineSeries::new(best.iter().copied(), BEST.stroke_width(3)))?
        .label("best so far")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BEST.stroke_width(3)));
    chart
        .configure_series_labels()
        .label_font((FONT_FAMILY, 20))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn draw_tradeoff<DB>(root: &DrawingArea<DB, Shift>, r: &TuneResult) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let point = |e: &helictl_study::tune::Evaluation| (e.energy, e.theta_rms + e.psi_rms);
    let finite = |p: &(Real, Real)| p.0.is_finite() && p.1.is_finite();
    let all: Vec<(Real, Real)> = r.evaluations.iter().map(point).filter(finite).collect();
    let (x0, x1) = range_of(&[&all], 0);
    let (y0, y1) = range_of(&[&all], 1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            "helictl tune: tracking error vs applied-voltage energy, every evaluation",
            (FONT_FAMILY, 30),
        )
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("∫(V_f² + V_d²) dt, mean over the draws (V²·s)")
        .y_desc("RMS z11 + RMS z12, mean over the draws (rad)")
        .label_style((FONT_FAMILY, 20))
        .axis_desc_style((FONT_FAMILY, 22))
        .draw()?;
    let (feas, infeas): (Vec<_>, Vec<_>) = r.evaluations.iter().partition(|e| e.feasible);
    chart
        .draw_series(
            infeas
                .iter()
                .map(|e| point(e))
                .filter(finite)
                .map(|p| Circle::new(p, 4, INFEASIBLE.filled())),
        )?
        .label("infeasible")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, INFEASIBLE.filled()));
    chart
        .draw_series(
            feas.iter()
                .map(|e| point(e))
                .filter(finite)
                .map(|p| Circle::new(p, 4, FEASIBLE.filled())),
        )?
        .label("feasible")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, FEASIBLE.filled()));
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
    chart
        .configure_series_labels()
        .label_font((FONT_FAMILY, 20))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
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
