//! Figures of recorded runs as PNG and SVG, laid out like the paper's Figs. 3–10.
//!
//! A [`FigureSpec`] names a [`Layout`] and the runs ([`Series`]) to overlay; [`render`] draws
//! it to one file, [`render_both`] to a PNG and an SVG. Text uses the bundled DejaVu Sans,
//! registered with plotters' `ab_glyph` backend, so no system font is needed.
//!
//! Lines are drawn from the trace columns of SPEC §8: `u_cmd` as the control inputs, `v_app`
//! (the quantized, applied voltage) as step lines. Long traces are decimated with min/max
//! bucketing so spikes survive; non-finite points are skipped.

use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, bail};
use helictl_sim::trace::{Sample, Trace};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// One run to overlay on a figure.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Name of the run in legends, e.g. `"proposed"` or `"PD"`.
    pub label: &'a str,
    /// The recorded run.
    pub trace: &'a Trace,
}

/// Which panels a figure has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Paper Figs. 3–5, 3 × 2 panels: (a) θ, (b) ψ, (c) z11 with ±c, (d) z12 with ±c,
    /// (e) u1 and u2 (`u_cmd`), (f) Q(u1) and Q(u2) (`v_app`).
    Sim6,
    /// Paper Figs. 7–9, 2 × 2 panels: (a) θ, (b) ψ, (c) z11 and z12 with ±c, (d) V_f and V_d
    /// (`v_app`).
    Exp4,
    /// Paper Fig. 10, 2 × 1 panels: (a) z11 and z12 of every series with ±c, (b) V_f and V_d
    /// of every series.
    Compare2,
}

/// A figure to draw.
#[derive(Debug, Clone, Copy)]
pub struct FigureSpec<'a> {
    /// Title across the top of the figure.
    pub title: &'a str,
    /// Panel arrangement.
    pub layout: Layout,
    /// Runs to overlay; the first also supplies the reference θ_d, ψ_d and the bound ±c (a
    /// later run's c is drawn as well where it differs).
    pub series: &'a [Series<'a>],
}

/// Figure size: pixels of the PNG, user units of the SVG.
pub const FIGURE_SIZE: (u32, u32) = (1800, 1350);
/// Most points drawn per line; longer lines are decimated.
pub const MAX_LINE_POINTS: usize = 4000;

/// File formats [`render`] can write, by extension.
const VALID_EXTENSIONS: &str = ".png, .svg";
pub(crate) const FONT_FAMILY: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
const TITLE_PX: u32 = 32;
const CAPTION_PX: u32 = 24;
const AXIS_DESC_PX: u32 = 22;
const TICK_PX: u32 = 18;
const LEGEND_PX: u32 = 18;
const STROKE: u32 = 2;
const DASH: (u32, u32) = (12, 7);
/// Values beyond this magnitude are treated like non-finite ones: they would make the axis
/// arithmetic overflow.
const MAX_MAGNITUDE: f64 = 1e300;
/// A bound more than this many times the largest data magnitude does not widen the y range
/// (e.g. an effectively unconstrained c); it is drawn clipped to the range instead.
const BOUND_RANGE_FACTOR: f64 = 10.0;

/// Series colours: (first channel, second channel) per series, from the tab20 pairs.
const PALETTE: [(RGBColor, RGBColor); 6] = [
    (RGBColor(31, 119, 180), RGBColor(120, 175, 225)),
    (RGBColor(214, 39, 40), RGBColor(245, 140, 130)),
    (RGBColor(44, 160, 44), RGBColor(130, 210, 120)),
    (RGBColor(148, 103, 189), RGBColor(200, 170, 225)),
    (RGBColor(255, 127, 14), RGBColor(255, 187, 120)),
    (RGBColor(140, 86, 75), RGBColor(196, 156, 148)),
];
const REFERENCE_COLOR: RGBColor = RGBColor(0, 0, 0);
const BOUND_COLOR: RGBColor = RGBColor(110, 110, 110);

/// Draws `spec` to `path`, as PNG or SVG according to its extension.
///
/// The figure is written to a temporary file in the same directory and renamed, so a failed
/// render leaves no partial file behind.
pub fn render(spec: &FigureSpec, path: &Path) -> anyhow::Result<()> {
    let format = Format::of(path)?;
    let figure = Figure::build(spec)?;
    write_figure(&figure, format, path)
}

/// Draws `spec` to `stem.png` and `stem.svg` and returns both paths (PNG first).
pub fn render_both(spec: &FigureSpec, stem: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    let figure = Figure::build(spec)?;
    let with_ext = |ext: &str| {
        let mut name: OsString = stem.as_os_str().to_owned();
        name.push(".");
        name.push(ext);
        PathBuf::from(name)
    };
    let (png, svg) = (with_ext("png"), with_ext("svg"));
    write_figure(&figure, Format::Png, &png)?;
    write_figure(&figure, Format::Svg, &svg)?;
    Ok((png, svg))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Png,
    Svg,
}

impl Format {
    fn of(path: &Path) -> anyhow::Result<Self> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            Some(other) => bail!(
                "cannot plot to {}: unknown extension `.{other}`; valid extensions: {VALID_EXTENSIONS}",
                path.display()
            ),
            None => bail!(
                "cannot plot to {}: no file extension; valid extensions: {VALID_EXTENSIONS}",
                path.display()
            ),
        }
    }

    fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// Registers the bundled font for [`FONT_FAMILY`] once per process; plotters' `ab_glyph`
/// backend has no fonts of its own and fails every text layout until one is registered.
pub(crate) fn ensure_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES)
                .map_err(|_| "the bundled font DejaVuSans.ttf could not be parsed".to_string())
        })
        .clone()
        .map_err(anyhow::Error::msg)
}

/// A temporary path next to `path`. It keeps the real extension because the PNG encoder picks
/// the format from it.
fn temp_path(path: &Path, format: Format) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = format!(
        ".{name}.{}-{n}.tmp.{}",
        std::process::id(),
        format.extension()
    );
    path.with_file_name(tmp)
}

fn write_figure(figure: &Figure, format: Format, path: &Path) -> anyhow::Result<()> {
    ensure_font()?;
    if path.file_name().is_none() {
        bail!("cannot plot to {}: not a file path", path.display());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "cannot plot to {}: directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    let tmp = temp_path(path, format);
    let drawn = match format {
        Format::Png => draw_png(figure, &tmp),
        Format::Svg => draw_svg(figure, &tmp),
    }
    .with_context(|| format!("rendering figure `{}` to {}", figure.title, path.display()));
    let result = drawn.and_then(|()| {
        fs::rename(&tmp, path)
            .with_context(|| format!("moving {} to {}", tmp.display(), path.display()))
    });
    if result.is_err() {
        // The PNG backend saves what it has when dropped; never leave that behind.
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn draw_png(figure: &Figure, tmp: &Path) -> anyhow::Result<()> {
    let root = BitMapBackend::new(tmp, FIGURE_SIZE).into_drawing_area();
    draw_figure(&root, figure, true)?;
    root.present()?;
    Ok(())
}

fn draw_svg(figure: &Figure, tmp: &Path) -> anyhow::Result<()> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, FIGURE_SIZE).into_drawing_area();
        draw_figure(&root, figure, false)?;
        root.present()?;
    }
    fs::write(tmp, text).with_context(|| format!("writing {}", tmp.display()))
}

/// What a line shows; references and bounds are drawn dashed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Data,
    Reference,
    Bound,
}

/// One drawn line of a panel.
#[derive(Debug, Clone)]
struct Line {
    /// Legend entry; `None` for the second half of a ±c pair.
    label: Option<String>,
    color: RGBColor,
    kind: Kind,
    /// Finite, decimated points.
    points: Vec<(f64, f64)>,
}

#[derive(Debug, Clone)]
struct Panel {
    caption: String,
    y_desc: String,
    /// Data lines, drawn first; they set the y range.
    lines: Vec<Line>,
    /// Reference and bound lines, drawn dashed on top of the data.
    overlays: Vec<Line>,
    y_range: (f64, f64),
    /// Whether a few extreme values (e.g. the initial peak of u_cmd) may be clipped so that
    /// they do not flatten the rest of the panel; the caption then gives the full range.
    clip_outliers: bool,
}

#[derive(Debug, Clone)]
struct Figure {
    title: String,
    rows: usize,
    cols: usize,
    x_range: (f64, f64),
    panels: Vec<Panel>,
}

/// Which trace quantity a line shows.
type Field = fn(&Sample) -> f64;

impl Figure {
    fn build(spec: &FigureSpec) -> anyhow::Result<Self> {
        let Some(first) = spec.series.first() else {
            bail!(
                "figure `{}` has no series to plot; give at least one run",
                spec.title
            );
        };
        for s in spec.series {
            if s.trace.samples.is_empty() {
                bail!(
                    "figure `{}`: series `{}` has an empty trace (no samples), nothing to plot",
                    spec.title,
                    s.label
                );
            }
        }
        let theta: Field = |s| s.x[0];
        let psi: Field = |s| s.x[1];
        let z11: Field = |s| s.z1[0];
        let z12: Field = |s| s.z1[1];
        let u1: Field = |s| s.u_cmd[0];
        let u2: Field = |s| s.u_cmd[1];
        let v1: Field = |s| s.v_app[0];
        let v2: Field = |s| s.v_app[1];
        let theta_d: Field = |s| s.qd[0];
        let psi_d: Field = |s| s.qd[1];

        let b = PanelBuilder {
            series: spec.series,
            first: *first,
        };
        let tracking = |letter: &str, name: &str, field: Field, reference: Field| {
            let mut p = b.panel(
                format!("({letter}) tracking result of {name}"),
                format!("{name} (rad)"),
                &[(name, field)],
                false,
            );
            p.overlays
                .push(b.reference(&format!("{name}_d"), reference));
            p
        };
        let errors = |caption: String, y_desc: &str, fields: &[(&str, Field)]| {
            let mut p = b.panel(caption, y_desc.to_string(), fields, false);
            p.overlays.extend(b.bounds());
            p
        };

        let (rows, cols, panels) = match spec.layout {
            Layout::Sim6 => (
                3,
                2,
                vec![
                    tracking("a", "θ", theta, theta_d),
                    tracking("b", "ψ", psi, psi_d),
                    errors(
                        "(c) tracking error z11".into(),
                        "z11 (rad)",
                        &[("z11", z11)],
                    ),
                    errors(
                        "(d) tracking error z12".into(),
                        "z12 (rad)",
                        &[("z12", z12)],
                    ),
                    Panel {
                        clip_outliers: true,
                        ..b.panel(
                            "(e) control inputs u1 and u2".into(),
                            "u (V)".into(),
                            &[("u1", u1), ("u2", u2)],
                            false,
                        )
                    },
                    b.panel(
                        "(f) quantized inputs Q(u1) and Q(u2)".into(),
                        "Q(u) (V)".into(),
                        &[("Q(u1)", v1), ("Q(u2)", v2)],
                        true,
                    ),
                ],
            ),
            Layout::Exp4 => (
                2,
                2,
                vec![
                    tracking("a", "θ", theta, theta_d),
                    tracking("b", "ψ", psi, psi_d),
                    errors(
                        "(c) tracking errors z11 and z12".into(),
                        "z11, z12 (rad)",
                        &[("z11", z11), ("z12", z12)],
                    ),
                    b.panel(
                        "(d) input voltages V_f and V_d".into(),
                        "V_f, V_d (V)".into(),
                        &[("V_f", v1), ("V_d", v2)],
                        true,
                    ),
                ],
            ),
            Layout::Compare2 => (
                2,
                1,
                vec![
                    errors(
                        "(a) comparison of errors z11 and z12".into(),
                        "z11, z12 (rad)",
                        &[("z11", z11), ("z12", z12)],
                    ),
                    b.panel(
                        "(b) comparison of input voltages V_f and V_d".into(),
                        "V_f, V_d (V)".into(),
                        &[("V_f", v1), ("V_d", v2)],
                        true,
                    ),
                ],
            ),
        };

        let mut panels = panels;
        for p in &mut panels {
            p.finish();
        }
        let t = spec
            .series
            .iter()
            .flat_map(|s| s.trace.samples.iter().map(|x| x.t))
            .filter(|t| t.is_finite() && t.abs() <= MAX_MAGNITUDE);
        let x_range = padded_range(t, 0.0);
        Ok(Figure {
            title: spec.title.to_string(),
            rows,
            cols,
            x_range,
            panels,
        })
    }
}

struct PanelBuilder<'a> {
    series: &'a [Series<'a>],
    first: Series<'a>,
}

impl PanelBuilder<'_> {
    /// One line per (series, field); the i-th field of a series gets the series' i-th shade.
    fn panel(
        &self,
        caption: String,
        y_desc: String,
        fields: &[(&str, Field)],
        step: bool,
    ) -> Panel {
        let mut lines = Vec::new();
        for (i, s) in self.series.iter().enumerate() {
            let (main, second) = PALETTE[i % PALETTE.len()];
            for (j, (name, field)) in fields.iter().enumerate() {
                lines.push(Line {
                    label: Some(format!("{} {name}", s.label)),
                    color: if j == 0 { main } else { second },
                    kind: Kind::Data,
                    points: line_points(s.trace, *field, step),
                });
            }
        }
        Panel {
            caption,
            y_desc,
            lines,
            overlays: Vec::new(),
            y_range: (0.0, 1.0),
            clip_outliers: false,
        }
    }

    fn reference(&self, label: &str, field: Field) -> Line {
        Line {
            label: Some(label.to_string()),
            color: REFERENCE_COLOR,
            kind: Kind::Reference,
            points: line_points(self.first.trace, field, false),
        }
    }

    /// ±c of the first series, plus that of any later series whose c differs.
    fn bounds(&self) -> Vec<Line> {
        let mut drawn: Vec<&Trace> = Vec::new();
        let mut out = Vec::new();
        for (i, s) in self.series.iter().enumerate() {
            if drawn.iter().any(|d| same_bound(d, s.trace)) {
                continue;
            }
            drawn.push(s.trace);
            let upper = line_points(s.trace, |x| x.c, false);
            if upper.is_empty() {
                continue;
            }
            let lower = upper.iter().map(|&(t, c)| (t, -c)).collect();
            let (label, color) = if i == 0 {
                ("±c".to_string(), BOUND_COLOR)
            } else {
                (format!("±c ({})", s.label), PALETTE[i % PALETTE.len()].1)
            };
            out.push(Line {
                label: Some(label),
                color,
                kind: Kind::Bound,
                points: upper,
            });
            out.push(Line {
                label: None,
                color,
                kind: Kind::Bound,
                points: lower,
            });
        }
        out
    }
}

fn same_bound(a: &Trace, b: &Trace) -> bool {
    a.samples.len() == b.samples.len()
        && a.samples
            .iter()
            .zip(&b.samples)
            .all(|(x, y)| x.c.to_bits() == y.c.to_bits() && x.t.to_bits() == y.t.to_bits())
}

impl Panel {
    /// Sets the y range from the data (5 % margin) and clips overlays that lie far outside;
    /// a panel with `clip_outliers` is instead clipped to the bulk of its data when a few
    /// values lie far outside it (see [`outlier_window`]).
    fn finish(&mut self) {
        let window = if self.clip_outliers {
            outlier_window(&self.lines)
        } else {
            None
        };
        if let Some(((lo, hi), (min, max))) = window {
            self.y_range = padded_range([lo, hi].into_iter(), 0.05);
            let (lo, hi) = self.y_range;
            for l in self.lines.iter_mut().chain(&mut self.overlays) {
                for p in &mut l.points {
                    p.1 = p.1.clamp(lo, hi);
                }
            }
            let unit = self
                .y_desc
                .rsplit_once('(')
                .map(|(_, u)| format!(" {}", u.trim_end_matches(')')))
                .unwrap_or_default();
            self.caption.push_str(&format!(
                " (clipped; the data span {} to {}{unit})",
                short_number(min),
                short_number(max)
            ));
            return;
        }
        let magnitude = |lines: &[Line], kind: Kind| {
            lines
                .iter()
                .filter(|l| l.kind == kind)
                .flat_map(|l| l.points.iter().map(|p| p.1.abs()))
                .fold(0.0f64, f64::max)
        };
        let data_mag = magnitude(&self.lines, Kind::Data);
        let bound_mag = magnitude(&self.overlays, Kind::Bound);
        // The reference always counts; a bound only if it is of the data's order of magnitude.
        let with_bounds = data_mag == 0.0 || bound_mag <= BOUND_RANGE_FACTOR * data_mag;
        let y = self
            .lines
            .iter()
            .chain(
                self.overlays
                    .iter()
                    .filter(|l| with_bounds || l.kind != Kind::Bound),
            )
            .flat_map(|l| l.points.iter().map(|p| p.1));
        self.y_range = padded_range(y, 0.05);
        let (lo, hi) = self.y_range;
        for l in &mut self.overlays {
            for p in &mut l.points {
                p.1 = p.1.clamp(lo, hi);
            }
        }
    }
}

/// The window a panel with outliers is clipped to, and the full data range, or `None` if
/// nothing lies far outside the bulk of the data.
///
/// The bulk is the 2nd–98th percentile of the drawn points; a value counts as far outside
/// when it is more than one bulk span beyond it.
fn outlier_window(lines: &[Line]) -> Option<((f64, f64), (f64, f64))> {
    let mut v: Vec<f64> = lines
        .iter()
        .filter(|l| l.kind == Kind::Data)
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .collect();
    if v.len() < 50 {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let (q_lo, q_hi) = (v[n * 2 / 100], v[n * 98 / 100]);
    let span = q_hi - q_lo;
    if span.is_nan() || span <= 0.0 {
        return None;
    }
    let (min, max) = (v[0], v[n - 1]);
    let window = ((q_lo - span).max(min), (q_hi + span).min(max));
    if min < window.0 || max > window.1 {
        Some((window, (min, max)))
    } else {
        None
    }
}

/// Range of the finite values `v`, widened by `margin` × span on both sides; a constant
/// series gets a symmetric pad so the axis is never empty, no values give [0, 1].
fn padded_range(v: impl Iterator<Item = f64>, margin: f64) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let scale = lo.abs().max(hi.abs());
    if span <= scale * 1e-9 {
        let pad = if scale > 0.0 { scale * 0.05 } else { 1.0 };
        return (lo - pad, hi + pad);
    }
    (lo - margin * span, hi + margin * span)
}

/// The points `(t, field)` of a trace with non-finite (or absurdly large) values skipped,
/// as a step line (value held until the next sample) if `step`, decimated to
/// [`MAX_LINE_POINTS`].
fn line_points(trace: &Trace, field: Field, step: bool) -> Vec<(f64, f64)> {
    let ok = |v: f64| v.is_finite() && v.abs() <= MAX_MAGNITUDE;
    let finite: Vec<(f64, f64)> = trace
        .samples
        .iter()
        .map(|s| (s.t, field(s)))
        .filter(|&(t, y)| ok(t) && ok(y))
        .collect();
    let points = if step {
        let mut out = Vec::with_capacity(2 * finite.len());
        for (k, &(t, y)) in finite.iter().enumerate() {
            out.push((t, y));
            if let Some(&(t_next, _)) = finite.get(k + 1) {
                out.push((t_next, y));
            }
        }
        out
    } else {
        finite
    };
    decimate(points, MAX_LINE_POINTS)
}

/// Min/max bucketing: keeps the first and last points and, of each of `(max_points − 2) / 2`
/// equal index buckets in between, the lowest and the highest point in their time order, so
/// the drawn envelope (and every spike) is that of the full line.
fn decimate(points: Vec<(f64, f64)>, max_points: usize) -> Vec<(f64, f64)> {
    let n = points.len();
    if n <= max_points.max(4) {
        return points;
    }
    let inner = &points[1..n - 1];
    let buckets = ((max_points.max(4) - 2) / 2).max(1);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    out.push(points[0]);
    for b in 0..buckets {
        let chunk = &inner[b * inner.len() / buckets..(b + 1) * inner.len() / buckets];
        if chunk.is_empty() {
            continue;
        }
        let (mut imin, mut imax) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[imin].1 {
                imin = i;
            }
            if p.1 > chunk[imax].1 {
                imax = i;
            }
        }
        let (a, c) = (imin.min(imax), imin.max(imax));
        out.push(chunk[a]);
        if c != a {
            out.push(chunk[c]);
        }
    }
    out.push(points[n - 1]);
    out
}

fn font(px: u32) -> TextStyle<'static> {
    (FONT_FAMILY, px).into_font().color(&BLACK)
}

fn draw_figure<DB>(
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
fn draw_panel<DB>(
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
fn legend_position(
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
fn short_number(v: f64) -> String {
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
fn tick_decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 3;
    }
    (3.0 - span.log10().floor()).clamp(0.0, 12.0) as usize
}

/// `v` with `decimals` decimals, trailing zeros trimmed, and no "-0".
fn tick_label(v: f64, decimals: usize) -> String {
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        let trimmed = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(trimmed);
    }
    if s == "-0" { "0".to_string() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plausible run of `n` samples: sinusoidal references, decaying errors with a spike,
    /// quantized inputs. `gain` separates the two runs of a figure.
    fn synthetic(n: usize, gain: f64) -> Trace {
        let ts = 0.01;
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * ts;
                let qd = [0.3 * (0.5 * t).sin(), 0.5 * (0.3 * t).cos()];
                let decay = (-gain * t).exp();
                let z1 = [
                    0.2 * decay * (3.0 * t).cos(),
                    -0.15 * decay * (2.0 * t).sin(),
                ];
                let u_cmd = [
                    8.0 + 4.0 * decay * (5.0 * t).sin(),
                    1.5 * (0.3 * t).sin() + 2.0 * decay,
                ];
                let q = |u: f64| (u / 0.5).round() * 0.5;
                Sample {
                    t,
                    x: [qd[0] + z1[0], qd[1] + z1[1], 0.0, 0.0],
                    qd,
                    z1,
                    c: 0.05 + 0.4 * (-0.8 * t).exp(),
                    u_cmd,
                    v_app: [q(u_cmd[0]), q(u_cmd[1])],
                    theta_hat_norm: 0.0,
                    delta_hat: 0.0,
                }
            })
            .collect();
        Trace {
            sample_period: ts,
            samples,
        }
    }

    fn decode_png(path: &Path) -> (u32, u32, Vec<u8>, png::ColorType) {
        let decoder = png::Decoder::new(fs::File::open(path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf, info.color_type)
    }

    fn only_final_files(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    const LAYOUTS: [(Layout, &[&str]); 3] = [
        (
            Layout::Sim6,
            &[
                "proposed θ",
                "PD θ",
                "θ_d",
                "ψ_d",
                "proposed z11",
                "PD z12",
                "±c",
                "proposed u1",
                "PD u2",
                "PD Q(u1)",
                "proposed Q(u2)",
                "(a) tracking result of θ",
                "(f) quantized inputs",
                "t (s)",
                "θ (rad)",
            ],
        ),
        (
            Layout::Exp4,
            &[
                "proposed ψ",
                "PD ψ",
                "ψ_d",
                "PD z11",
                "proposed z12",
                "±c",
                "proposed V_f",
                "PD V_d",
                "(d) input voltages",
                "V_f, V_d (V)",
            ],
        ),
        (
            Layout::Compare2,
            &[
                "proposed z11",
                "PD z12",
                "±c",
                "proposed V_d",
                "PD V_f",
                "(a) comparison of errors",
                "(b) comparison of input voltages",
            ],
        ),
    ];

    #[test]
    fn every_layout_renders_png_and_svg_with_two_series() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (synthetic(3000, 1.5), synthetic(2500, 0.5));
        let series = [
            Series {
                label: "proposed",
                trace: &a,
            },
            Series {
                label: "PD",
                trace: &b,
            },
        ];
        for (layout, labels) in LAYOUTS {
            let spec = FigureSpec {
                title: "Fig. test",
                layout,
                series: &series,
            };
            let stem = dir.path().join(format!("{layout:?}"));
            let (png_path, svg_path) = render_both(&spec, &stem).unwrap();
            let (w, h, _, _) = decode_png(&png_path);
            assert_eq!((w, h), FIGURE_SIZE, "{layout:?}");
            let svg = fs::read_to_string(&svg_path).unwrap();
            assert!(svg.contains("<svg"), "{layout:?}");
            for label in labels {
                assert!(svg.contains(label), "{layout:?}: no `{label}` in the SVG");
            }
        }
        assert_eq!(
            only_final_files(dir.path()),
            [
                "Compare2.png",
                "Compare2.svg",
                "Exp4.png",
                "Exp4.svg",
                "Sim6.png",
                "Sim6.svg"
            ]
        );
    }

    #[test]
    fn title_text_is_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let a = synthetic(500, 1.0);
        let series = [Series {
            label: "proposed",
            trace: &a,
        }];
        let spec = FigureSpec {
            title: "Fig. 3 title θψ",
            layout: Layout::Sim6,
            series: &series,
        };
        let path = dir.path().join("t.png");
        render(&spec, &path).unwrap();
        let (w, _, buf, color) = decode_png(&path);
        let channels = match color {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => panic!("unexpected PNG colour type {other:?}"),
        };
        // Rows above the panels hold only the title: count its dark pixels.
        let rows = 40;
        let dark = buf[..(w as usize * rows * channels)]
            .chunks(channels)
            .filter(|px| px[..3].iter().all(|&c| c < 100))
            .count();
        assert!(dark > 200, "title area is blank ({dark} dark pixels)");
        // and the text is centred, not clipped to the left edge
        let mid_dark = (0..rows)
            .flat_map(|r| {
                let start = (r * w as usize + w as usize / 2 - 300) * channels;
                buf[start..start + 600 * channels].chunks(channels)
            })
            .filter(|px| px[..3].iter().all(|&c| c < 100))
            .count();
        assert!(mid_dark > 200, "{mid_dark}");

        // Without a title the same rows stay white, so the dark pixels above were text.
        render(&FigureSpec { title: "", ..spec }, &path).unwrap();
        let (_, _, buf, _) = decode_png(&path);
        let dark = buf[..(w as usize * rows * channels)]
            .chunks(channels)
            .filter(|px| px[..3].iter().all(|&c| c < 100))
            .count();
        assert_eq!(dark, 0);
    }

    #[test]
    fn unknown_extension_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = synthetic(100, 1.0);
        let series = [Series {
            label: "proposed",
            trace: &a,
        }];
        let spec = FigureSpec {
            title: "x",
            layout: Layout::Exp4,
            series: &series,
        };
        for name in ["fig.jpg", "fig"] {
            let err = render(&spec, &dir.path().join(name)).unwrap_err();
            let msg = format!("{err:#}");
            assert!(msg.contains(".png") && msg.contains(".svg"), "{msg}");
            if name == "fig.jpg" {
                assert!(msg.contains(".jpg"), "{msg}");
            }
        }
        assert!(only_final_files(dir.path()).is_empty());
    }

    #[test]
    fn empty_trace_is_refused_and_nothing_written() {
        let dir = tempfile::tempdir().unwrap();
        let a = synthetic(100, 1.0);
        let empty = Trace::default();
        let series = [
            Series {
                label: "proposed",
                trace: &a,
            },
            Series {
                label: "PD",
                trace: &empty,
            },
        ];
        let spec = FigureSpec {
            title: "x",
            layout: Layout::Sim6,
            series: &series,
        };
        let err = render_both(&spec, &dir.path().join("fig")).unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("`PD`") && msg.contains("empty"), "{msg}");
        let err = render(
            &FigureSpec {
                series: &[],
                ..spec
            },
            &dir.path().join("fig.png"),
        )
        .unwrap_err();
        assert!(format!("{err:#}").contains("no series"), "{err:#}");
        assert!(only_final_files(dir.path()).is_empty());
    }

    #[test]
    fn missing_directory_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let a = synthetic(100, 1.0);
        let series = [Series {
            label: "proposed",
            trace: &a,
        }];
        let spec = FigureSpec {
            title: "x",
            layout: Layout::Exp4,
            series: &series,
        };
        let err = render(&spec, &dir.path().join("nope/fig.svg")).unwrap_err();
        assert!(format!("{err:#}").contains("does not exist"), "{err:#}");
    }

    #[test]
    fn flat_and_non_finite_data_render() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = synthetic(400, 1.0);
        for (k, s) in a.samples.iter_mut().enumerate() {
            s.x[0] = 0.25; // flat θ
            s.u_cmd = [0.0, 0.0]; // flat zero input
            if k % 7 == 0 {
                s.z1[0] = f64::NAN;
                s.v_app[1] = f64::INFINITY;
            }
            s.c = f64::INFINITY; // unconstrained: no bound line
        }
        let mut b = synthetic(400, 1.0);
        for s in &mut b.samples {
            s.z1 = [f64::NAN; 2];
            s.c = 1e6; // huge bound: must not swamp the y range
        }
        let single = Trace {
            sample_period: 0.0,
            samples: vec![a.samples[1]],
        };
        let series = [
            Series {
                label: "flat",
                trace: &a,
            },
            Series {
                label: "nan",
                trace: &b,
            },
            Series {
                label: "one",
                trace: &single,
            },
        ];
        for layout in [Layout::Sim6, Layout::Exp4, Layout::Compare2] {
            let spec = FigureSpec {
                title: "edge cases",
                layout,
                series: &series,
            };
            render_both(&spec, &dir.path().join(format!("{layout:?}"))).unwrap();
            let fig = Figure::build(&spec).unwrap();
            for p in &fig.panels {
                let (lo, hi) = p.y_range;
                assert!(lo.is_finite() && hi.is_finite() && lo < hi, "{p:?}");
                assert!(hi < 1e3, "bound swamped the range of {}", p.caption);
            }
        }
    }

    #[test]
    fn an_initial_peak_of_u_is_clipped_and_reported() {
        let mut a = synthetic(2000, 1.0);
        for s in &mut a.samples[..20] {
            s.u_cmd = [4000.0, -1500.0];
        }
        let series = [Series {
            label: "proposed",
            trace: &a,
        }];
        let spec = FigureSpec {
            title: "x",
            layout: Layout::Sim6,
            series: &series,
        };
        let fig = Figure::build(&spec).unwrap();
        let u = &fig.panels[4];
        assert!(
            u.y_range.1 < 100.0 && u.y_range.0 > -100.0,
            "{:?}",
            u.y_range
        );
        assert!(
            u.caption.contains("clipped") && u.caption.contains("4000 V"),
            "{}",
            u.caption
        );
        let (lo, hi) = u.y_range;
        assert!(
            u.lines
                .iter()
                .flat_map(|l| &l.points)
                .all(|p| p.1 >= lo && p.1 <= hi)
        );
        // Without a peak nothing is clipped.
        let b = synthetic(2000, 1.0);
        let series = [Series {
            label: "proposed",
            trace: &b,
        }];
        let fig = Figure::build(&FigureSpec {
            series: &series,
            ..spec
        })
        .unwrap();
        assert!(!fig.panels[4].caption.contains("clipped"));
    }

    #[test]
    fn decimation_keeps_spikes_and_bounds_points() {
        let mut pts: Vec<(f64, f64)> = (0..20_000).map(|k| (k as f64, 0.0)).collect();
        pts[12_345].1 = 7.0;
        pts[777].1 = -3.0;
        let out = decimate(pts, MAX_LINE_POINTS);
        assert!(out.len() <= MAX_LINE_POINTS);
        assert!(out.contains(&(12_345.0, 7.0)));
        assert!(out.contains(&(777.0, -3.0)));
        assert_eq!(out.first(), Some(&(0.0, 0.0)));
        assert_eq!(out.last(), Some(&(19_999.0, 0.0)));
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "time order kept");
        let short: Vec<(f64, f64)> = (0..10).map(|k| (k as f64, k as f64)).collect();
        assert_eq!(decimate(short.clone(), MAX_LINE_POINTS), short);
    }

    #[test]
    fn step_lines_hold_values() {
        let tr = synthetic(5, 1.0);
        let pts = line_points(&tr, |s| s.v_app[0], true);
        assert_eq!(pts.len(), 9);
        assert_eq!(pts[1].0, tr.samples[1].t);
        assert_eq!(pts[1].1, tr.samples[0].v_app[0]);
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short_number(-5.35), "-5.35");
        assert_eq!(short_number(710.0), "710");
        assert_eq!(short_number(4632.123), "4632");
        assert_eq!(short_number(0.0), "0");
        assert_eq!(short_number(1.5e9), "1.500e9");
        assert_eq!(short_number(0.001234), "1.234e-3");
    }

    #[test]
    fn padded_range_guards() {
        assert_eq!(padded_range([].into_iter(), 0.05), (0.0, 1.0));
        assert_eq!(padded_range([0.0, 0.0].into_iter(), 0.05), (-1.0, 1.0));
        let (lo, hi) = padded_range([2.0].into_iter(), 0.05);
        assert!(lo < 2.0 && hi > 2.0);
        let (lo, hi) = padded_range([0.0, 10.0].into_iter(), 0.05);
        assert_eq!((lo, hi), (-0.5, 10.5));
    }

    /// `cargo test --release -p helictl plot_timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn plot_timing() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (synthetic(20_000, 1.5), synthetic(20_000, 0.5));
        let series = [
            Series {
                label: "proposed",
                trace: &a,
            },
            Series {
                label: "PD",
                trace: &b,
            },
        ];
        for layout in [Layout::Sim6, Layout::Exp4, Layout::Compare2] {
            let spec = FigureSpec {
                title: "timing",
                layout,
                series: &series,
            };
            for ext in ["png", "svg"] {
                let path = dir.path().join(format!("{layout:?}.{ext}"));
                render(&spec, &path).unwrap();
                let n = 10;
                let start = std::time::Instant::now();
                for _ in 0..n {
                    render(&spec, &path).unwrap();
                }
                let per = start.elapsed().as_secs_f64() / n as f64;
                let size = fs::metadata(&path).unwrap().len();
                println!("{layout:?} {ext}: {:.3} s per figure, {size} bytes", per);
            }
        }
    }
}
