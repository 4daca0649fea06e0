//! The one writer of the CLI's JSON reports: printed, and written to `--json PATH` when given.

use std::path::Path;

use anyhow::Context;
use serde::Serialize;

/// Prints `report` as pretty JSON and writes the same text to `json` when given.
pub(crate) fn write_report(report: &impl Serialize, json: Option<&Path>) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(report)?;
    println!("{text}");
    if let Some(path) = json {
        std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
