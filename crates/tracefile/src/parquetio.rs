//! Reading and writing traces, and writing sweep tables, as Apache Parquet files.
//!
//! A trace file has the columns of `trace.csv` (SPEC §8) under the same names, in the same
//! order: [`TRACE_HEADER`], then, when written with diagnostics, [`DIAGNOSTIC_HEADER`]; every
//! column a required `DOUBLE` holding the value bit for bit. Pages are plain-encoded (a
//! dictionary of f64 values costs twice the time and makes the file larger) and compressed
//! with zstd, and the rows are cut into row groups of [`ROW_GROUP_ROWS`], so a reader can
//! stream a long trace one group at a time. Any Parquet reader opens them (pandas, pyarrow, polars,
//! DuckDB).
//!
//! The reader finds columns by name, in any order, and ignores the others; `DOUBLE`
//! columns may be optional as long as they hold no null.
//!
//! A sweep table ([`write_table`]) has the columns of `sweep.csv`: integer counts as `INT64`,
//! metrics and numeric swept values as `DOUBLE` (null where the CSV cell is empty), text
//! (controller, status, message, non-numeric swept values) as `STRING`.

use std::io::Write;
use std::sync::Arc;

use helictl_core::Real;
use parquet::basic::{Compression, LogicalType, Repetition, Type as PhysicalType, ZstdLevel};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::{WriterProperties, WriterPropertiesPtr};
use parquet::file::reader::{ChunkReader, FileReader};
use parquet::file::serialized_reader::SerializedFileReader;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{Type, TypePtr};
use thiserror::Error;

use helictl_control::trace::{DIAGNOSTIC_HEADER, Sample, TRACE_HEADER, Trace};

use crate::columns::{sample_from_columns, sample_period, trace_columns};

/// Rows per row group: 16 columns of 8 bytes make 2 MiB of values per group before
/// compression.
pub const ROW_GROUP_ROWS: usize = 16 * 1024;

/// The zstd level of every page (zstd's default).
pub const ZSTD_LEVEL: i32 = 3;

/// Why a Parquet trace or table could not be read or written.
#[derive(Debug, Error)]
pub enum ParquetError {
    /// The Parquet library rejected the file or the data.
    #[error("Parquet: {0}")]
    Format(#[from] parquet::errors::ParquetError),
    /// The file lacks mandatory trace columns.
    #[error(
        "trace.parquet is missing column(s) {}; a trace needs all of: {}",
        .missing.join(", "),
        TRACE_HEADER.join(",")
    )]
    MissingColumns {
        /// Every mandatory column absent, in [`TRACE_HEADER`] order.
        missing: Vec<String>,
    },
    /// A trace column is not of type `DOUBLE`, or holds nulls.
    #[error("trace.parquet column `{column}`: {message}")]
    BadColumn {
        /// Column name.
        column: String,
        /// What is wrong with it.
        message: String,
    },
    /// A table row has a different number of cells than the header.
    #[error("table row {row}: {cells} cells for {columns} columns")]
    RowLength {
        /// 0-based row.
        row: usize,
        /// Cells in the row.
        cells: usize,
        /// Columns in the header.
        columns: usize,
    },
    /// The underlying reader or writer failed. (The OS error is the message, not a
    /// source: the caller names the file, and the OS text is printed once.)
    #[error("{0}")]
    Io(std::io::Error),
}

impl From<std::io::Error> for ParquetError {
    fn from(e: std::io::Error) -> Self {
        ParquetError::Io(e)
    }
}

fn properties() -> Result<WriterPropertiesPtr, ParquetError> {
    Ok(Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL)?))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_dictionary_enabled(false)
            .set_created_by(format!("helictl {}", env!("CARGO_PKG_VERSION")))
            .build(),
    ))
}

fn column(name: &str, physical: PhysicalType, rep: Repetition) -> Result<TypePtr, ParquetError> {
    let mut b = Type::primitive_type_builder(name, physical).with_repetition(rep);
    if physical == PhysicalType::BYTE_ARRAY {
        b = b.with_logical_type(Some(LogicalType::String));
    }
    Ok(Arc::new(b.build()?))
}

fn schema(name: &str, fields: Vec<TypePtr>) -> Result<TypePtr, ParquetError> {
    Ok(Arc::new(
        Type::group_type_builder(name).with_fields(fields).build()?,
    ))
}

/// The value of trace column `i` ([`TRACE_HEADER`] then [`DIAGNOSTIC_HEADER`]) of a sample.
fn trace_value(s: &Sample, i: usize) -> Real {
    match i {
        0 => s.t,
        1..=4 => s.x[i - 1],
        5 | 6 => s.qd[i - 5],
        7 | 8 => s.z1[i - 7],
        9 => s.c,
        10 | 11 => s.u_cmd[i - 10],
        12 | 13 => s.v_app[i - 12],
        14 => s.theta_hat_norm,
        _ => s.delta_hat,
    }
}

/// Writes `trace` as Parquet (see the module docs), with the diagnostic columns if
/// `diagnostics`.
pub fn write_trace<W: Write + Send>(
    w: W,
    trace: &Trace,
    diagnostics: bool,
) -> Result<(), ParquetError> {
    let names: Vec<&str> = if diagnostics {
        TRACE_HEADER
            .iter()
            .chain(&DIAGNOSTIC_HEADER)
            .copied()
            .collect()
    } else {
        TRACE_HEADER.to_vec()
    };
    let fields = names
        .iter()
        .map(|n| column(n, PhysicalType::DOUBLE, Repetition::REQUIRED))
        .collect::<Result<Vec<_>, _>>()?;
    let mut writer = SerializedFileWriter::new(w, schema("trace", fields)?, properties()?)?;
    let mut values: Vec<Real> = Vec::with_capacity(ROW_GROUP_ROWS);
    for group in trace.samples.chunks(ROW_GROUP_ROWS) {
        let mut rg = writer.next_row_group()?;
        let mut i = 0;
        while let Some(mut col) = rg.next_column()? {
            values.clear();
            values.extend(group.iter().map(|s| trace_value(s, i)));
            col.typed::<DoubleType>().write_batch(&values, None, None)?;
            col.close()?;
            i += 1;
        }
        rg.close()?;
    }
    writer.close()?;
    Ok(())
}

/// Reads every value of `DOUBLE` column `col` of a row group (`rows` of them), refusing
/// nulls.
fn read_doubles(
    rg: &dyn parquet::file::reader::RowGroupReader,
    col: usize,
    name: &str,
    rows: usize,
    out: &mut Vec<Real>,
) -> Result<(), ParquetError> {
    let reader = rg.get_column_reader(col)?;
    let parquet::column::reader::ColumnReader::DoubleColumnReader(mut r) = reader else {
        return Err(ParquetError::BadColumn {
            column: name.to_string(),
            message: "is not of type DOUBLE".into(),
        });
    };
    let mut defs = Vec::new();
    let start = out.len();
    let mut records = 0;
    while records < rows {
        let (n, _, _) = r.read_records(rows - records, Some(&mut defs), None, out)?;
        if n == 0 {
            break;
        }
        records += n;
    }
    if out.len() - start != rows {
        return Err(ParquetError::BadColumn {
            column: name.to_string(),
            message: format!(
                "{} of {rows} values in a row group (nulls are not allowed in a trace)",
                out.len() - start
            ),
        });
    }
    Ok(())
}

/// Reads a trace written by [`write_trace`] (or any Parquet file with the [`TRACE_HEADER`]
/// columns as `DOUBLE`, in any order; other columns are ignored; absent diagnostic columns
/// read as 0). `sample_period` is `t[1] − t[0]`, or 0 for fewer than two rows.
pub fn read_trace<R: ChunkReader + 'static>(r: R) -> Result<Trace, ParquetError> {
    let reader = SerializedFileReader::new(r)?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let find = |name: &str| (0..schema.num_columns()).find(|&i| schema.column(i).name() == name);
    let idx = trace_columns(find).map_err(|missing| ParquetError::MissingColumns { missing })?;
    let diag = DIAGNOSTIC_HEADER.map(find);
    let mut samples = Vec::new();
    let mut cols: Vec<Vec<Real>> = vec![Vec::new(); 16];
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g)?;
        let rows = usize::try_from(rg.metadata().num_rows()).unwrap_or(0);
        for c in cols.iter_mut() {
            c.clear();
        }
        for (k, (&col, name)) in idx.iter().zip(TRACE_HEADER).enumerate() {
            read_doubles(rg.as_ref(), col, name, rows, &mut cols[k])?;
        }
        for (k, (col, name)) in diag.iter().zip(DIAGNOSTIC_HEADER).enumerate() {
            match col {
                Some(col) => read_doubles(rg.as_ref(), *col, name, rows, &mut cols[14 + k])?,
                None => cols[14 + k].resize(rows, 0.0),
            }
        }
        samples
            .extend((0..rows).map(|j| sample_from_columns(core::array::from_fn(|k| cols[k][j]))));
    }
    let sample_period = sample_period(&samples);
    Ok(Trace {
        sample_period,
        samples,
    })
}

/// The values of the `DOUBLE` columns `names` of a Parquet file, each `None` when the file
/// has no column of that name (other columns are ignored): the reader of traces from other
/// tools, which need not have every trace column.
pub fn read_named_doubles<R: ChunkReader + 'static>(
    r: R,
    names: &[&str],
) -> Result<Vec<Option<Vec<Real>>>, ParquetError> {
    let reader = SerializedFileReader::new(r)?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let find = |name: &str| (0..schema.num_columns()).find(|&i| schema.column(i).name() == name);
    let idx: Vec<Option<usize>> = names.iter().map(|n| find(n)).collect();
    let mut out: Vec<Option<Vec<Real>>> = idx.iter().map(|i| i.map(|_| Vec::new())).collect();
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g)?;
        let rows = usize::try_from(rg.metadata().num_rows()).unwrap_or(0);
        for ((col, name), values) in idx.iter().zip(names).zip(out.iter_mut()) {
            if let (Some(col), Some(values)) = (col, values) {
                read_doubles(rg.as_ref(), *col, name, rows, values)?;
            }
        }
    }
    Ok(out)
}

/// Reads a Parquet trace from its bytes (see [`read_trace`]).
pub fn read_trace_bytes(bytes: Vec<u8>) -> Result<Trace, ParquetError> {
    read_trace(bytes::Bytes::from(bytes))
}

/// The type of a sweep-table column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellType {
    /// `INT64`, null where the cell is empty.
    Int,
    /// `DOUBLE`, null where the cell is empty.
    Double,
    /// `STRING` (UTF-8), the cell as it is.
    Text,
}

/// Writes a table of text cells (a sweep's rows, as in `sweep.csv`) as Parquet: column `j`
/// named `header[j]` of type `types[j]`. An empty cell is null in a numeric column; a
/// non-empty cell that does not parse as its column's type is an error naming it.
pub fn write_table<W: Write + Send>(
    w: W,
    header: &[String],
    types: &[CellType],
    rows: &[Vec<String>],
) -> Result<(), ParquetError> {
    let fields = header
        .iter()
        .zip(types)
        .map(|(name, t)| match t {
            CellType::Int => column(name, PhysicalType::INT64, Repetition::OPTIONAL),
            CellType::Double => column(name, PhysicalType::DOUBLE, Repetition::OPTIONAL),
            CellType::Text => column(name, PhysicalType::BYTE_ARRAY, Repetition::REQUIRED),
        })
        .collect::<Result<Vec<_>, _>>()?;
    for (row, r) in rows.iter().enumerate() {
        if r.len() != header.len() {
            return Err(ParquetError::RowLength {
                row,
                cells: r.len(),
                columns: header.len(),
            });
        }
    }
    let mut writer = SerializedFileWriter::new(w, schema("sweep", fields)?, properties()?)?;
    for (g, group) in rows.chunks(ROW_GROUP_ROWS).enumerate() {
        let mut rg = writer.next_row_group()?;
        let mut j = 0;
        while let Some(mut col) = rg.next_column()? {
            let cells = group.iter().map(|r| r[j].as_str());
            let bad = |row: usize, cell: &str, what: &str| ParquetError::BadColumn {
                column: header[j].clone(),
                message: format!("row {}: `{cell}` is not {what}", g * ROW_GROUP_ROWS + row),
            };
            match types[j] {
                CellType::Text => {
                    let v: Vec<ByteArray> = cells.map(ByteArray::from).collect();
                    col.typed::<ByteArrayType>().write_batch(&v, None, None)?;
                }
                CellType::Int => {
                    let (v, defs) = optional_cells::<i64>(cells, "an integer", &bad)?;
                    col.typed::<Int64Type>()
                        .write_batch(&v, Some(&defs), None)?;
                }
                CellType::Double => {
                    let (v, defs) = optional_cells::<f64>(cells, "a number", &bad)?;
                    col.typed::<DoubleType>()
                        .write_batch(&v, Some(&defs), None)?;
                }
            }
            col.close()?;
            j += 1;
        }
        rg.close()?;
    }
    writer.close()?;
    Ok(())
}

/// A numeric column's `cells` parsed as `T`: the values of the non-empty cells, and every
/// cell's definition level (0 where it is empty: a null). A cell that does not parse is the
/// error `bad(row, cell, what)`.
fn optional_cells<'c, T: std::str::FromStr>(
    cells: impl Iterator<Item = &'c str>,
    what: &str,
    bad: impl Fn(usize, &str, &str) -> ParquetError,
) -> Result<(Vec<T>, Vec<i16>), ParquetError> {
    let (mut v, mut defs) = (Vec::new(), Vec::new());
    for (row, c) in cells.enumerate() {
        if c.is_empty() {
            defs.push(0);
        } else {
            v.push(c.parse::<T>().map_err(|_| bad(row, c, what))?);
            defs.push(1);
        }
    }
    Ok((v, defs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::record::Field;

    fn trace(n: usize) -> Trace {
        let mut step = helictl_testkit::seq::lcg(0x9e37_79b9_7f4a_7c15);
        let mut next = move || {
            let state = step();
            f64::from_bits(state ^ (state >> 31))
        };
        let samples = (0..n)
            .map(|k| Sample {
                t: k as f64 * 0.001,
                x: [next(), next(), -0.0, f64::MIN_POSITIVE],
                qd: [next(), f64::INFINITY],
                z1: [next(), 5e-324],
                c: 0.02,
                u_cmd: [next(), f64::NAN],
                v_app: [next(), next()],
                theta_hat_norm: next(),
                delta_hat: next(),
            })
            .collect();
        Trace {
            sample_period: 0.001,
            samples,
        }
    }

    fn bits(t: &Trace) -> Vec<u64> {
        t.samples
            .iter()
            .flat_map(|s| (0..16).map(move |i| trace_value(s, i).to_bits()))
            .collect()
    }

    #[test]
    fn trace_round_trips_bit_for_bit_across_row_groups() {
        let t = trace(ROW_GROUP_ROWS * 2 + 17);
        for diagnostics in [true, false] {
            let mut buf = Vec::new();
            write_trace(&mut buf, &t, diagnostics).unwrap();
            let back = read_trace_bytes(buf).unwrap();
            let mut want = t.clone();
            if !diagnostics {
                for s in &mut want.samples {
                    s.theta_hat_norm = 0.0;
                    s.delta_hat = 0.0;
                }
            }
            assert_eq!(bits(&back), bits(&want));
            assert_eq!(back.sample_period, 0.001);
        }
        let mut buf = Vec::new();
        write_trace(&mut buf, &Trace::default(), true).unwrap();
        assert!(read_trace_bytes(buf).unwrap().samples.is_empty());
    }

    #[test]
    fn a_table_keeps_its_columns_types_and_cells() {
        let header: Vec<String> = ["run_id", "controller", "theta.rms", "theta.switches"]
            .map(String::from)
            .to_vec();
        let types = [
            CellType::Int,
            CellType::Text,
            CellType::Double,
            CellType::Int,
        ];
        let rows: Vec<Vec<String>> = vec![
            ["0", "proposed", "0.000627", "12"]
                .map(String::from)
                .to_vec(),
            ["1", "pd", "", ""].map(String::from).to_vec(),
        ];
        let mut buf = Vec::new();
        write_table(&mut buf, &header, &types, &rows).unwrap();
        let reader = SerializedFileReader::new(bytes::Bytes::from(buf)).unwrap();
        let got: Vec<Vec<(String, Field)>> = reader
            .get_row_iter(None)
            .unwrap()
            .map(|r| {
                r.unwrap()
                    .get_column_iter()
                    .map(|(n, f)| (n.clone(), f.clone()))
                    .collect()
            })
            .collect();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0][0], ("run_id".into(), Field::Long(0)));
        assert_eq!(
            got[0][1],
            ("controller".into(), Field::Str("proposed".into()))
        );
        assert_eq!(got[0][2], ("theta.rms".into(), Field::Double(0.000627)));
        assert_eq!(got[0][3], ("theta.switches".into(), Field::Long(12)));
        assert_eq!(got[1][2].1, Field::Null);
        assert_eq!(got[1][3].1, Field::Null);

        let bad = vec![["x", "pd", "", ""].map(String::from).to_vec()];
        let err = write_table(Vec::new(), &header, &types, &bad).unwrap_err();
        assert!(
            err.to_string().contains("run_id") && err.to_string().contains("`x`"),
            "{err}"
        );
    }

    #[test]
    fn missing_columns_are_named() {
        let mut buf = Vec::new();
        let fields = vec![column("t", PhysicalType::DOUBLE, Repetition::REQUIRED).unwrap()];
        let w = SerializedFileWriter::new(
            &mut buf,
            schema("x", fields).unwrap(),
            properties().unwrap(),
        )
        .unwrap();
        w.close().unwrap();
        let err = read_trace_bytes(buf).unwrap_err().to_string();
        assert!(err.contains("theta") && err.contains("qu2"), "{err}");
    }
}
