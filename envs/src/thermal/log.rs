//! Thermal logs: the CSV format `thermal-fit` reads, and logs synthesised by the model for tests.
//!
//! One row per thermal interval (20 ms), columns (header names fixed, any order):
//! `time_s`, `body_speed_m_s`, `ambient_c`, `tau_rms_0..tau_rms_11` (RMS joint torque over the interval,
//! N m), `joint_speed_0..joint_speed_11` (mean |joint speed|, rad/s), `temp_0..temp_11` (measured motor
//! temperatures at the start of the interval, C). Motor order FL, FR, RL, RR x hip, thigh, calf.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{MotorThermalState, ThermalModel, ThermalParams, NUM_MOTORS};
use crate::error::{EnvError, Result};

fn bad(location: &str, reason: impl Into<String>) -> EnvError {
    EnvError::Log { location: location.to_string(), reason: reason.into() }
}

/// One logged interval.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    /// Time, s.
    pub time_s: f64,
    /// Planar body speed, m/s.
    pub body_speed: f64,
    /// Ambient temperature, C.
    pub ambient: f64,
    /// RMS joint torques, N m.
    pub torque_rms: [f64; NUM_MOTORS],
    /// Mean |joint speed|, rad/s.
    pub joint_speed: [f64; NUM_MOTORS],
    /// Measured motor temperatures, C.
    pub temperatures: [f64; NUM_MOTORS],
}

/// A whole log, rows at a constant interval.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ThermalLog {
    /// The rows in time order.
    pub rows: Vec<LogRow>,
}

fn column_names() -> Vec<String> {
    let mut names = vec!["time_s".to_string(), "body_speed_m_s".into(), "ambient_c".into()];
    for prefix in ["tau_rms_", "joint_speed_", "temp_"] {
        names.extend((0..NUM_MOTORS).map(|index| format!("{prefix}{index}")));
    }
    names
}

impl ThermalLog {
    /// Reads a log file; errors name the line and column at fault.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| EnvError::Io { path: path.to_path_buf(), source })?;
        Self::parse(&text).map_err(|error| match error {
            EnvError::Log { location, reason } => bad(&format!("{}, {location}", path.display()), reason),
            other => other,
        })
    }

    /// Parses CSV text (header line first).
    pub fn parse(text: &str) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).from_reader(text.as_bytes());
        let header = reader.headers().map_err(|error| bad("line 1", format!("unreadable header: {error}")))?.clone();
        let mut positions = Vec::new();
        for name in column_names() {
            let position = header.iter().position(|candidate| candidate == name);
            positions.push(position.ok_or_else(|| bad("line 1", format!("missing column `{name}`")))?);
        }
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|error| {
                let line = error.position().map_or(0, |position| position.line());
                bad(&format!("line {line}"), error.to_string())
            })?;
            let line = record.position().map_or(0, |position| position.line());
            let value = |column: usize| -> Result<f64> {
                let name = &column_names()[column];
                let text = record.get(positions[column]).unwrap_or("");
                let parsed: f64 = text
                    .parse()
                    .map_err(|_| bad(&format!("line {line}, column `{name}`"), format!("`{text}` is not a number")))?;
                if !parsed.is_finite() {
                    return Err(bad(&format!("line {line}, column `{name}`"), "must be finite"));
                }
                Ok(parsed)
            };
            let mut row = LogRow {
                time_s: value(0)?,
                body_speed: value(1)?,
                ambient: value(2)?,
                torque_rms: [0.0; NUM_MOTORS],
                joint_speed: [0.0; NUM_MOTORS],
                temperatures: [0.0; NUM_MOTORS],
            };
            for motor in 0..NUM_MOTORS {
                row.torque_rms[motor] = value(3 + motor)?;
                row.joint_speed[motor] = value(3 + NUM_MOTORS + motor)?;
                row.temperatures[motor] = value(3 + 2 * NUM_MOTORS + motor)?;
            }
            rows.push(row);
        }
        if rows.len() < 2 {
            return Err(bad("log", "needs at least two rows"));
        }
        Ok(Self { rows })
    }

    /// Writes the log as CSV.
    pub fn to_csv(&self) -> String {
        let mut text = column_names().join(",");
        text.push('\n');
        for row in &self.rows {
            let mut values = vec![row.time_s, row.body_speed, row.ambient];
            values.extend(row.torque_rms);
            values.extend(row.joint_speed);
            values.extend(row.temperatures);
            let fields: Vec<String> = values.iter().map(|value| format!("{value}")).collect();
            text.push_str(&fields.join(","));
            text.push('\n');
        }
        text
    }
}

/// A log produced by the model itself: piecewise-constant random torques, joint speeds and body
/// speeds (new values every 20-60 s), sensors with Gaussian noise of `noise_c` (C).
pub fn synthesise(params: &ThermalParams, seconds: f64, seed: u64, noise_c: f64) -> ThermalLog {
    let model = ThermalModel::new(params.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_c.max(1e-12)).expect("valid noise");
    let ambient = rng.random_range(10.0..30.0);
    let mut state = MotorThermalState::new(ambient);
    let start: [f64; NUM_MOTORS] = std::array::from_fn(|_| ambient + rng.random_range(0.0..25.0));
    state.set(&model, ambient, &start);
    let steps = (seconds / params.interval_s) as usize;
    let (mut torques, mut joint_speeds, mut body_speed) = ([0.0f32; NUM_MOTORS], [0.0f32; NUM_MOTORS], 0.0f32);
    let mut next_change = 0usize;
    let mut rows = Vec::with_capacity(steps);
    for step in 0..steps {
        if step == next_change {
            for motor in 0..NUM_MOTORS {
                torques[motor] = if rng.random_bool(0.2) { 0.0 } else { rng.random_range(0.0..14.0) };
                joint_speeds[motor] = rng.random_range(0.0..12.0);
            }
            body_speed = if rng.random_bool(0.3) { 0.0 } else { rng.random_range(0.0..2.0) };
            next_change = step + rng.random_range(1000..3000);
        }
        let measured: [f64; NUM_MOTORS] = std::array::from_fn(|motor| {
            state.temperatures[motor] + if noise_c > 0.0 { noise.sample(&mut rng) } else { 0.0 }
        });
        rows.push(LogRow {
            time_s: step as f64 * params.interval_s,
            body_speed: f64::from(body_speed),
            ambient,
            torque_rms: torques.map(f64::from),
            joint_speed: joint_speeds.map(f64::from),
            temperatures: measured,
        });
        // Constant inputs over the interval: one accumulated sample reproduces them exactly.
        state.accumulate(&torques, &joint_speeds);
        state.advance(&model, body_speed, step as f32 * params.interval_s as f32);
    }
    ThermalLog { rows }
}
