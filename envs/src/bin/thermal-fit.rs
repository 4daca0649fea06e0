//! Least-squares identification of the thermal parameters from a log (CSV format: README, "Thermal logs").
//!
//! `cargo run --release -p thermoloco-envs --bin thermal-fit -- --log FILE.csv --out params.toml`
//! `... --bin thermal-fit -- --write-example-log example.csv` writes a log synthesised by the model.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;
use thermoloco_envs::thermal::fit::{self, GROUPS};
use thermoloco_envs::thermal::log::{self, ThermalLog};
use thermoloco_envs::thermal::ThermalParams;

/// Command-line arguments.
#[derive(Parser, Debug)]
#[command(about = "fit the identifiable thermal parameter groups to a temperature log")]
struct Args {
    /// The log to fit.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Where to write the fitted parameter file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Prior parameters (unidentified groups keep their values; default: the embedded A1 file).
    #[arg(long)]
    prior: Option<PathBuf>,
    /// Integration window of the regression, s.
    #[arg(long, default_value_t = 10.0)]
    window_s: f64,
    /// Instead of fitting, write a one-hour log synthesised by the prior model (0.5 C sensor noise).
    #[arg(long)]
    write_example_log: Option<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let prior = match &args.prior {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
            ThermalParams::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => ThermalParams::a1(),
    };
    if let Some(path) = &args.write_example_log {
        let example = log::synthesise(&prior, 3600.0, 0, 0.5);
        std::fs::write(path, example.to_csv()).with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {} rows to {}", example.rows.len(), path.display());
        return Ok(());
    }
    let (Some(log_path), Some(out)) = (&args.log, &args.out) else {
        bail!("--log and --out are required (or --write-example-log)");
    };
    let log = ThermalLog::read(log_path)?;
    let report = fit::fit(&log, &prior, args.window_s)?;
    println!("{}", serde_json::to_string_pretty(&report.groups)?);
    let mut text = format!(
        "# Thermal parameters fitted by thermal-fit from {} ({} windows of {} s).\n\
         # Fitted groups [calibration]: {}.\n\
         # Kept from the prior: heat capacities, phase resistance (only R / Kt^2 is identifiable), the computer node\n\
         # and the hip-computer coupling (no sensor), the copper coefficient and every group not identified.\n",
        log_path.display(),
        report.windows,
        args.window_s,
        report.groups.iter().filter(|group| group.identified).map(|group| group.name).collect::<Vec<_>>().join(", ")
    );
    let unidentified: Vec<&str> =
        GROUPS.iter().zip(&report.groups).filter(|(_, group)| !group.identified).map(|(name, _)| *name).collect();
    if !unidentified.is_empty() {
        text.push_str(&format!("# Not identified by this log (prior kept): {}.\n", unidentified.join(", ")));
    }
    text.push_str(&toml::to_string(&report.params)?);
    std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
