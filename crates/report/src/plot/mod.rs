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
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, bail};
use helictl_control::trace::{Sample, Trace};
use image::codecs::png::PngEncoder;
use image::{ColorType, ImageEncoder};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::atomic::write_atomic;

mod draw;
#[cfg(test)]
mod tests;

use draw::*;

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
/// The font family every figure's text is set in: the bundled DejaVu Sans, registered under
/// this name before a figure is drawn (by [`write_png_and_svg`] as by [`render`]).
pub const FONT_FAMILY: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");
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
/// The figure is rendered in memory and written with [`write_atomic`] (a temporary file in
/// the same directory, synced and renamed), so a failed render leaves no partial file behind.
pub fn render(spec: &FigureSpec, path: &Path) -> anyhow::Result<()> {
    let format = Format::of(path)?;
    let figure = Figure::build(spec)?;
    write_figure(&figure, format, path).map(drop)
}

/// The files of a figure written as PNG and SVG, and the PNG's bytes (for a report that
/// embeds it).
#[derive(Debug, Clone)]
pub struct Rendered {
    /// `stem.png`.
    pub png: PathBuf,
    /// `stem.svg`.
    pub svg: PathBuf,
    /// The PNG file's contents.
    pub png_bytes: Vec<u8>,
}

/// Draws `spec` to `stem.png` and `stem.svg`.
pub fn render_both(spec: &FigureSpec, stem: &Path) -> anyhow::Result<Rendered> {
    let figure = Figure::build(spec)?;
    let (png, svg) = (with_extension(stem, "png"), with_extension(stem, "svg"));
    let png_bytes = write_figure(&figure, Format::Png, &png)?;
    write_figure(&figure, Format::Svg, &svg)?;
    Ok(Rendered {
        png,
        svg,
        png_bytes,
    })
}

/// `stem.ext`, the extension added to the whole name (a stem may contain dots).
pub(crate) fn with_extension(stem: &Path, ext: &str) -> PathBuf {
    let mut name: OsString = stem.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

/// A PNG of [`FIGURE_SIZE`] drawn by `draw` on an RGB buffer in memory, encoded as plotters'
/// bitmap backend encodes the files it saves (image's PNG encoder, its defaults).
pub(crate) fn png_bytes<F>(draw: F) -> anyhow::Result<Vec<u8>>
where
    F: FnOnce(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
{
    ensure_font()?;
    let (w, h) = FIGURE_SIZE;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, FIGURE_SIZE).into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    let mut out = Vec::new();
    PngEncoder::new(&mut out).write_image(&rgb, w, h, ColorType::Rgb8)?;
    Ok(out)
}

/// An SVG of [`FIGURE_SIZE`] drawn by `draw`.
pub(crate) fn svg_text<F>(draw: F) -> anyhow::Result<String>
where
    F: FnOnce(&DrawingArea<SVGBackend, Shift>) -> anyhow::Result<()>,
{
    ensure_font()?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, FIGURE_SIZE).into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    Ok(text)
}

/// Writes `stem.png` and `stem.svg`, drawn by `draw_png` and `draw_svg` (the same drawing on
/// the two backends), each rendered in memory and written with [`write_atomic`].
pub fn write_png_and_svg<F, G>(stem: &Path, draw_png: F, draw_svg: G) -> anyhow::Result<Rendered>
where
    F: FnOnce(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
    G: FnOnce(&DrawingArea<SVGBackend, Shift>) -> anyhow::Result<()>,
{
    let (png, svg) = (with_extension(stem, "png"), with_extension(stem, "svg"));
    let png_bytes = png_bytes(draw_png).with_context(|| format!("drawing {}", png.display()))?;
    write_atomic(&png, &png_bytes)?;
    let text = svg_text(draw_svg).with_context(|| format!("drawing {}", svg.display()))?;
    write_atomic(&svg, text.as_bytes())?;
    Ok(Rendered {
        png,
        svg,
        png_bytes,
    })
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

/// Renders `figure` in memory and writes it to `path`; returns the file's bytes.
fn write_figure(figure: &Figure, format: Format, path: &Path) -> anyhow::Result<Vec<u8>> {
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
    let bytes = match format {
        Format::Png => png_bytes(|root| draw_figure(root, figure, true)),
        Format::Svg => svg_text(|root| draw_figure(root, figure, false)).map(String::into_bytes),
    }
    .with_context(|| format!("rendering figure `{}` to {}", figure.title, path.display()))?;
    write_atomic(path, &bytes)?;
    Ok(bytes)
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

/// The trace quantities the figures show.
mod fields {
    use super::Field;

    pub(super) const THETA: Field = |s| s.x[0];
    pub(super) const PSI: Field = |s| s.x[1];
    pub(super) const Z11: Field = |s| s.z1[0];
    pub(super) const Z12: Field = |s| s.z1[1];
    pub(super) const U1: Field = |s| s.u_cmd[0];
    pub(super) const U2: Field = |s| s.u_cmd[1];
    pub(super) const V1: Field = |s| s.v_app[0];
    pub(super) const V2: Field = |s| s.v_app[1];
    pub(super) const THETA_D: Field = |s| s.qd[0];
    pub(super) const PSI_D: Field = |s| s.qd[1];
}

impl Figure {
    /// The figure of `spec`: its layout's panels, finished, on the time range of every
    /// series.
    fn build(spec: &FigureSpec) -> anyhow::Result<Self> {
        let first = check_series(spec)?;
        let b = PanelBuilder {
            series: spec.series,
            first,
        };
        let (rows, cols, mut panels) = match spec.layout {
            Layout::Sim6 => (3, 2, b.sim6()),
            Layout::Exp4 => (2, 2, b.exp4()),
            Layout::Compare2 => (2, 1, b.compare2()),
        };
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

/// The first series of a figure, after checking that there is one and that no series is
/// empty.
fn check_series<'a>(spec: &FigureSpec<'a>) -> anyhow::Result<Series<'a>> {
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
    Ok(*first)
}

/// The panels of each layout.
impl PanelBuilder<'_> {
    /// A tracking panel: the angle `name` of every series and its reference, dashed.
    fn tracking(&self, letter: &str, name: &str, field: Field, reference: Field) -> Panel {
        let mut p = self.panel(
            format!("({letter}) tracking result of {name}"),
            format!("{name} (rad)"),
            &[(name, field)],
            false,
        );
        p.overlays
            .push(self.reference(&format!("{name}_d"), reference));
        p
    }

    /// An error panel: the errors of every series and the bound ±c, dashed.
    fn errors(&self, caption: &str, y_desc: &str, fields: &[(&str, Field)]) -> Panel {
        let mut p = self.panel(caption.to_string(), y_desc.to_string(), fields, false);
        p.overlays.extend(self.bounds());
        p
    }

    /// An error panel of both axes' errors z11 and z12 (see [`Self::errors`]).
    fn both_errors(&self, caption: &str) -> Panel {
        use fields::*;
        self.errors(caption, "z11, z12 (rad)", &[("z11", Z11), ("z12", Z12)])
    }

    /// A panel of both input voltages V_f and V_d of every series, drawn as held steps.
    fn voltages(&self, caption: &str) -> Panel {
        use fields::*;
        let fields = [("V_f", V1), ("V_d", V2)];
        self.panel(caption.into(), "V_f, V_d (V)".into(), &fields, true)
    }

    /// [`Layout::Sim6`] (Figs. 3–5): tracking, errors, commands and quantized inputs.
    fn sim6(&self) -> Vec<Panel> {
        use fields::*;
        vec![
            self.tracking("a", "θ", THETA, THETA_D),
            self.tracking("b", "ψ", PSI, PSI_D),
            self.errors("(c) tracking error z11", "z11 (rad)", &[("z11", Z11)]),
            self.errors("(d) tracking error z12", "z12 (rad)", &[("z12", Z12)]),
            Panel {
                clip_outliers: true,
                ..self.panel(
                    "(e) control inputs u1 and u2".into(),
                    "u (V)".into(),
                    &[("u1", U1), ("u2", U2)],
                    false,
                )
            },
            self.panel(
                "(f) quantized inputs Q(u1) and Q(u2)".into(),
                "Q(u) (V)".into(),
                &[("Q(u1)", V1), ("Q(u2)", V2)],
                true,
            ),
        ]
    }

    /// [`Layout::Exp4`] (Figs. 7–9): tracking, both errors and the input voltages.
    fn exp4(&self) -> Vec<Panel> {
        use fields::*;
        vec![
            self.tracking("a", "θ", THETA, THETA_D),
            self.tracking("b", "ψ", PSI, PSI_D),
            self.both_errors("(c) tracking errors z11 and z12"),
            self.voltages("(d) input voltages V_f and V_d"),
        ]
    }

    /// [`Layout::Compare2`] (Fig. 10): errors and input voltages compared.
    fn compare2(&self) -> Vec<Panel> {
        vec![
            self.both_errors("(a) comparison of errors z11 and z12"),
            self.voltages("(b) comparison of input voltages V_f and V_d"),
        ]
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
