//! The progress bars of `thermoloco eval` (indicatif, on a terminal; a line per tenth otherwise)
//! and of `thermoloco train` (on a terminal; the iteration lines otherwise).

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

/// The progress bar of `thermoloco train` (indicatif, on a terminal): stage, iteration of total,
/// samples/s, ETA and the headline figures, with each iteration's line printed above it; without
/// a terminal (CI, docker logs) only the lines.
pub(crate) struct TrainBar {
    bar: Option<ProgressBar>,
}

impl TrainBar {
    /// A bar on stderr when it is a terminal.
    pub fn new() -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(1);
            let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} it | {msg} | eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar
        });
        Self { bar }
    }

    /// Shows iteration `log.iteration` of `total` of `stage` and prints its line.
    pub fn update(&self, stage: &str, total: usize, log: &thermoloco_train::metrics::IterationLog) {
        let print = || thermoloco_train::metrics::print::print_progress(stage, log);
        let Some(bar) = &self.bar else {
            print();
            return;
        };
        bar.suspend(print);
        bar.set_prefix(stage.to_string());
        bar.set_length(total.max(log.iteration) as u64);
        bar.set_position(log.iteration as u64);
        let frac = log.track_lin_frac.map_or("-".to_string(), |value| format!("{value:.2}"));
        bar.set_message(format!(
            "{:.0} samples/s | reward {:+.4} | track_lin_frac {frac} | terrain {:.2} | kl {:.4}",
            log.samples_per_s, log.mean_reward, log.mean_terrain_level, log.update.kl
        ));
    }

    /// Leaves the bar at its last state, on its own line.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

/// The progress bar of `thermoloco calibrate` (on a terminal): the loaded walk's simulated seconds of
/// its longest duration; without a terminal a plain line every simulated minute.
pub(crate) struct CalibrateBar {
    bar: Option<ProgressBar>,
    /// Simulated seconds the walk lasts at most.
    total_s: f32,
    /// Simulated minutes already printed (without a terminal).
    minutes: std::cell::Cell<u32>,
}

impl CalibrateBar {
    /// A bar over `total_s` simulated seconds.
    pub fn new(total_s: f32) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(total_s.ceil() as u64);
            let style = ProgressStyle::with_template("calibrate [{bar:30}] {pos}/{len} simulated s | eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar
        });
        Self { bar, total_s, minutes: std::cell::Cell::new(0) }
    }

    /// Shows the walk at `seconds` simulated seconds.
    pub fn update(&self, seconds: f32) {
        let minutes = (seconds / 60.0).floor() as u32;
        match &self.bar {
            Some(bar) => bar.set_position(seconds.min(self.total_s) as u64),
            None if minutes > self.minutes.get() => {
                self.minutes.set(minutes);
                eprintln!("calibrate: {} of at most {:.0} simulated s", minutes * 60, self.total_s);
            }
            None => {}
        }
    }

    /// Leaves the bar at its last state.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}
