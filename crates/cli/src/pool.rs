//! The worker threads of the commands that run many simulations (`sweep`, `tune`,
//! `paper --readings`).

use anyhow::anyhow;

use crate::errors::{CliError, failed, input};

/// A pool of `jobs` worker threads (`None`: one per core); `--jobs 0` is an input error.
pub fn worker_pool(jobs: Option<usize>) -> Result<rayon::ThreadPool, CliError> {
    if jobs == Some(0) {
        return Err(input(anyhow!("--jobs 0 is out of range: must be ≥ 1")));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| failed(anyhow!("cannot start the worker threads: {e}")))
}
