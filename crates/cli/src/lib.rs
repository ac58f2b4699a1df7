//! The commands of the `helictl` program as a library: each module is one command (or
//! what several share), and `main.rs` parses the arguments and calls them. The Python
//! package calls [`paper_cmd`] through it, in-process.

pub mod commands;
pub mod errors;
pub mod fly_cmd;
pub mod identify_cmd;
pub mod live_cmd;
pub mod metrics_cmd;
pub mod outdir;
pub mod output;
pub mod paper_cmd;
pub mod plot_cmd;
pub mod pool;
pub mod progress;
pub mod sweep_cmd;
pub mod tune_cmd;
