//! The figure of `helictl identify`: measured vs simulated θ and ψ (the segment simulations
//! of the output-error fit, and the closed-loop re-simulation when the record's scenario is
//! known) and the residuals, as PNG and SVG. Also what the tune figures share with it: the
//! PNG/SVG writer, the axis ranges and the legend.

use std::path::{Path, PathBuf};

use helictl_core::Real;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::plot::{FONT_FAMILY, write_png_and_svg};

/// Most points drawn per line (longer series are decimated by min/max buckets).
const MAX_POINTS: usize = 3000;

/// Writes `stem.png` and `stem.svg` (each rendered in memory and written atomically),
/// drawing both with `draw_png` and `draw_svg` (the same drawing on the two backends).
pub fn render_both<F, G>(
    stem: &Path,
    draw_png: F,
    draw_svg: G,
) -> anyhow::Result<(PathBuf, PathBuf)>
where
    F: Fn(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
    G: Fn(&DrawingArea<SVGBackend, Shift>) -> anyhow::Result<()>,
{
    let r = write_png_and_svg(stem, draw_png, draw_svg)?;
    Ok((r.png, r.svg))
}

/// Min/max-bucket decimation of `(x, y)` to about [`MAX_POINTS`], skipping non-finite `y`.
fn decimate(x: &[Real], y: &[Real]) -> Vec<(Real, Real)> {
    let pts: Vec<(Real, Real)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect();
    if pts.len() <= MAX_POINTS {
        return pts;
    }
    let bucket = pts.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for chunk in pts.chunks(bucket) {
        let lo = chunk.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        let hi = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.push(*lo);
                out.push(*hi);
            } else {
                out.push(*hi);
                out.push(*lo);
            }
        }
    }
    out
}

/// `[min, max]` of the finite values of the series, widened by 5 % (never empty).
pub fn range_of(series: &[&[(Real, Real)]], axis: usize) -> (Real, Real) {
    let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
    for s in series {
        for p in s.iter() {
            let v = if axis == 0 { p.0 } else { p.1 };
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-12 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// One named line of a panel.
pub struct Line<'a> {
    /// Legend text.
    pub label: &'a str,
    /// Its points.
    pub points: Vec<(Real, Real)>,
    /// Colour.
    pub color: RGBColor,
}

/// Draws one panel of lines with a title, axis labels and a legend.
pub fn panel<DB>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let all: Vec<&[(Real, Real)]> = lines.iter().map(|l| l.points.as_slice()).collect();
    let mut chart = chart_spanning(area, title, [26, 14, 50, 90], &all)?;
    let (y0, y1) = range_of(&all, 1);
    let small = y0.abs().max(y1.abs()) < 1e-2;
    let fmt = move |v: &Real| {
        if small {
            format!("{v:.1e}")
        } else {
            format!("{v:.2}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .y_label_formatter(&fmt)
        .label_style((FONT_FAMILY, 18))
        .axis_desc_style((FONT_FAMILY, 20))
        .draw()?;
    for l in lines {
        let c = l.color;
        chart
            .draw_series(LineSeries::new(l.points.iter().copied(), c.stroke_width(2)))?
            .label(l.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    legend(&mut chart, 18)
}

/// A chart of two real axes.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart on `area` spanning every point of `series` ([`range_of`]), captioned `caption`
/// and laid out by `sizes`: the caption's font size, the margin and the x and y label
/// areas (px).
pub(crate) fn chart_spanning<'a, DB>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    sizes: [i32; 4],
    series: &[&[(Real, Real)]],
) -> anyhow::Result<Chart<'a, DB>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (x0, x1) = range_of(series, 0);
    let (y0, y1) = range_of(series, 1);
    let chart = ChartBuilder::on(area)
        .caption(caption, (FONT_FAMILY, sizes[0]))
        .margin(sizes[1])
        .x_label_area_size(sizes[2])
        .y_label_area_size(sizes[3])
        .build_cartesian_2d(x0..x1, y0..y1)?;
    Ok(chart)
}

/// Draws the legend of the series labelled so far on `chart`, its labels `label_px` high.
pub(crate) fn legend<'a, DB>(chart: &mut Chart<'a, DB>, label_px: u32) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .label_font((FONT_FAMILY, label_px))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// What the identify figure shows.
pub struct IdentifyFigure<'a> {
    /// Sample times (s).
    pub t: &'a [Real],
    /// Measured `[θ, ψ]`.
    pub measured: [&'a [Real]; 2],
    /// Segment-simulated `[θ, ψ]`.
    pub segments: [&'a [Real]; 2],
    /// Closed-loop re-simulated `[θ, ψ]`, when the scenario is known.
    pub closed_loop: Option<[Vec<Real>; 2]>,
    /// NRMSE per axis of the segments and of the closed loop.
    pub nrmse: ([Real; 2], Option<[Real; 2]>),
}

fn draw_identify<DB>(root: &DrawingArea<DB, Shift>, f: &IdentifyFigure) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(60);
    top.titled(
        "helictl identify: measured vs simulated angles (Eq. 1-7 with the identified parameters)",
        (FONT_FAMILY, 30),
    )?;
    let panels = rest.split_evenly((2, 2));
    let names = ["θ", "ψ"];
    for axis in 0..2 {
        let meas = decimate(f.t, f.measured[axis]);
        let seg = decimate(f.t, f.segments[axis]);
        let mut lines = vec![
            Line {
                label: "measured",
                points: meas,
                color: RGBColor(30, 30, 30),
            },
            Line {
                label: "segment simulation (output error)",
                points: seg,
                color: RGBColor(31, 119, 180),
            },
        ];
        if let Some(cl) = &f.closed_loop {
            lines.push(Line {
                label: "closed-loop re-simulation",
                points: decimate(f.t, &cl[axis]),
                color: RGBColor(214, 39, 40),
            });
        }
        let mut title = format!(
            "({}) {} — NRMSE {:.2e} (segments)",
            ["a", "b"][axis],
            names[axis],
            f.nrmse.0[axis]
        );
        if let Some(c) = f.nrmse.1 {
            title.push_str(&format!(", {:.2e} (closed loop)", c[axis]));
        }
        panel(
            &panels[axis],
            &title,
            "t (s)",
            &format!("{} (rad)", names[axis]),
            &lines,
        )?;
        let resid = |sim: &[Real]| -> Vec<Real> {
            sim.iter()
                .zip(f.measured[axis])
                .map(|(s, m)| s - m)
                .collect()
        };
        let mut rl = vec![Line {
            label: "segment simulation − measured",
            points: decimate(f.t, &resid(f.segments[axis])),
            color: RGBColor(31, 119, 180),
        }];
        if let Some(cl) = &f.closed_loop {
            rl.push(Line {
                label: "closed loop − measured",
                points: decimate(f.t, &resid(&cl[axis])),
                color: RGBColor(214, 39, 40),
            });
        }
        panel(
            &panels[2 + axis],
            &format!("({}) residual of {}", ["c", "d"][axis], names[axis]),
            "t (s)",
            "rad",
            &rl,
        )?;
    }
    Ok(())
}

/// Writes `stem.png` and `stem.svg` of the identify figure.
pub fn render(f: &IdentifyFigure, stem: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    render_both(stem, |r| draw_identify(r, f), |r| draw_identify(r, f))
}
