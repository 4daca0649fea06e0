//! `RUN_DIR/metrics.jsonl`: one JSON line per iteration, kept in step with the checkpoints.
//!
//! An iteration's line is written before its checkpoint, and opening the log for a run that
//! resumes from iteration N drops the lines past N (iterations that will be trained again). So a
//! kill at any point leaves exactly one line per iteration once the run has resumed.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{io_error as io_error_of, Result};
use crate::metrics::IterationLog;

/// The file name inside a run folder.
pub const FILE_NAME: &str = "metrics.jsonl";

/// An open `metrics.jsonl`, appending.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    file: File,
}

/// The one field the resume cut reads.
#[derive(Deserialize)]
struct LineIteration {
    iteration: usize,
}

impl MetricsLog {
    /// Opens `run_dir/metrics.jsonl` for a run that goes on after `iteration` completed ones.
    ///
    /// Lines past `iteration`, and a torn last line, are dropped; the file as it was is kept
    /// beside it as `metrics.jsonl.before-resume` when anything is dropped.
    pub fn open(run_dir: &Path, iteration: usize) -> Result<Self> {
        let path = run_dir.join(FILE_NAME);
        if let Ok(text) = std::fs::read_to_string(&path) {
            let kept = lines_up_to(&text, iteration);
            if kept.len() < text.len() {
                let backup = run_dir.join(format!("{FILE_NAME}.before-resume"));
                std::fs::copy(&path, &backup).map_err(io_error_of(&backup))?;
                let partial = run_dir.join(format!("{FILE_NAME}.partial"));
                std::fs::write(&partial, kept).map_err(io_error_of(&partial))?;
                std::fs::rename(&partial, &path).map_err(io_error_of(&path))?;
                tracing::info!(path = %path.display(), iteration, "dropped metrics lines past the resumed iteration");
            }
        }
        let file = OpenOptions::new().create(true).append(true).open(&path).map_err(io_error_of(&path))?;
        Ok(Self { path, file })
    }

    /// Appends one iteration's line.
    pub fn append(&mut self, log: &IterationLog) -> Result<()> {
        let mut line = serde_json::to_string(log).expect("an iteration log serialises");
        line.push('\n');
        // One write of the whole line, so that a reader never sees it without its end.
        self.file.write_all(line.as_bytes()).map_err(io_error_of(&self.path))
    }
}

/// The prefix of `text` made of whole lines whose iteration is at most `iteration`.
fn lines_up_to(text: &str, iteration: usize) -> &str {
    let mut end = 0;
    for line in text.split_inclusive('\n') {
        let whole = line.ends_with('\n');
        let Ok(parsed) = serde_json::from_str::<LineIteration>(line.trim_end()) else {
            break;
        };
        if !whole || parsed.iteration > iteration {
            break;
        }
        end += line.len();
    }
    &text[..end]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resume_keeps_the_lines_up_to_its_iteration() {
        let text = "{\"iteration\":1}\n{\"iteration\":2}\n{\"iteration\":3}\n{\"itera";
        assert_eq!(lines_up_to(text, 2), "{\"iteration\":1}\n{\"iteration\":2}\n");
        assert_eq!(lines_up_to(text, 3), "{\"iteration\":1}\n{\"iteration\":2}\n{\"iteration\":3}\n");
        assert_eq!(lines_up_to(text, 0), "");
        // a last line without its newline was torn by a kill
        assert_eq!(lines_up_to("{\"iteration\":1}", 5), "");
    }

    #[test]
    fn opening_for_a_resume_cuts_the_file_and_keeps_the_original() {
        let dir = tempfile::tempdir().unwrap();
        let original = "{\"iteration\":1}\n{\"iteration\":2}\n{\"iteration\":3}\n";
        std::fs::write(dir.path().join(FILE_NAME), original).unwrap();
        MetricsLog::open(dir.path(), 2).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.path().join(FILE_NAME)).unwrap(),
            "{\"iteration\":1}\n{\"iteration\":2}\n"
        );
        let backup = dir.path().join("metrics.jsonl.before-resume");
        assert_eq!(std::fs::read_to_string(backup).unwrap(), original);
    }
}
