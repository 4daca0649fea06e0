//! Height generation, ported from legged_gym's `terrain_utils.py` and `terrain.py`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::utils::Array2;
use rapier3d::prelude::{CoefficientCombineRule, ColliderBuilder, SharedShape};
use serde::{Deserialize, Serialize};

use super::{HeightGrid, TerrainConfig, TerrainKind};

/// Terrain type of a grid column.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TileKind {
    /// The infinite plane.
    Flat,
    /// Pyramid slope (half of these columns are pits).
    SmoothSlope,
    /// Pyramid slope plus +-5 cm noise.
    RoughSlope,
    /// Pyramid pit: the robot climbs out.
    StairsUp,
    /// Pyramid: the robot climbs down.
    StairsDown,
    /// Random rectangular blocks.
    DiscreteObstacles,
    /// The paper's nearly flat tile.
    NearlyFlat,
    /// An evaluation course.
    Course,
}

impl TileKind {
    /// The kind's name in metrics and reports (`stairs_up`, ...; as serde writes it).
    pub fn name(self) -> &'static str {
        match self {
            TileKind::Flat => "flat",
            TileKind::SmoothSlope => "smooth_slope",
            TileKind::RoughSlope => "rough_slope",
            TileKind::StairsUp => "stairs_up",
            TileKind::StairsDown => "stairs_down",
            TileKind::DiscreteObstacles => "discrete_obstacles",
            TileKind::NearlyFlat => "nearly_flat",
            TileKind::Course => "course",
        }
    }
}

/// Width of the terrain-trial courses, m; the robots spawn on its middle line.
pub const COURSE_WIDTH_M: f32 = 8.0;

/// A generated grid and its tile origins.
pub(super) struct BuiltGrid {
    pub grid: HeightGrid,
    pub origins: Vec<[f32; 3]>,
    pub column_kinds: Vec<TileKind>,
}

/// Tile heights in metres, index `ix + iy * n` over an n x n tile (n = tile pixels).
struct Tile {
    n: usize,
    heights: Vec<f32>,
}

impl Tile {
    fn new(n: usize) -> Self {
        Self { n, heights: vec![0.0; n * n] }
    }
    fn at(&mut self, ix: usize, iy: usize) -> &mut f32 {
        &mut self.heights[ix + iy * self.n]
    }
}

/// Column kind from legged_gym's cumulative proportions (`choice = column / columns + 0.001`).
pub(super) fn column_kind(config: &TerrainConfig, column: usize) -> TileKind {
    if config.kind == TerrainKind::NearlyFlat {
        return TileKind::NearlyFlat;
    }
    let sum: f32 = config.proportions.iter().sum();
    let choice = column as f32 / config.num_columns as f32 + 0.001;
    let mut cumulative = 0.0;
    let kinds = [
        TileKind::SmoothSlope,
        TileKind::RoughSlope,
        TileKind::StairsUp,
        TileKind::StairsDown,
        TileKind::DiscreteObstacles,
    ];
    for (kind, proportion) in kinds.iter().zip(config.proportions) {
        cumulative += proportion / sum;
        if choice < cumulative {
            return *kind;
        }
    }
    TileKind::DiscreteObstacles
}

/// Pyramid slope of legged_gym (`pyramid_sloped_terrain`), heights added to the tile.
fn pyramid_slope(tile: &mut Tile, slope: f32, platform_m: f32, scale: f32) {
    let n = tile.n;
    let center = (n / 2) as f32;
    let max_height = slope * scale * (n as f32 / 2.0);
    for iy in 0..n {
        let yy = (center - (center - iy as f32).abs()) / center;
        for ix in 0..n {
            let xx = (center - (center - ix as f32).abs()) / center;
            *tile.at(ix, iy) += max_height * xx * yy;
        }
    }
    let half_platform = (platform_m / scale / 2.0) as usize;
    let corner = n / 2 - half_platform;
    let platform_height = *tile.at(corner, corner);
    let (low, high) = (platform_height.min(0.0), platform_height.max(0.0));
    for value in &mut tile.heights {
        *value = value.clamp(low, high);
    }
}

/// Uniform noise on a coarse grid, bilinearly interpolated (`random_uniform_terrain`).
fn uniform_noise(tile: &mut Tile, amplitude: f32, step: f32, coarse_m: f32, scale: f32, rng: &mut ChaCha8Rng) {
    let n = tile.n;
    let coarse = ((n as f32 * scale / coarse_m) as usize).max(1) + 1;
    let levels = ((2.0 * amplitude / step).round() as i32).max(1);
    let samples: Vec<f32> =
        (0..coarse * coarse).map(|_| -amplitude + step * rng.random_range(0..=levels) as f32).collect();
    let ratio = (coarse - 1) as f32 / (n - 1).max(1) as f32;
    for iy in 0..n {
        for ix in 0..n {
            let (gx, gy) = (ix as f32 * ratio, iy as f32 * ratio);
            let (cx, cy) = ((gx as usize).min(coarse - 2), (gy as usize).min(coarse - 2));
            let (u, v) = (gx - cx as f32, gy - cy as f32);
            let sample = |x: usize, y: usize| samples[x + y * coarse];
            let value = (1.0 - u) * (1.0 - v) * sample(cx, cy)
                + u * (1.0 - v) * sample(cx + 1, cy)
                + (1.0 - u) * v * sample(cx, cy + 1)
                + u * v * sample(cx + 1, cy + 1);
            *tile.at(ix, iy) += value;
        }
    }
}

/// Concentric stairs (`pyramid_stairs_terrain`); negative `step_height` makes a pit.
fn pyramid_stairs(tile: &mut Tile, step_width_m: f32, step_height: f32, platform_m: f32, scale: f32) {
    let n = tile.n;
    let step = ((step_width_m / scale) as usize).max(1);
    let platform = (platform_m / scale) as usize;
    let (mut start, mut stop) = (0usize, n);
    let mut height = 0.0;
    while stop > start + platform && stop - start > 2 * step {
        start += step;
        stop -= step;
        height += step_height;
        for iy in start..stop {
            for ix in start..stop {
                *tile.at(ix, iy) = height;
            }
        }
    }
}

/// Random rectangles of +-h and +-h/2 (`discrete_obstacles_terrain`), with a clear platform.
fn discrete_obstacles(tile: &mut Tile, height: f32, platform_m: f32, scale: f32, rng: &mut ChaCha8Rng) {
    let n = tile.n;
    let (min_size, max_size) = ((1.0 / scale) as usize, (2.0 / scale) as usize);
    let heights = [-height, -height / 2.0, height / 2.0, height];
    for _ in 0..20 {
        let width = rng.random_range(min_size..max_size).min(n - 1);
        let length = rng.random_range(min_size..max_size).min(n - 1);
        let start_x = rng.random_range(0..n - width);
        let start_y = rng.random_range(0..n - length);
        let value = heights[rng.random_range(0..heights.len())];
        for iy in start_y..start_y + length {
            for ix in start_x..start_x + width {
                *tile.at(ix, iy) = value;
            }
        }
    }
    let platform = (platform_m / scale) as usize;
    let (low, high) = ((n - platform) / 2, (n + platform) / 2);
    for iy in low..high {
        for ix in low..high {
            *tile.at(ix, iy) = 0.0;
        }
    }
}

/// Heights of one tile for a difficulty in [0, 1) (legged_gym `make_terrain`).
fn make_tile(kind: TileKind, difficulty: f32, config: &TerrainConfig, rng: &mut ChaCha8Rng) -> Tile {
    let scale = config.horizontal_scale;
    let mut tile = Tile::new((config.tile_size_m / scale).round() as usize);
    let slope = 0.4 * difficulty;
    match kind {
        TileKind::SmoothSlope => {
            let sign = if rng.random_bool(0.5) { -1.0 } else { 1.0 };
            pyramid_slope(&mut tile, sign * slope, 3.0, scale);
        }
        TileKind::RoughSlope => {
            let sign = if rng.random_bool(0.5) { -1.0 } else { 1.0 };
            pyramid_slope(&mut tile, sign * slope, 3.0, scale);
            uniform_noise(&mut tile, 0.05, 0.005, 0.2, scale, rng);
        }
        TileKind::StairsUp => pyramid_stairs(&mut tile, 0.31, -(0.05 + 0.18 * difficulty), 3.0, scale),
        TileKind::StairsDown => pyramid_stairs(&mut tile, 0.31, 0.05 + 0.18 * difficulty, 3.0, scale),
        TileKind::DiscreteObstacles => discrete_obstacles(&mut tile, 0.05 + 0.2 * difficulty, 3.0, scale, rng),
        TileKind::NearlyFlat => {
            let max_slope = config.nearly_flat_max_slope_deg.to_radians().tan();
            let slope = rng.random_range(-max_slope..=max_slope);
            pyramid_slope(&mut tile, slope, 3.0, scale);
            let amplitude = config.nearly_flat_roughness_m;
            uniform_noise(&mut tile, amplitude, config.vertical_scale, 0.2, scale, rng);
        }
        TileKind::Flat | TileKind::Course => {}
    }
    tile
}

fn quantise(value: f32, quantum: f32) -> f32 {
    (value / quantum).round() * quantum
}

/// The curriculum (or nearly flat) grid with its border; tile (level, column) spans
/// x in border + [level, level + 1) * tile and y in border + [column, column + 1) * tile.
pub(super) fn build_grid(config: &TerrainConfig, rng: &mut ChaCha8Rng) -> BuiltGrid {
    let scale = config.horizontal_scale;
    let tile_px = (config.tile_size_m / scale).round() as usize;
    let border_px = (config.border_m / scale).round() as usize;
    let nx = config.num_levels * tile_px + 2 * border_px + 1;
    let ny = config.num_columns * tile_px + 2 * border_px + 1;
    let mut heights = vec![0.0f32; nx * ny];
    let mut origins = Vec::with_capacity(config.num_levels * config.num_columns);
    let column_kinds: Vec<TileKind> = (0..config.num_columns).map(|column| column_kind(config, column)).collect();
    let base_seed: u64 = rng.random();
    for level in 0..config.num_levels {
        for (column, kind) in column_kinds.iter().enumerate() {
            let tile_seed = base_seed ^ ((level as u64) << 32 | column as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let mut tile_rng = ChaCha8Rng::seed_from_u64(tile_seed);
            let difficulty = level as f32 / config.num_levels as f32;
            let tile = make_tile(*kind, difficulty, config, &mut tile_rng);
            let (x0, y0) = (border_px + level * tile_px, border_px + column * tile_px);
            for iy in 0..tile_px {
                for ix in 0..tile_px {
                    let value = quantise(tile.heights[ix + iy * tile_px], config.vertical_scale);
                    heights[(x0 + ix) + (y0 + iy) * nx] = value;
                }
            }
            // legged_gym: origin z is the highest point within 1 m of the tile centre.
            let (cx, cy) = (x0 + tile_px / 2, y0 + tile_px / 2);
            let reach = (1.0 / scale) as usize;
            let mut top = f32::MIN;
            for iy in cy - reach..cy + reach {
                for ix in cx - reach..cx + reach {
                    top = top.max(heights[ix + iy * nx]);
                }
            }
            origins.push([cx as f32 * scale, cy as f32 * scale, top]);
        }
    }
    BuiltGrid { grid: HeightGrid { nx, ny, scale, heights }, origins, column_kinds }
}

/// An evaluation course: 3 m flat run-up, the 6 m obstacle, 3 m flat top; uniform across y.
pub(super) fn build_course(config: &TerrainConfig) -> (HeightGrid, [f32; 3]) {
    let scale = config.horizontal_scale;
    let run_up = 3.0;
    let length = run_up + config.course_length_m + 3.0 + 2.0;
    let width = COURSE_WIDTH_M;
    let nx = (length / scale).round() as usize + 1;
    let ny = (width / scale).round() as usize + 1;
    let rise = match config.kind {
        TerrainKind::StairsCourse => config.stairs_rise_m,
        _ => 0.0,
    };
    let profile: Vec<f32> = (0..nx)
        .map(|ix| {
            let along = (ix as f32 * scale - run_up).clamp(0.0, config.course_length_m);
            if config.kind == TerrainKind::StairsCourse {
                // A step rises at the start of each tread: x = 0, 0.3, ...; the top stays level.
                let steps = ((along + 1e-4) / config.stairs_tread_m).floor() + if along > 0.0 { 1.0 } else { 0.0 };
                let max_steps = (config.course_length_m / config.stairs_tread_m).round();
                rise * steps.min(max_steps)
            } else {
                quantise(along * config.slope_deg.to_radians().tan(), config.vertical_scale)
            }
        })
        .collect();
    let mut heights = vec![0.0f32; nx * ny];
    for iy in 0..ny {
        heights[iy * nx..(iy + 1) * nx].copy_from_slice(&profile);
    }
    let origin = [1.5, width / 2.0, 0.0];
    (HeightGrid { nx, ny, scale, heights }, origin)
}

/// The parry heightfield of a grid and its world translation. parry's heightfield is Y-up with rows
/// along its local z; the rotation maps local (x, y, z) to world (y, z, x), so rows run along world x.
pub(super) fn heightfield_shape(grid: &HeightGrid) -> (SharedShape, [f32; 3]) {
    let array = Array2::new(grid.nx, grid.ny, grid.heights.clone());
    let (extent_x, extent_y) = grid.extent();
    let shape = SharedShape::heightfield(array, Vector::new(extent_y, 1.0, extent_x));
    (shape, [extent_x / 2.0, extent_y / 2.0, 0.0])
}

/// Rotation from the heightfield's local frame to the z-up world frame.
pub(super) fn heightfield_rotation() -> Rotation {
    let matrix = rapier3d::math::Mat3::from_cols(Vector::Y, Vector::Z, Vector::X);
    Rotation::from_mat3(&matrix)
}

/// The ground collider: a half-space for flat ground, else the shared heightfield.
pub(super) fn ground_collider(shape: Option<&(SharedShape, [f32; 3])>, friction: f32) -> ColliderBuilder {
    let builder = match shape {
        None => ColliderBuilder::new(SharedShape::halfspace(Vector::Z)),
        Some((shape, translation)) => ColliderBuilder::new(shape.clone()).position(Pose::from_parts(
            Vector::new(translation[0], translation[1], translation[2]),
            heightfield_rotation(),
        )),
    };
    builder.friction(friction).friction_combine_rule(CoefficientCombineRule::Multiply)
}
