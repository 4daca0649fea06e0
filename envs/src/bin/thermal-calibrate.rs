//! Runs the thermal calibration scenario and prints/writes its report.
//!
//! `cargo run --release -p thermoloco-envs --bin thermal-calibrate -- --json FILE [--params FILE.toml] [--joint-losses]`

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use thermoloco_envs::calibration::{self, CalibrationScenario};
use thermoloco_envs::terrain::TerrainKind;
use thermoloco_envs::thermal::ThermalParams;

/// Command-line arguments.
#[derive(Parser, Debug)]
#[command(about = "thermal calibration: seconds to 60 C, hottest motor, cooling time constants")]
struct Args {
    /// Where to write the JSON report.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Thermal parameter file (default: the embedded A1 parameters).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Payload, kg.
    #[arg(long, default_value_t = 3.0)]
    payload_kg: f32,
    /// Also run the Table II heating check on the stairs and slope courses (scripted trot, 3 kg, 58 C).
    #[arg(long)]
    courses: bool,
    /// Trials per course.
    #[arg(long, default_value_t = 8)]
    trials: usize,
    /// Walk with the robot file's joint losses on (`sim.joint_losses`; the parameter file's
    /// `with_joint_losses` calibration then applies).
    #[arg(long)]
    joint_losses: bool,
    /// Longest walk, s.
    #[arg(long, default_value_t = 600.0)]
    max_duration_s: f32,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let params = match &args.params {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
            Some(ThermalParams::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?)
        }
        None => None,
    };
    let scenario = CalibrationScenario {
        payload_kg: args.payload_kg,
        max_duration_s: args.max_duration_s,
        params,
        joint_losses: args.joint_losses,
        ..Default::default()
    };
    let report = calibration::run(&scenario)?;
    let mut value = serde_json::to_value(&report)?;
    if args.courses {
        let mut courses = Vec::new();
        for kind in [TerrainKind::StairsCourse, TerrainKind::SlopeCourse] {
            courses.push(calibration::run_course(kind, args.trials, scenario.params.clone(), args.joint_losses)?);
        }
        value["courses"] = serde_json::to_value(courses)?;
    }
    let text = serde_json::to_string_pretty(&value)?;
    println!("{text}");
    if let Some(path) = &args.json {
        std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
