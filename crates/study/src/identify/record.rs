//! A record to identify from: time, measured angles θ, ψ and the applied voltages V_f, V_d,
//! read from a CSV file by column name (a helictl `trace.csv` of `run` or `fly` as is), and
//! the checks that say why a record cannot be used.

use std::io::Read;

use helictl_core::Real;

use super::IdentifyError;
use helictl_control::trace::Trace;

/// Column names of a record (defaults: those of `trace.csv`, SPEC §8; `qu1`, `qu2` are the
/// applied voltages `v_app`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    /// Time (s).
    pub t: String,
    /// Measured pitch θ (rad).
    pub theta: String,
    /// Measured yaw ψ (rad).
    pub psi: String,
    /// Applied pitch-motor voltage V_f (V).
    pub v_f: String,
    /// Applied yaw-motor voltage V_d (V).
    pub v_d: String,
}

impl Default for Columns {
    fn default() -> Self {
        Columns {
            t: "t".into(),
            theta: "theta".into(),
            psi: "psi".into(),
            v_f: "qu1".into(),
            v_d: "qu2".into(),
        }
    }
}

impl Columns {
    /// Applies `role=name` pairs (`t`, `theta`, `psi`, `v_f`, `v_d`), e.g.
    /// `v_f=Vf,v_d=Vd`.
    pub fn with_overrides(mut self, spec: &str) -> Result<Self, IdentifyError> {
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| IdentifyError::BadOption {
                    option: "columns".into(),
                    message: format!("`{item}` is not role=name (roles: t, theta, psi, v_f, v_d)"),
                })?;
            let slot = match k.trim() {
                "t" => &mut self.t,
                "theta" => &mut self.theta,
                "psi" => &mut self.psi,
                "v_f" => &mut self.v_f,
                "v_d" => &mut self.v_d,
                other => {
                    return Err(IdentifyError::BadOption {
                        option: "columns".into(),
                        message: format!("unknown role `{other}` (roles: t, theta, psi, v_f, v_d)"),
                    });
                }
            };
            *slot = v.trim().to_string();
        }
        Ok(self)
    }
}

/// A uniformly sampled record.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record {
    /// Sample times `t_k` (s).
    pub t: Vec<Real>,
    /// Measured θ (rad).
    pub theta: Vec<Real>,
    /// Measured ψ (rad).
    pub psi: Vec<Real>,
    /// Applied V_f over `[t_k, t_{k+1})` (V).
    pub v_f: Vec<Real>,
    /// Applied V_d over `[t_k, t_{k+1})` (V).
    pub v_d: Vec<Real>,
    /// Sample period `Ts` (s).
    pub sample_period: Real,
}

/// Shortest record [`Record::check`] accepts (s): a few time constants of the Quanser
/// pitch and yaw (0.1 s and 0.3 s) and of the state-variable filter.
pub const MIN_DURATION: Real = 2.0;

impl Record {
    /// The measured angles and applied voltages of a recorded trace.
    pub fn from_trace(trace: &Trace) -> Record {
        let s = &trace.samples;
        Record {
            t: s.iter().map(|s| s.t).collect(),
            theta: s.iter().map(|s| s.x[0]).collect(),
            psi: s.iter().map(|s| s.x[1]).collect(),
            v_f: s.iter().map(|s| s.v_app[0]).collect(),
            v_d: s.iter().map(|s| s.v_app[1]).collect(),
            sample_period: trace.sample_period,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Reads a CSV record with a header row; the columns are found by name.
    pub fn read_csv<R: Read>(r: R, columns: &Columns) -> Result<Record, IdentifyError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(r);
        let csv_err = |e: csv::Error| IdentifyError::Csv {
            message: e.to_string(),
        };
        let headers = rdr.headers().map_err(csv_err)?.clone();
        let names = [
            &columns.t,
            &columns.theta,
            &columns.psi,
            &columns.v_f,
            &columns.v_d,
        ];
        let mut idx = [0usize; 5];
        for (slot, name) in idx.iter_mut().zip(names) {
            *slot = headers
                .iter()
                .position(|h| h == name.as_str())
                .ok_or_else(|| IdentifyError::MissingColumn {
                    column: name.clone(),
                    available: headers.iter().collect::<Vec<_>>().join(", "),
                })?;
        }
        let mut rec = Record::default();
        let mut row = csv::StringRecord::new();
        while rdr.read_record(&mut row).map_err(csv_err)? {
            let line = row.position().map_or(0, |p| p.line());
            let mut v = [0.0; 5];
            for ((val, &col), name) in v.iter_mut().zip(&idx).zip(names) {
                let text = row.get(col).unwrap_or("");
                *val = text.parse::<Real>().map_err(|_| IdentifyError::BadNumber {
                    line,
                    column: name.clone(),
                    value: text.to_string(),
                })?;
            }
            rec.t.push(v[0]);
            rec.theta.push(v[1]);
            rec.psi.push(v[2]);
            rec.v_f.push(v[3]);
            rec.v_d.push(v[4]);
        }
        rec.sample_period = match rec.t.as_slice() {
            [a, b, ..] => b - a,
            _ => 0.0,
        };
        Ok(rec)
    }

    /// The checks before a fit: every value finite (the first non-finite one named with its
    /// column and time), time strictly increasing with a uniform step (within 1e-6·Ts: a
    /// missing or repeated sample is named), at least [`MIN_DURATION`] long, and both voltages
    /// varying and not proportional to each other (otherwise the thrust constants of Eq. 1–2
    /// cannot be told apart).
    pub fn check(&self) -> Result<(), IdentifyError> {
        let n = self.len();
        let cols: [(&str, &Vec<Real>); 5] = [
            ("t", &self.t),
            ("theta", &self.theta),
            ("psi", &self.psi),
            ("v_f", &self.v_f),
            ("v_d", &self.v_d),
        ];
        for (name, v) in cols {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(IdentifyError::NonFinite {
                    column: name.to_string(),
                    row: k,
                    t: self.t.get(k).copied().unwrap_or(Real::NAN),
                    value: v[k],
                });
            }
        }
        let duration = if n > 1 {
            self.t[n - 1] - self.t[0]
        } else {
            0.0
        };
        if n < 3 || duration < MIN_DURATION {
            return Err(IdentifyError::TooShort {
                duration,
                samples: n,
                min_duration: MIN_DURATION,
            });
        }
        let ts = self.sample_period;
        if ts.is_nan() || ts <= 0.0 {
            return Err(IdentifyError::NonUniform {
                t: self.t[1],
                step: ts,
                expected: ts,
            });
        }
        for k in 1..n {
            let dt = self.t[k] - self.t[k - 1];
            if (dt - ts).abs() > 1e-6 * ts {
                return Err(IdentifyError::NonUniform {
                    t: self.t[k - 1],
                    step: dt,
                    expected: ts,
                });
            }
        }
        let std = |v: &[Real]| {
            let m = v.iter().sum::<Real>() / v.len() as Real;
            let var = v.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / v.len() as Real;
            (m, var.sqrt())
        };
        let (mf, sf) = std(&self.v_f);
        let (md, sd) = std(&self.v_d);
        for (name, s) in [("v_f", sf), ("v_d", sd)] {
            if s < 1e-6 {
                return Err(IdentifyError::NotExciting {
                    reason: format!(
                        "the voltage {name} is constant (standard deviation {s:.3e} V): it must vary for its thrust constants to be identifiable; record with an [excitation] dither (scenarios/identify-excitation.toml)"
                    ),
                });
            }
        }
        let cov = self
            .v_f
            .iter()
            .zip(&self.v_d)
            .map(|(a, b)| (a - mf) * (b - md))
            .sum::<Real>()
            / n as Real;
        let rho = cov / (sf * sd);
        if rho.abs() > 0.999 {
            return Err(IdentifyError::NotExciting {
                reason: format!(
                    "the voltages v_f and v_d are proportional (correlation {rho:.4}): the two motors' thrust constants cannot be told apart; dither them independently ([excitation])"
                ),
            });
        }
        for (name, v) in [("theta", &self.theta), ("psi", &self.psi)] {
            let (_, s) = std(v);
            if s < 1e-4 {
                return Err(IdentifyError::NotExciting {
                    reason: format!(
                        "the angle {name} hardly moves (standard deviation {s:.3e} rad < 1e-4): the record does not excite the plant"
                    ),
                });
            }
        }
        Ok(())
    }
}
