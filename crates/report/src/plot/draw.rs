//! Drawing a built figure on a plotters backend: panels, axes, legends and ticks.

use super::*;

pub(super) fn font(px: u32) -> TextStyle<'static> {
    (FONT_FAMILY, px).into_font().color(&BLACK)
}

pub(super) fn draw_figure<DB>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
    segmented: bool,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let body = root
        .margin(10, 0, 0, 0)
        .titled(&figure.title, font(TITLE_PX))?;
    let body = body.margin(6, 12, 12, 16);
    let areas = body.split_evenly((figure.rows, figure.cols));
    for (area, panel) in areas.iter().zip(&figure.panels) {
        draw_panel(area, panel, figure.x_range, segmented)?;
    }
    Ok(())
}

/// Draws one panel. With `segmented`, solid lines are drawn one segment at a time: plotters
/// fills a thick polyline as one polygon, which leaves holes where a dense, zig-zagging line
/// (as min/max decimation makes) crosses itself, and loses one-sample spikes.
pub(super) fn draw_panel<DB>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    (x0, x1): (f64, f64),
    segmented: bool,
) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (y0, y1) = panel.y_range;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.caption, font(CAPTION_PX))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(60)
        .y_label_area_size(100)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let x_decimals = tick_decimals(x1 - x0);
    let y_decimals = tick_decimals(y1 - y0);
    let x_fmt = move |v: &f64| tick_label(*v, x_decimals);
    let y_fmt = move |v: &f64| tick_label(*v, y_decimals);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(panel.y_desc.as_str())
        .axis_desc_style(font(AXIS_DESC_PX))
        .label_style(font(TICK_PX))
        .x_labels(10)
        .y_labels(7)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .max_light_lines(1)
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(RGBColor(245, 245, 245))
        .axis_style(BLACK.stroke_width(1))
        .draw()?;

    for line in panel.lines.iter().chain(&panel.overlays) {
        let style = line.color.stroke_width(STROKE);
        let dashed = line.kind != Kind::Data;
        let points = line.points.iter().copied();
        let anno = if dashed {
            chart.draw_series(DashedLineSeries::new(points, DASH.0, DASH.1, style))?
        } else if segmented {
            chart.draw_series(
                line.points
                    .windows(2)
                    .map(|w| PathElement::new(vec![w[0], w[1]], style)),
            )?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        if let Some(label) = &line.label {
            anno.label(label.as_str()).legend(move |(x, y)| {
                let (a, b) = if dashed { (9, 13) } else { (22, 22) };
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (a, 0)], style)
                    + PathElement::new(vec![(b, 0), (22, 0)], style)
            });
        }
    }

    let legend_font = font(LEGEND_PX);
    let mut text_w = 0u32;
    let mut entries = 0u32;
    for label in panel
        .lines
        .iter()
        .chain(&panel.overlays)
        .filter_map(|l| l.label.as_deref())
    {
        text_w = text_w.max(area.estimate_text_size(label, &legend_font)?.0);
        entries += 1;
    }
    let (margin, key_w) = (10u32, 30u32);
    let legend_px = (
        text_w + key_w + 2 * margin,
        (f64::from(entries * LEGEND_PX) * 1.25) as u32 + 2 * margin,
    );
    let position = legend_position(
        panel,
        (x0, x1),
        chart.plotting_area().dim_in_pixel(),
        legend_px,
    );
    chart
        .configure_series_labels()
        .label_font(legend_font)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .position(position)
        .margin(margin)
        .legend_area_size(key_w)
        .draw()?;
    Ok(())
}

/// The legend spot (of the four corners and the edge middles) that hides the fewest
/// drawn points; ties go to the upper right, as in the paper.
pub(super) fn legend_position(
    panel: &Panel,
    (x0, x1): (f64, f64),
    plot_px: (u32, u32),
    legend_px: (u32, u32),
) -> SeriesLabelPosition {
    use SeriesLabelPosition::*;
    let (y0, y1) = panel.y_range;
    // Legend size as a fraction of the plot, with the few pixels plotters leaves at the edge.
    let fw = (f64::from(legend_px.0) + 10.0) / f64::from(plot_px.0.max(1));
    let fh = (f64::from(legend_px.1) + 10.0) / f64::from(plot_px.1.max(1));
    let candidates = [
        (UpperRight, (1.0 - fw, 1.0), (1.0 - fh, 1.0)),
        (UpperLeft, (0.0, fw), (1.0 - fh, 1.0)),
        (LowerRight, (1.0 - fw, 1.0), (0.0, fh)),
        (LowerLeft, (0.0, fw), (0.0, fh)),
        (
            UpperMiddle,
            (0.5 - fw / 2.0, 0.5 + fw / 2.0),
            (1.0 - fh, 1.0),
        ),
        (LowerMiddle, (0.5 - fw / 2.0, 0.5 + fw / 2.0), (0.0, fh)),
        (
            MiddleRight,
            (1.0 - fw, 1.0),
            (0.5 - fh / 2.0, 0.5 + fh / 2.0),
        ),
        (MiddleLeft, (0.0, fw), (0.5 - fh / 2.0, 0.5 + fh / 2.0)),
    ];
    let mut counts = [0usize; 8];
    for p in panel
        .lines
        .iter()
        .chain(&panel.overlays)
        .flat_map(|l| &l.points)
    {
        let fx = (p.0 - x0) / (x1 - x0);
        let fy = (p.1 - y0) / (y1 - y0);
        for (count, (_, xs, ys)) in counts.iter_mut().zip(&candidates) {
            if (xs.0..=xs.1).contains(&fx) && (ys.0..=ys.1).contains(&fy) {
                *count += 1;
            }
        }
    }
    let best = (0..candidates.len())
        .min_by_key(|&i| (counts[i], i))
        .unwrap_or(0);
    candidates[best].0.clone()
}

/// `v` with about four significant digits, in exponent form only when very large or small.
pub(super) fn short_number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e5).contains(&a) {
        return format!("{v:.3e}");
    }
    let decimals = if a == 0.0 {
        0
    } else {
        (3 - a.log10().floor() as i32).max(0) as usize
    };
    tick_label(v, decimals)
}

/// Decimals for tick labels of an axis spanning `span`: enough for the finest tick step
/// plotters picks; [`tick_label`] trims the zeros that are not needed.
pub(super) fn tick_decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 3;
    }
    (3.0 - span.log10().floor()).clamp(0.0, 12.0) as usize
}

/// `v` with `decimals` decimals, trailing zeros trimmed, and no "-0".
pub(super) fn tick_label(v: f64, decimals: usize) -> String {
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        let trimmed = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(trimmed);
    }
    if s == "-0" { "0".to_string() } else { s }
}
