//! The end-of-sweep table: per-controller counts, medians and 95th percentiles.

use std::fmt;

use helictl_sim::sweep::{RunRecord, RunStatus};

/// One metric of the end-of-sweep table.
struct TableMetric {
    name: &'static str,
    /// Whether a larger value is worse.
    larger_is_worse: bool,
    /// Format: 0 = `{:.3e}`, 1 = seconds, 2 = count.
    format: u8,
    get: fn(&helictl_sim::run::Summary) -> f64,
}

const TABLE: [TableMetric; 11] = [
    TableMetric {
        name: "settling_time (s)",
        larger_is_worse: true,
        format: 1,
        get: |s| s.metrics.settling_time.unwrap_or(f64::INFINITY),
    },
    TableMetric {
        name: "theta.rms",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.rms,
    },
    TableMetric {
        name: "psi.rms",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.rms,
    },
    TableMetric {
        name: "theta.rms_last_half",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.rms_last_half,
    },
    TableMetric {
        name: "psi.rms_last_half",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.rms_last_half,
    },
    TableMetric {
        name: "theta.max_abs",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.max_abs,
    },
    TableMetric {
        name: "psi.max_abs",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.psi.max_abs,
    },
    TableMetric {
        name: "min_margin",
        larger_is_worse: false,
        format: 0,
        get: |s| s.metrics.min_margin,
    },
    TableMetric {
        name: "violations",
        larger_is_worse: true,
        format: 2,
        get: |s| s.metrics.violations as f64,
    },
    TableMetric {
        name: "control_energy (θ+ψ)",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.control_energy + s.metrics.psi.control_energy,
    },
    TableMetric {
        name: "switches_per_s (θ+ψ)",
        larger_is_worse: true,
        format: 0,
        get: |s| s.metrics.theta.switches_per_s + s.metrics.psi.switches_per_s,
    },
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
    /// First run that did not end ok: id and status.
    pub(super) first_bad: Option<(u64, RunStatus)>,
    /// Ok run with the worst settling time: id and time.
    pub(super) slowest: Option<(u64, f64)>,
}

impl Stats {
    pub(super) fn new(controllers: &[String]) -> Stats {
        Stats {
            controllers: controllers.to_vec(),
            per: controllers
                .iter()
                .map(|_| ControllerStats {
                    values: TABLE.iter().map(|_| Vec::new()).collect(),
                    ..ControllerStats::default()
                })
                .collect(),
            first_bad: None,
            slowest: None,
        }
    }

    pub(super) fn add(&mut self, rec: &RunRecord) {
        let Some(c) = self
            .controllers
            .iter()
            .position(|c| *c == rec.spec.controller)
        else {
            return;
        };
        let st = &mut self.per[c];
        match rec.status {
            RunStatus::Ok => st.ok += 1,
            RunStatus::Incomplete => st.incomplete += 1,
            RunStatus::Error => st.error += 1,
        }
        if rec.status != RunStatus::Ok {
            self.first_bad.get_or_insert((rec.spec.run_id, rec.status));
            return;
        }
        if let Some(s) = &rec.summary {
            for (m, v) in TABLE.iter().zip(st.values.iter_mut()) {
                v.push((m.get)(s));
            }
            let t = (TABLE[0].get)(s);
            if self.slowest.is_none_or(|(_, w)| t > w) {
                self.slowest = Some((rec.spec.run_id, t));
            }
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
