//! The long evaluation course (the simulated stand-in for the paper's 650 m hardware walk, Fig. 8):
//! one straight lane, 6 m wide, built from laps of the terrain kinds the envs train on: flat
//! ground, rough ground, the Table II slope up and down, and the Table II stairs up and down.
//!
//! A lap is [`LAP_M`] long and ends at the height it started, so a course of any length is laps
//! end to end (the last one cut where the course ends) with a flat run-up and run-out.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{HeightGrid, TerrainConfig};

/// Length of one lap, m.
pub const LAP_M: f32 = 65.0;

/// Flat run-up before the course and run-out after it, m.
pub const RUN_UP_M: f32 = 3.0;

/// Width of the lane, m (the robots walk along its middle, y = 3).
pub const WIDTH_M: f32 = 6.0;

/// Where the rough ground lies within a lap, m.
const ROUGH: (f32, f32) = (10.0, 25.0);
/// Where the slope starts (up), its flat top and its way down, m; each ramp is 6 m long.
const SLOPE_START_M: f32 = 25.0;
const RAMP_M: f32 = 6.0;
const TOP_M: f32 = 3.0;
/// Where the stairs start (up, a 3 m landing, down), m; each flight has `FLIGHT_STEPS` treads.
const STAIRS_START_M: f32 = 45.0;
const FLIGHT_STEPS: f32 = 8.0;

/// The kind of ground at `along` metres into a lap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LapSection {
    /// Flat ground.
    Flat,
    /// Flat ground with +-`nearly_flat_roughness_m` noise.
    Rough,
    /// The slope (up, top or down).
    Slope,
    /// The stairs (up, landing or down).
    Stairs,
}

/// The section at `along` metres into a lap.
pub fn lap_section(along: f32, config: &TerrainConfig) -> LapSection {
    let slope_end = SLOPE_START_M + 2.0 * RAMP_M + TOP_M;
    let stairs_end = STAIRS_START_M + 2.0 * FLIGHT_STEPS * config.stairs_tread_m + TOP_M;
    if (ROUGH.0..ROUGH.1).contains(&along) {
        LapSection::Rough
    } else if (SLOPE_START_M..slope_end).contains(&along) {
        LapSection::Slope
    } else if (STAIRS_START_M..stairs_end).contains(&along) {
        LapSection::Stairs
    } else {
        LapSection::Flat
    }
}

/// Height of the lap's profile at `along` metres into it (without the rough ground's noise), m.
pub fn lap_height(along: f32, config: &TerrainConfig) -> f32 {
    let along = along.rem_euclid(LAP_M);
    let gradient = config.slope_deg.to_radians().tan();
    let into_slope = along - SLOPE_START_M;
    let slope = if (0.0..RAMP_M).contains(&into_slope) {
        into_slope * gradient
    } else if (RAMP_M..RAMP_M + TOP_M).contains(&into_slope) {
        RAMP_M * gradient
    } else if (RAMP_M + TOP_M..2.0 * RAMP_M + TOP_M).contains(&into_slope) {
        (2.0 * RAMP_M + TOP_M - into_slope) * gradient
    } else {
        0.0
    };
    let tread = config.stairs_tread_m;
    let flight = FLIGHT_STEPS * tread;
    let into_stairs = along - STAIRS_START_M;
    // A step rises at the start of each tread going up, and drops at the end of each going down.
    let treads = if (0.0..flight).contains(&into_stairs) {
        ((into_stairs + 1e-4) / tread).floor() + 1.0
    } else if (flight..flight + TOP_M).contains(&into_stairs) {
        FLIGHT_STEPS
    } else if (flight + TOP_M..2.0 * flight + TOP_M).contains(&into_stairs) {
        FLIGHT_STEPS - ((into_stairs - flight - TOP_M + 1e-4) / tread).floor() - 1.0
    } else {
        0.0
    };
    slope + treads.clamp(0.0, FLIGHT_STEPS) * config.stairs_rise_m
}

/// The course's vertex grid and spawn origin: the run-up, `length_m` of laps, the run-out.
pub(super) fn build(config: &TerrainConfig, length_m: f32, rng: &mut ChaCha8Rng) -> (HeightGrid, [f32; 3]) {
    let scale = config.horizontal_scale;
    let nx = ((2.0 * RUN_UP_M + length_m) / scale).round() as usize + 1;
    let ny = (WIDTH_M / scale).round() as usize + 1;
    let quantum = config.vertical_scale;
    let mut heights = vec![0.0f32; nx * ny];
    for ix in 0..nx {
        let along = (ix as f32 * scale - RUN_UP_M).clamp(0.0, length_m);
        let base = lap_height(along, config);
        let on_course = along > 0.0 && along < length_m;
        let rough = on_course && lap_section(along.rem_euclid(LAP_M), config) == LapSection::Rough;
        for iy in 0..ny {
            let noise = if rough {
                rng.random_range(-config.nearly_flat_roughness_m..=config.nearly_flat_roughness_m)
            } else {
                0.0
            };
            heights[ix + iy * nx] = ((base + noise) / quantum).round() * quantum;
        }
    }
    (HeightGrid { nx, ny, scale, heights }, [RUN_UP_M / 2.0, WIDTH_M / 2.0, 0.0])
}
