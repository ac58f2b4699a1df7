//! The readings figure: per claim, the fraction of readings in which it holds with its 95 %
//! Wilson interval as a bar with error bars, and today's verdict marked above the bar (a
//! green disc: holds today; a red cross: does not).

use std::path::Path;

use helictl_report::plot::{FONT_FAMILY, write_png_and_svg};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::output::ClaimSummary;

/// Colour of the bars.
const BAR: RGBColor = RGBColor(110, 150, 200);
/// Colour of "holds today".
const HOLDS: RGBColor = RGBColor(40, 150, 60);
/// Colour of "does not hold today".
const FAILS: RGBColor = RGBColor(200, 40, 40);

fn draw<DB>(
    root: &DrawingArea<DB, Shift>,
    claims: &[ClaimSummary],
    count: u64,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let n = claims.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("How often each claim holds over {count} readings of the paper (95 % Wilson intervals)"),
            (FONT_FAMILY, 32),
        )
        .margin(30)
        .x_label_area_size(70)
        .y_label_area_size(90)
        .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..1.12)?;
    let ids: Vec<String> = claims.iter().map(|c| c.id.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                ids.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_labels(6)
        .y_label_formatter(&|y| format!("{y:.1}"))
        .x_desc("claim (● holds today, ✕ does not)")
        .y_desc("fraction of readings in which it holds")
        .label_style((FONT_FAMILY, 22))
        .axis_desc_style((FONT_FAMILY, 24))
        .draw()?;
    for (i, c) in claims.iter().enumerate() {
        let x = i as f64;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.35, 0.0), (x + 0.35, c.hold_fraction)],
            BAR.filled(),
        )))?;
        let (lo, hi) = (c.interval[0], c.interval[1]);
        let whisker = BLACK.stroke_width(2);
        chart.draw_series([
            PathElement::new(vec![(x, lo), (x, hi)], whisker),
            PathElement::new(vec![(x - 0.12, lo), (x + 0.12, lo)], whisker),
            PathElement::new(vec![(x - 0.12, hi), (x + 0.12, hi)], whisker),
        ])?;
        let y = 1.06;
        if c.today {
            chart.draw_series(std::iter::once(Circle::new((x, y), 9, HOLDS.filled())))?;
        } else {
            chart.draw_series(std::iter::once(Cross::new(
                (x, y),
                9,
                FAILS.stroke_width(3),
            )))?;
        }
    }
    Ok(())
}

/// Writes `stem.png` and `stem.svg` and returns the PNG bytes.
pub fn render(claims: &[ClaimSummary], stem: &Path) -> anyhow::Result<Vec<u8>> {
    let count = claims.first().map_or(0, |c| c.readings);
    let r = write_png_and_svg(
        stem,
        |root| draw(root, claims, count),
        |root| draw(root, claims, count),
    )?;
    Ok(r.png_bytes)
}
