//! The end-of-sweep table: per-controller counts, medians and 95th percentiles.

use std::fmt;

use helictl_study::sweep::RunStatus;

/// One metric of the end-of-sweep table.
struct TableMetric {
    name: &'static str,
    /// Whether a larger value is worse.
    larger_is_worse: bool,
    /// Format: 0 = `{:.3e}`, 1 = seconds, 2 = count.
    format: u8,
    /// The columns of a row whose values it is.
    source: Source,
}

/// Where a table metric's value comes from in a row.
enum Source {
    /// The settling time: infinite when its cell is empty (it never settled).
    SettlingTime,
    /// One column's number.
    Column(&'static str),
    /// The sum of two columns' numbers (θ and ψ).
    Sum(&'static str, &'static str),
}

impl TableMetric {
    /// The value from a row's cells (`cell(column)` parses one; `None` when it is empty).
    fn get(&self, cell: &Cell) -> f64 {
        match self.source {
            Source::SettlingTime => cell("settling_time").unwrap_or(f64::INFINITY),
            Source::Column(column) => num(cell, column),
            Source::Sum(a, b) => num(cell, a) + num(cell, b),
        }
    }
}

/// Looks up a cell of a row by column name, as a number (`None` when empty).
type Cell<'a> = dyn Fn(&str) -> Option<f64> + 'a;

/// A cell's number, NaN when it does not parse (a metric of an ok run is never empty but
/// for a settling time that never happened).
fn num(cell: &Cell, column: &str) -> f64 {
    cell(column).unwrap_or(f64::NAN)
}

/// The table metric of one column, named after it, printed as `{:.3e}`.
const fn column(name: &'static str, larger_is_worse: bool) -> TableMetric {
    TableMetric {
        name,
        larger_is_worse,
        format: 0,
        source: Source::Column(name),
    }
}

/// The table metric `name`, larger worse, from `source`, printed as `format`.
const fn worse_when_larger(name: &'static str, format: u8, source: Source) -> TableMetric {
    TableMetric {
        name,
        larger_is_worse: true,
        format,
        source,
    }
}

const TABLE: [TableMetric; 11] = [
    worse_when_larger("settling_time (s)", 1, Source::SettlingTime),
    column("theta.rms", true),
    column("psi.rms", true),
    column("theta.rms_last_half", true),
    column("psi.rms_last_half", true),
    column("theta.max_abs", true),
    column("psi.max_abs", true),
    column("min_margin", false),
    worse_when_larger("violations", 2, Source::Column("violations")),
    worse_when_larger(
        "control_energy (θ+ψ)",
        0,
        Source::Sum("theta.control_energy", "psi.control_energy"),
    ),
    worse_when_larger(
        "switches_per_s (θ+ψ)",
        0,
        Source::Sum("theta.switches_per_s", "psi.switches_per_s"),
    ),
];

fn fmt_stat(x: f64, format: u8) -> String {
    if x.is_infinite() && x > 0.0 {
        return "never".into();
    }
    match format {
        1 => format!("{x:.3}"),
        2 => format!("{x:.0}"),
        _ => format!("{x:.3e}"),
    }
}

/// Per-controller counts and the table metrics of its ok runs (one small row per run).
#[derive(Default)]
struct ControllerStats {
    ok: u64,
    incomplete: u64,
    error: u64,
    values: Vec<Vec<f64>>,
}

/// What the end-of-sweep summary needs, accumulated row by row.
pub(super) struct Stats {
    controllers: Vec<String>,
    per: Vec<ControllerStats>,
    /// Column index by name, of the rows added.
    columns: std::collections::HashMap<String, usize>,
    /// First run that did not end ok: id and status.
    pub(super) first_bad: Option<(u64, RunStatus)>,
    /// Ok run with the worst settling time: id and time.
    pub(super) slowest: Option<(u64, f64)>,
}

impl Stats {
    /// Statistics of rows with these `columns` (`Sweep::columns`).
    pub(super) fn new(controllers: &[String], columns: &[String]) -> Stats {
        Stats {
            controllers: controllers.to_vec(),
            per: controllers
                .iter()
                .map(|_| ControllerStats {
                    values: TABLE.iter().map(|_| Vec::new()).collect(),
                    ..ControllerStats::default()
                })
                .collect(),
            columns: columns
                .iter()
                .enumerate()
                .map(|(i, c)| (c.clone(), i))
                .collect(),
            first_bad: None,
            slowest: None,
        }
    }

    /// Adds one row of `sweep.csv` (its cells). The metrics are read back from the cells,
    /// which hold every value exactly (shortest round-trip text), so a row read from a
    /// journal counts as the run that wrote it.
    pub(super) fn add(&mut self, cells: &[String]) {
        let text = |name: &str| {
            self.columns
                .get(name)
                .and_then(|&i| cells.get(i))
                .map_or("", String::as_str)
        };
        let Some(c) = self
            .controllers
            .iter()
            .position(|c| c == text("controller"))
        else {
            return;
        };
        let Ok(id) = text("run_id").parse::<u64>() else {
            return;
        };
        let status = RunStatus::parse(text("status")).unwrap_or(RunStatus::Error);
        let cell = |name: &str| text(name).parse::<f64>().ok();
        let st = &mut self.per[c];
        match status {
            RunStatus::Ok => st.ok += 1,
            RunStatus::Incomplete => st.incomplete += 1,
            RunStatus::Error => st.error += 1,
        }
        if status != RunStatus::Ok {
            self.first_bad.get_or_insert((id, status));
            return;
        }
        for (m, v) in TABLE.iter().zip(st.values.iter_mut()) {
            v.push(m.get(&cell));
        }
        let t = TABLE[0].get(&cell);
        if self.slowest.is_none_or(|(_, w)| t > w) {
            self.slowest = Some((id, t));
        }
    }

    pub(super) fn counts(&self) -> (u64, u64, u64) {
        self.per.iter().fold((0, 0, 0), |(a, b, c), s| {
            (a + s.ok, b + s.incomplete, c + s.error)
        })
    }
}

/// Nearest-rank quantile `q` of sorted values.
pub(super) fn quantile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted[rank - 1]
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut rows: Vec<[String; 5]> = vec![[
            "controller".into(),
            "metric (ok runs)".into(),
            "median".into(),
            "p95".into(),
            "worst".into(),
        ]];
        for (name, st) in self.controllers.iter().zip(&self.per) {
            if st.ok == 0 {
                continue;
            }
            for (m, v) in TABLE.iter().zip(&st.values) {
                let mut v = v.clone();
                if !m.larger_is_worse {
                    v.iter_mut().for_each(|x| *x = -*x);
                }
                v.sort_by(f64::total_cmp);
                let sign = if m.larger_is_worse { 1.0 } else { -1.0 };
                let mut worst = fmt_stat(sign * v[v.len() - 1], m.format);
                let never = v.iter().filter(|x| x.is_infinite()).count();
                if never > 0 {
                    worst = format!("{worst} ({never} of {})", v.len());
                }
                rows.push([
                    name.clone(),
                    m.name.into(),
                    fmt_stat(sign * quantile(&v, 0.5), m.format),
                    fmt_stat(sign * quantile(&v, 0.95), m.format),
                    worst,
                ]);
            }
        }
        let widths: Vec<usize> = (0..5)
            .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
            .collect();
        for (i, r) in rows.iter().enumerate() {
            let line = format!(
                "{:<w0$}  {:<w1$}  {:>w2$}  {:>w3$}  {:>w4$}",
                r[0],
                r[1],
                r[2],
                r[3],
                r[4],
                w0 = widths[0],
                w1 = widths[1],
                w2 = widths[2],
                w3 = widths[3],
                w4 = widths[4]
            );
            writeln!(f, "{}", line.trim_end())?;
            if i == 0 {
                writeln!(f, "{}", "-".repeat(widths.iter().sum::<usize>() + 8))?;
            }
        }
        if rows.len() == 1 {
            writeln!(f, "(no run finished ok)")?;
        }
        for (name, st) in self.controllers.iter().zip(&self.per) {
            if st.ok + st.incomplete + st.error == 0 {
                continue;
            }
            writeln!(
                f,
                "{name}: {} ok, {} incomplete, {} error",
                st.ok, st.incomplete, st.error
            )?;
        }
        Ok(())
    }
}
