//! The sweep table as Parquet: `sweep.csv`'s columns, typed.

use std::path::Path;

use anyhow::Context;
use helictl_tracefile::parquetio::{CellType, write_table};

use crate::output::write_atomic;

/// The Parquet type of a `sweep.csv` column: counts as integers, text columns as strings,
/// swept values as numbers if every cell is one (else strings), metrics as numbers.
fn column_type(name: &str, cells: &[&str]) -> CellType {
    let counts = [
        "run_id",
        "shard",
        "violations",
        "controller_violations",
        "theta.switches",
        "psi.switches",
        "theta.sign_changes_start",
        "psi.sign_changes_start",
    ];
    if counts.contains(&name) {
        CellType::Int
    } else if ["controller", "status", "message"].contains(&name) {
        CellType::Text
    } else if cells
        .iter()
        .all(|c| c.is_empty() || c.parse::<f64>().is_ok())
    {
        CellType::Double
    } else {
        CellType::Text
    }
}

/// Writes the table of the CSV file `csv` as the Parquet file `parquet`.
pub fn csv_to_parquet(csv: &Path, parquet: &Path) -> anyhow::Result<()> {
    let mut rdr =
        csv::Reader::from_path(csv).with_context(|| format!("cannot read {}", csv.display()))?;
    let header: Vec<String> = rdr.headers()?.iter().map(String::from).collect();
    let mut rows: Vec<Vec<String>> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.with_context(|| format!("reading {}", csv.display()))?;
        rows.push(rec.iter().map(String::from).collect());
    }
    let types: Vec<CellType> = header
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let cells: Vec<&str> = rows.iter().map(|r| r[j].as_str()).collect();
            column_type(name, &cells)
        })
        .collect();
    let mut bytes = Vec::new();
    write_table(&mut bytes, &header, &types, &rows)
        .with_context(|| format!("writing {}", parquet.display()))?;
    write_atomic(parquet, &bytes)
}
