//! The feasibility map of claim 6a as PNG and SVG: one panel per start (from rest, started on
//! the reference), one cell per encoder resolution and rate-filter cut-off, coloured by the
//! share of samples that violate the constraint and labelled with the count; the paper's
//! setting is outlined, the ideal sensor shown below each panel.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::plot::{FIGURE_SIZE, FONT_FAMILY, write_png_and_svg};
use crate::{Cell, FeasibilityMap, Start};

/// Colour of a cell without violations.
const FEASIBLE: RGBColor = RGBColor(120, 200, 130);
/// Colour of a cell with few violations; more violations shade towards [`MANY`].
const FEW: RGBColor = RGBColor(252, 215, 190);
/// Colour of a cell whose every sample violates.
const MANY: RGBColor = RGBColor(190, 35, 35);
/// Colour of a run that did not finish.
const INCOMPLETE: RGBColor = RGBColor(170, 170, 170);

fn text(px: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, px).into_font())
        .color(&BLACK)
        .pos(Pos::new(h, v))
}

/// The fill of a cell: green when feasible, else from light to dark red with the share of
/// violating samples (square-root scale, so a few violations already show).
fn fill(c: &Cell) -> RGBColor {
    if !c.complete {
        return INCOMPLETE;
    }
    if c.violations == 0 {
        return FEASIBLE;
    }
    let share = (c.violations as f64 / c.samples.max(1) as f64)
        .clamp(0.0, 1.0)
        .sqrt();
    let mix = |a: u8, b: u8| (f64::from(a) + share * (f64::from(b) - f64::from(a))).round() as u8;
    RGBColor(mix(FEW.0, MANY.0), mix(FEW.1, MANY.1), mix(FEW.2, MANY.2))
}

/// Black text on light cells, white on dark ones.
fn ink(c: RGBColor) -> RGBColor {
    let luma = 0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2);
    if luma < 120.0 { WHITE } else { BLACK }
}

/// Draws one cell's box and its numbers.
fn draw_cell<DB>(
    root: &DrawingArea<DB, Shift>,
    c: &Cell,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
    paper: bool,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let colour = fill(c);
    root.draw(&Rectangle::new([(x0, y0), (x1, y1)], colour.filled()))?;
    root.draw(&Rectangle::new(
        [(x0, y0), (x1, y1)],
        RGBColor(90, 90, 90).stroke_width(1),
    ))?;
    let ink = ink(colour);
    let cx = (x0 + x1) / 2;
    let cy = (y0 + y1) / 2;
    let count = if c.complete {
        c.violations.to_string()
    } else {
        "incomplete".to_string()
    };
    root.draw(&Text::new(
        count,
        (cx, cy - 18),
        text(40, HPos::Center, VPos::Center).color(&ink),
    ))?;
    let share = 100.0 * c.violations as f64 / c.samples.max(1) as f64;
    root.draw(&Text::new(
        format!("{share:.1} % of samples"),
        (cx, cy + 22),
        text(20, HPos::Center, VPos::Center).color(&ink),
    ))?;
    root.draw(&Text::new(
        format!("min margin {:.2e} rad", c.min_margin),
        (cx, cy + 48),
        text(18, HPos::Center, VPos::Center).color(&ink),
    ))?;
    if paper {
        root.draw(&Rectangle::new(
            [(x0 + 3, y0 + 3), (x1 - 3, y1 - 3)],
            BLACK.stroke_width(7),
        ))?;
        root.draw(&Text::new(
            "paper's setting",
            (cx, y0 + 24),
            text(20, HPos::Center, VPos::Center).color(&ink),
        ))?;
    }
    Ok(())
}

/// Draws the panel of one start into the box `(x0, y0)`–`(x1, y1)` of `root`.
fn draw_panel<DB>(
    root: &DrawingArea<DB, Shift>,
    map: &FeasibilityMap,
    start: Start,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (left, top, bottom) = (x0 + 120, y0 + 60, y1 - 230);
    let right = x1 - 20;
    root.draw(&Text::new(
        start.label().to_string(),
        ((x0 + x1) / 2, y0 + 20),
        text(28, HPos::Center, VPos::Center),
    ))?;
    let cols = map.counts.len().max(1) as i32;
    let rows = map.cutoffs.len().max(1) as i32;
    let w = (right - left) / cols;
    let h = (bottom - top) / rows;
    // Highest cut-off at the top.
    for (ri, &cutoff) in map.cutoffs.iter().rev().enumerate() {
        let cy0 = top + ri as i32 * h;
        root.draw(&Text::new(
            format!("{cutoff} Hz"),
            (left - 12, cy0 + h / 2),
            text(22, HPos::Right, VPos::Center),
        ))?;
        for (ci, &counts) in map.counts.iter().enumerate() {
            let cx0 = left + ci as i32 * w;
            if let Some(c) = map.cell(start, counts, cutoff) {
                let paper = counts == map.paper_counts && cutoff == map.paper_cutoff;
                draw_cell(root, c, (cx0, cy0, cx0 + w, cy0 + h), paper)?;
            }
        }
    }
    for (ci, counts) in map.counts.iter().enumerate() {
        root.draw(&Text::new(
            format!("{}/{}", counts[0], counts[1]),
            (left + ci as i32 * w + w / 2, top + rows * h + 22),
            text(22, HPos::Center, VPos::Center),
        ))?;
    }
    root.draw(&Text::new(
        "encoder counts per revolution (pitch/yaw)",
        ((left + right) / 2, top + rows * h + 58),
        text(22, HPos::Center, VPos::Center),
    ))?;
    root.draw(&Text::new(
        "cut-off",
        (x0 + 8, top - 22),
        text(22, HPos::Left, VPos::Center),
    ))?;
    if let Some(i) = map.ideal(start) {
        let iy0 = top + rows * h + 90;
        let box_w = w.min(320);
        let ix0 = (left + right) / 2 - box_w / 2;
        draw_cell(root, i, (ix0, iy0, ix0 + box_w, iy0 + 120), false)?;
        root.draw(&Text::new(
            "ideal sensor (exact angles and rates):",
            (ix0 - 14, iy0 + 60),
            text(20, HPos::Right, VPos::Center),
        ))?;
    }
    Ok(())
}

fn draw_map<DB>(root: &DrawingArea<DB, Shift>, map: &FeasibilityMap) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (width, height) = (FIGURE_SIZE.0 as i32, FIGURE_SIZE.1 as i32);
    root.draw(&Text::new(
        format!(
            "Feasibility of {} for the {} control on {}: samples with ‖z1‖ ≥ c per sensor setting",
            map.constraint, map.controller, map.scenario
        ),
        (width / 2, 30),
        text(30, HPos::Center, VPos::Center),
    ))?;
    root.draw(&Text::new(
        "green: no violation; red: the share of violating samples (darker: more)",
        (width / 2, 68),
        text(20, HPos::Center, VPos::Center),
    ))?;
    let half = width / 2;
    for (k, start) in Start::ALL.into_iter().enumerate() {
        let x0 = k as i32 * half;
        draw_panel(
            root,
            map,
            start,
            (x0 + 10, 100, x0 + half - 10, height - 10),
        )?;
    }
    Ok(())
}

/// Writes `stem.png` and `stem.svg` of the map (each rendered in memory and written
/// atomically) and returns the PNG bytes.
pub fn render(map: &FeasibilityMap, stem: &Path) -> anyhow::Result<Vec<u8>> {
    let r = write_png_and_svg(stem, |root| draw_map(root, map), |root| draw_map(root, map))?;
    Ok(r.png_bytes)
}
