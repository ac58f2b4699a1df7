//! A progress bar observer that appears only when a run takes more than about a second.

use std::time::{Duration, Instant};

use helictl_control::trace::Sample;
use helictl_sim::simulation::{Observer, Termination};
use indicatif::{ProgressBar, ProgressStyle};

/// Shows `label` with a bar and ETA once the run has taken longer than [`DELAY`].
pub struct Progress {
    label: String,
    total: u64,
    start: Instant,
    bar: Option<ProgressBar>,
    quiet: bool,
}

/// How long a run goes before its bar appears.
pub const DELAY: Duration = Duration::from_millis(1000);

impl Progress {
    /// A progress observer for a run of `total` samples.
    pub fn new(label: &str, total: usize, quiet: bool) -> Self {
        Progress {
            label: label.to_string(),
            total: total as u64,
            start: Instant::now(),
            bar: None,
            quiet,
        }
    }
}

/// The style shared by every bar of the tool.
pub fn style() -> ProgressStyle {
    ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({percent}%, ETA {eta})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

impl Observer for Progress {
    fn on_sample(&mut self, k: usize, _s: &Sample) {
        if self.quiet || !k.is_multiple_of(1024) {
            return;
        }
        if self.bar.is_none() && self.start.elapsed() > DELAY {
            let bar = ProgressBar::new(self.total);
            bar.set_style(style());
            bar.set_message(self.label.clone());
            self.bar = Some(bar);
        }
        if let Some(b) = &self.bar {
            b.set_position(k as u64);
        }
    }
    fn on_finish(&mut self, _t: &Termination) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}
