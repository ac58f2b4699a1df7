//! Reading a trace or record file given as input (`plot`, `identify`, `metrics`): its size
//! bounded before anything is read, its format told by its first bytes whatever its name.

use std::path::Path;

/// The largest trace or record file read: 900 MB, more than a trace of
/// [`MAX_SAMPLES`](helictl_scenario::MAX_SAMPLES) rows at its longest text takes, so that a
/// wrong or corrupt file is refused before it is read into memory.
pub const MAX_INPUT_BYTES: u64 = 900_000_000;

/// A trace file's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// CSV text (anything that is not one of the others).
    Csv,
    /// Parquet: starts with `PAR1`.
    Parquet,
    /// MCAP: starts with `\x89MCAP0\r\n`.
    Mcap,
}

impl Format {
    /// The format of a file starting with `bytes`.
    pub fn of(bytes: &[u8]) -> Format {
        if bytes.starts_with(b"PAR1") {
            Format::Parquet
        } else if bytes.starts_with(b"\x89MCAP0\r\n") {
            Format::Mcap
        } else {
            Format::Csv
        }
    }
}

/// Why an input file was not read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// It could not be opened or read.
    #[error("cannot open {path}: {message}")]
    Open {
        /// The file.
        path: String,
        /// The OS error.
        message: String,
    },
    /// It is larger than [`MAX_INPUT_BYTES`].
    #[error(
        "{path} is {len} bytes, more than the {MAX_INPUT_BYTES} a trace or record may have (a trace of {} samples at most); is it the right file?",
        helictl_scenario::MAX_SAMPLES
    )]
    TooLarge {
        /// The file.
        path: String,
        /// Its size.
        len: u64,
    },
}

/// Refuses a file larger than [`MAX_INPUT_BYTES`] (without reading it); returns its size.
pub fn check_size(path: &Path) -> Result<u64, InputError> {
    let len = std::fs::metadata(path)
        .map_err(|e| InputError::Open {
            path: path.display().to_string(),
            message: e.to_string(),
        })?
        .len();
    if len > MAX_INPUT_BYTES {
        return Err(InputError::TooLarge {
            path: path.display().to_string(),
            len,
        });
    }
    Ok(len)
}

/// The bytes of a file of at most [`MAX_INPUT_BYTES`].
pub fn read(path: &Path) -> Result<Vec<u8>, InputError> {
    check_size(path)?;
    std::fs::read(path).map_err(|e| InputError::Open {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// A reader that fails (`InvalidData`) once more than `cap` bytes pass without a newline, so
/// that a table read line by line holds at most `cap` bytes of one line, whatever the file
/// (a sparse file of zeros is one endless line).
#[derive(Debug)]
pub struct LineCapped<R> {
    inner: R,
    cap: usize,
    run: usize,
}

impl<R> LineCapped<R> {
    /// `inner`, with lines of at most `cap` bytes.
    pub fn new(inner: R, cap: usize) -> Self {
        LineCapped { inner, cap, run: 0 }
    }
}

impl<R: std::io::Read> std::io::Read for LineCapped<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            self.run = if b == b'\n' { 0 } else { self.run + 1 };
            if self.run > self.cap {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("a line longer than {} bytes", self.cap),
                ));
            }
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_is_the_first_bytes_and_a_file_too_large_is_refused_unread() {
        assert_eq!(Format::of(b"PAR1\0\0"), Format::Parquet);
        assert_eq!(Format::of(b"\x89MCAP0\r\n\x01"), Format::Mcap);
        assert_eq!(Format::of(b"t,theta\n"), Format::Csv);
        assert_eq!(Format::of(b""), Format::Csv);
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.csv");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(MAX_INPUT_BYTES + 1)
            .unwrap();
        let e = read(&big).unwrap_err();
        assert!(matches!(e, InputError::TooLarge { len, .. } if len == MAX_INPUT_BYTES + 1));
        assert!(e.to_string().contains("900000001 bytes"), "{e}");
        let small = dir.path().join("t.csv");
        std::fs::write(&small, "t\n0\n").unwrap();
        assert_eq!(read(&small).unwrap(), b"t\n0\n");
        assert!(matches!(
            read(&dir.path().join("none")),
            Err(InputError::Open { .. })
        ));
    }

    #[test]
    fn a_line_longer_than_the_cap_fails_the_read_and_shorter_ones_pass() {
        use std::io::Read;
        let mut ok = String::new();
        LineCapped::new(&b"abcd\nefgh\n"[..], 4)
            .read_to_string(&mut ok)
            .unwrap();
        assert_eq!(ok, "abcd\nefgh\n");
        let mut long = String::new();
        let e = LineCapped::new(&b"abcd\nefghi\n"[..], 4)
            .read_to_string(&mut long)
            .unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("longer than 4 bytes"), "{e}");
    }
}
