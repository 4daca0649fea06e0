//! The progress bar of `thermoloco eval` (indicatif, on a terminal; a line per tenth otherwise).

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use thermoloco_proto::v1::EvaluateProgress;

/// A bar over an evaluation's units done.
pub(crate) struct Bar {
    bar: Option<ProgressBar>,
    /// Tenths reported without a terminal.
    tenths: AtomicU64,
}

impl Bar {
    /// A bar for `scenario` (hidden when stderr is not a terminal).
    pub fn new(scenario: &str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(1);
            let style = ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} {msg} ({eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(scenario.to_string());
            bar
        });
        Self { bar, tenths: AtomicU64::new(0) }
    }

    /// Shows `progress`.
    pub fn update(&self, progress: &EvaluateProgress) {
        match &self.bar {
            Some(bar) => {
                bar.set_length(progress.total.max(1));
                bar.set_position(progress.done);
                bar.set_message(progress.message.clone());
            }
            None => {
                let tenth = progress.done * 10 / progress.total.max(1);
                if tenth > self.tenths.swap(tenth, Ordering::Relaxed) {
                    eprintln!("{}: {} of {} ({})", progress.message, progress.done, progress.total, progress.id);
                }
            }
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
