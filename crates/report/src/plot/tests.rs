//! Tests of the figure model and its drawing.

use super::*;
use std::fs;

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

/// The one series of the tests that draw one: `a` labelled "proposed".
fn proposed(a: &Trace) -> [Series<'_>; 1] {
    [Series {
        label: "proposed",
        trace: a,
    }]
}

/// Renders the proposed series of a synthetic `n`-sample run as figure `title` in `layout`
/// to `path`.
fn render_proposed(n: usize, title: &str, layout: Layout, path: &Path) -> anyhow::Result<()> {
    let a = synthetic(n, 1.0);
    let series = proposed(&a);
    let spec = FigureSpec {
        title,
        layout,
        series: &series,
    };
    render(&spec, path)
}

/// The two series most tests draw: `a` labelled "proposed", `b` "PD".
fn proposed_and_pd<'a>(a: &'a Trace, b: &'a Trace) -> [Series<'a>; 2] {
    [
        Series {
            label: "proposed",
            trace: a,
        },
        Series {
            label: "PD",
            trace: b,
        },
    ]
}

#[test]
fn every_layout_renders_png_and_svg_with_two_series() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (synthetic(3000, 1.5), synthetic(2500, 0.5));
    let series = proposed_and_pd(&a, &b);
    for (layout, labels) in LAYOUTS {
        let spec = FigureSpec {
            title: "Fig. test",
            layout,
            series: &series,
        };
        let stem = dir.path().join(format!("{layout:?}"));
        let rendered = render_both(&spec, &stem).unwrap();
        let (png_path, svg_path) = (rendered.png.clone(), rendered.svg.clone());
        assert_eq!(
            fs::read(&png_path).unwrap(),
            rendered.png_bytes,
            "{layout:?}: the bytes returned are the file"
        );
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
    let path = dir.path().join("t.png");
    render_proposed(500, "Fig. 3 title θψ", Layout::Sim6, &path).unwrap();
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
    render_proposed(500, "", Layout::Sim6, &path).unwrap();
    let (_, _, buf, _) = decode_png(&path);
    let dark = buf[..(w as usize * rows * channels)]
        .chunks(channels)
        .filter(|px| px[..3].iter().all(|&c| c < 100))
        .count();
    assert_eq!(dark, 0);
}

/// The error of rendering a one-series figure to `name` in a fresh folder, with the files
/// that folder holds afterwards.
fn render_error(name: &str) -> (String, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let err = render_proposed(100, "x", Layout::Exp4, &dir.path().join(name)).unwrap_err();
    (format!("{err:#}"), only_final_files(dir.path()))
}

#[test]
fn unknown_extension_is_refused() {
    for name in ["fig.jpg", "fig"] {
        let (msg, files) = render_error(name);
        assert!(msg.contains(".png") && msg.contains(".svg"), "{msg}");
        if name == "fig.jpg" {
            assert!(msg.contains(".jpg"), "{msg}");
        }
        assert!(files.is_empty(), "{files:?}");
    }
}

#[test]
fn empty_trace_is_refused_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let a = synthetic(100, 1.0);
    let empty = Trace::default();
    let series = proposed_and_pd(&a, &empty);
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
    let (msg, _) = render_error("nope/fig.svg");
    assert!(msg.contains("does not exist"), "{msg}");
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
    let series = proposed(&a);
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
    let series = proposed(&b);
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

/// `cargo test --release -p helictl-report plot_timing -- --ignored --nocapture`
#[test]
#[ignore]
fn plot_timing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (synthetic(20_000, 1.5), synthetic(20_000, 0.5));
    let series = proposed_and_pd(&a, &b);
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
