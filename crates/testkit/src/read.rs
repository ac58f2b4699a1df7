//! Readers of the files a run writes, strict: a test that reads a malformed file fails
//! there, naming the file.

use std::path::Path;

use helictl_control::trace::Trace;
use serde_json::Value;

/// A JSON file.
pub fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The names of the scalar metrics of a summary's `metrics` (all but the per-axis objects
/// `theta` and `psi`): the fields of [`helictl_sim::metrics::Metrics`] itself, so that a test
/// that compares them does not keep a copy of the list.
pub fn scalar_metric_names() -> Vec<String> {
    let metrics = serde_json::to_value(helictl_sim::metrics::Metrics::default())
        .unwrap_or_else(|e| panic!("Metrics as JSON: {e}"));
    let fields = metrics
        .as_object()
        .unwrap_or_else(|| panic!("Metrics is not a JSON object: {metrics}"));
    fields
        .iter()
        .filter(|(_, v)| !v.is_object())
        .map(|(k, _)| k.clone())
        .collect()
}

/// A `trace.csv`, read by helictl's own reader (header and numbers checked).
pub fn trace_csv(path: &Path) -> Trace {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    helictl_tracefile::csvio::read_trace(f).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A CSV of numbers as (header, rows); every row must have every field and every field
/// must be a number.
pub fn csv_numbers(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let (header, rows) = csv_strings(path);
    let rows = rows
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.iter()
                .map(|c| {
                    c.parse::<f64>().unwrap_or_else(|e| {
                        panic!("{}: line {}: {c:?}: {e}", path.display(), i + 2)
                    })
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// A CSV as (header, rows of cells); every row must have every field. Cells hold no
/// quoted commas (helictl's CSV files never quote).
pub fn csv_strings(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_else(|| panic!("{}: empty", path.display()))
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .enumerate()
        .map(|(i, l)| {
            let r: Vec<String> = l.split(',').map(String::from).collect();
            assert_eq!(
                r.len(),
                header.len(),
                "{}: line {}: incomplete row {l:?}",
                path.display(),
                i + 2
            );
            r
        })
        .collect();
    (header, rows)
}

/// The (width, height) of a PNG file, read by decoding its first frame.
pub fn png_size(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(file)
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (info.width, info.height)
}

/// The names of the entries of the directory `dir`, sorted.
pub fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let e = e.unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            e.file_name().to_string_lossy().into_owned()
        })
        .collect();
    names.sort();
    names
}

/// Each of `names` is a file in the directory `dir` (the failure names the first missing).
pub fn assert_files(dir: &Path, names: &[&str]) {
    for name in names {
        assert!(
            dir.join(name).is_file(),
            "no file {name} in {}",
            dir.display()
        );
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_scalar_metrics_are_the_fields_beside_the_axes() {
        let names = super::scalar_metric_names();
        assert!(names.iter().any(|n| n == "violations"), "{names:?}");
        assert!(
            !names.iter().any(|n| n == "theta" || n == "psi"),
            "{names:?}"
        );
    }
}
