//! `helictl plot`: overlays recorded `trace.csv` files in one of the paper's figure layouts.
//!
//! Every trace is read before anything is drawn, so a missing column or a bad number in any
//! of them is reported (exit code 2) and no output file is created.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use helictl_control::trace::Trace;
use helictl_report::plot::{FigureSpec, Layout, Series, render};

use crate::errors::{CliResult, failed, input};
use crate::output::ensure_dir;

/// Arguments of `helictl plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
    /// Trace files to overlay (trace.csv or trace.parquet, told apart by their content); the
    /// first also supplies the reference and the bound ±c.
    #[arg(required = true, value_name = "TRACE.csv")]
    pub traces: Vec<PathBuf>,
    /// Output file: .png or .svg.
    #[arg(long, default_value = "plot.png")]
    pub out: PathBuf,
    /// Panels: sim6 (Figs. 3–5), exp4 (Figs. 7–9) or compare2 (Fig. 10).
    #[arg(long, value_enum, default_value_t = LayoutArg::Sim6)]
    pub layout: LayoutArg,
    /// Legend name of each trace, in order (default: the name of the trace's folder, e.g.
    /// out/x/proposed/trace.csv → proposed).
    #[arg(long = "label", value_name = "NAME")]
    pub labels: Vec<String>,
    /// Title over the figure (default: the labels).
    #[arg(long)]
    pub title: Option<String>,
}

/// `--layout` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LayoutArg {
    /// 3 × 2 panels: θ, ψ, z11, z12, u, Q(u).
    Sim6,
    /// 2 × 2 panels: θ, ψ, z11 and z12, V_f and V_d.
    Exp4,
    /// 2 × 1 panels: errors and input voltages of every trace.
    Compare2,
}

impl From<LayoutArg> for Layout {
    fn from(l: LayoutArg) -> Self {
        match l {
            LayoutArg::Sim6 => Layout::Sim6,
            LayoutArg::Exp4 => Layout::Exp4,
            LayoutArg::Compare2 => Layout::Compare2,
        }
    }
}

/// The default legend name of `path`: its folder's name, or its file stem for a file in the
/// current directory; `depth` more parent folders are prefixed to tell equal names apart.
fn default_label(path: &Path, depth: usize) -> String {
    let mut parts: Vec<String> = path
        .parent()
        .map(|p| {
            p.components()
                .filter(|c| matches!(c, std::path::Component::Normal(_)))
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    if parts.is_empty() {
        return path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
    }
    let keep = (depth + 1).min(parts.len());
    parts.drain(..parts.len() - keep);
    parts.join("/")
}

/// Labels for `paths`: the given ones first, then folder names; names that collide are
/// lengthened by their parent folders until they differ, and numbered if they never do.
fn labels(paths: &[PathBuf], given: &[String]) -> Vec<String> {
    let mut depth = vec![0usize; paths.len()];
    let label = |i: usize, d: usize| {
        given
            .get(i)
            .cloned()
            .unwrap_or_else(|| default_label(&paths[i], d))
    };
    let mut out: Vec<String> = (0..paths.len()).map(|i| label(i, 0)).collect();
    loop {
        let mut changed = false;
        let collides: Vec<bool> = (0..paths.len())
            .map(|i| (0..paths.len()).any(|j| j != i && out[j] == out[i]))
            .collect();
        for i in given.len()..paths.len() {
            if collides[i] {
                let longer = label(i, depth[i] + 1);
                if longer != out[i] {
                    depth[i] += 1;
                    out[i] = longer;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    for i in 1..out.len() {
        let base = out[i].clone();
        let mut n = 2;
        while out[..i].contains(&out[i]) {
            out[i] = format!("{base} ({n})");
            n += 1;
        }
    }
    out
}

fn read(path: &Path) -> CliResult<Trace> {
    crate::output::read_trace_file(path)
        .with_context(|| format!("cannot plot {}", path.display()))
        .map_err(input)
}

/// Runs `helictl plot`.
pub fn plot(a: &PlotArgs, quiet: bool) -> CliResult {
    let ext = a
        .out
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase());
    if !matches!(ext.as_deref(), Some("png" | "svg")) {
        return Err(input(anyhow!(
            "--out {}: the figure format comes from the extension; valid extensions: .png, .svg",
            a.out.display()
        )));
    }
    if a.labels.len() > a.traces.len() {
        return Err(input(anyhow!(
            "{} --label given for {} trace(s); give at most one label per trace",
            a.labels.len(),
            a.traces.len()
        )));
    }
    let traces: Vec<Trace> = a.traces.iter().map(|p| read(p)).collect::<CliResult<_>>()?;
    for (t, p) in traces.iter().zip(&a.traces) {
        if t.samples.is_empty() {
            return Err(input(anyhow!(
                "{} has no samples (only a header); nothing to plot",
                p.display()
            )));
        }
    }
    let names = labels(&a.traces, &a.labels);
    let series: Vec<Series> = names
        .iter()
        .zip(&traces)
        .map(|(label, trace)| Series { label, trace })
        .collect();
    let title = a.title.clone().unwrap_or_else(|| names.join(" vs "));
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir).map_err(failed)?;
    }
    render(
        &FigureSpec {
            title: &title,
            layout: a.layout.into(),
            series: &series,
        },
        &a.out,
    )
    .map_err(failed)?;
    if !quiet {
        println!("wrote {}", a.out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_default_to_folder_names_and_stay_distinct() {
        let p = |s: &str| PathBuf::from(s);
        assert_eq!(
            labels(
                &[p("out/x/proposed/trace.csv"), p("out/x/pd/trace.csv")],
                &[]
            ),
            ["proposed", "pd"]
        );
        assert_eq!(
            labels(
                &[p("out/a/proposed/trace.csv"), p("out/b/proposed/trace.csv")],
                &[]
            ),
            ["a/proposed", "b/proposed"]
        );
        assert_eq!(
            labels(&[p("trace.csv"), p("x/run.csv")], &["mine".into()]),
            ["mine", "x"]
        );
        assert_eq!(labels(&[p("t.csv")], &[]), ["t"]);
        assert_eq!(labels(&[p("a/t.csv"), p("a/t.csv")], &[]), ["a", "a (2)"]);
    }
}
