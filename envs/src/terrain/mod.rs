//! Terrains: the legged_gym curriculum grid, flat and nearly flat ground, and the evaluation courses.
//!
//! Every terrain is a height function `h(x, y)` (world frame, z up) that agrees exactly with the
//! rapier heightfield the robots collide with: both interpolate the same vertices on the same
//! triangles, so the height scan needs no ray casts.

mod generate;
pub mod long_course;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::{ColliderBuilder, SharedShape};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

pub use generate::{TileKind, COURSE_WIDTH_M};

/// Which terrain to build.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TerrainKind {
    /// An infinite plane at z = 0.
    Flat,
    /// The paper's nearly flat ground: +-2 cm roughness and slopes up to 5 degrees, on a grid of tiles.
    NearlyFlat,
    /// legged_gym's curriculum grid: rows are difficulty levels, columns terrain types.
    Grid,
    /// Evaluation course: 0.1 m rise, 0.3 m tread stairs up, 6 m long.
    StairsCourse,
    /// Evaluation course: a 20 degree slope up, 6 m long.
    SlopeCourse,
    /// Evaluation course: `long_course_length_m` of laps of flat, rough, slope and stairs ground
    /// (up and down), one straight 6 m lane (`long_course`).
    LongCourse,
}

impl TerrainKind {
    /// Every kind, in declaration order.
    pub const ALL: [TerrainKind; 6] = [
        TerrainKind::Flat,
        TerrainKind::NearlyFlat,
        TerrainKind::Grid,
        TerrainKind::StairsCourse,
        TerrainKind::SlopeCourse,
        TerrainKind::LongCourse,
    ];

    /// The kind's name in configs and reports (`flat`, `nearly_flat`, `grid`, `stairs_course`, `slope_course`).
    pub fn name(self) -> &'static str {
        match self {
            TerrainKind::Flat => "flat",
            TerrainKind::NearlyFlat => "nearly_flat",
            TerrainKind::Grid => "grid",
            TerrainKind::StairsCourse => "stairs_course",
            TerrainKind::SlopeCourse => "slope_course",
            TerrainKind::LongCourse => "long_course",
        }
    }

    /// The kind of a name (`None` for an unknown one).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|kind| kind.name() == name)
    }
}

/// Terrain configuration (legged_gym's numbers by default: 8 m tiles, 10 levels x 20 columns;
/// each field's doc gives its default).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TerrainConfig {
    /// What to build.
    pub kind: TerrainKind,
    /// Seed of the terrain generator (independent of the env seed).
    pub seed: u64,
    /// Difficulty levels (grid rows), 10.
    pub num_levels: usize,
    /// Grid columns, 20.
    pub num_columns: usize,
    /// Tile edge, m (8).
    pub tile_size_m: f32,
    /// Horizontal resolution, m (0.1).
    pub horizontal_scale: f32,
    /// Vertical quantum, m (0.005).
    pub vertical_scale: f32,
    /// Flat border around the grid, m (25).
    pub border_m: f32,
    /// Column proportions: smooth slope, rough slope, stairs up, stairs down, discrete obstacles.
    pub proportions: [f32; 5],
    /// Highest level an env starts on (5).
    pub max_initial_level: usize,
    /// Nearly flat roughness amplitude, m (0.02, paper).
    pub nearly_flat_roughness_m: f32,
    /// Nearly flat maximum slope, degrees (5, paper).
    pub nearly_flat_max_slope_deg: f32,
    /// Course length, m (6, paper).
    pub course_length_m: f32,
    /// Stairs course rise, m (0.1, paper).
    pub stairs_rise_m: f32,
    /// Stairs course tread, m (0.3, paper).
    pub stairs_tread_m: f32,
    /// Slope course angle, degrees (20, paper); the long course's slopes too.
    pub slope_deg: f32,
    /// Long course length, m (650, the paper's hardware walk).
    pub long_course_length_m: f32,
    /// Ground friction coefficient (1.0); the robot's is randomised.
    pub friction: f32,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        Self {
            kind: TerrainKind::Grid,
            seed: 0,
            num_levels: 10,
            num_columns: 20,
            tile_size_m: 8.0,
            horizontal_scale: 0.1,
            vertical_scale: 0.005,
            border_m: 25.0,
            proportions: [0.1, 0.1, 0.35, 0.25, 0.2],
            max_initial_level: 5,
            nearly_flat_roughness_m: 0.02,
            nearly_flat_max_slope_deg: 5.0,
            course_length_m: 6.0,
            stairs_rise_m: 0.1,
            stairs_tread_m: 0.3,
            slope_deg: 20.0,
            long_course_length_m: 650.0,
            friction: 1.0,
        }
    }
}

impl TerrainConfig {
    /// A flat-ground configuration.
    pub fn flat() -> Self {
        Self { kind: TerrainKind::Flat, ..Self::default() }
    }

    /// The kind of tile in grid column `column`, as [`Terrain::build`] lays it out (the plane is
    /// `Flat`, an evaluation course `Course`), without building the terrain.
    pub fn column_kind(&self, column: usize) -> TileKind {
        match self.kind {
            TerrainKind::Flat => TileKind::Flat,
            TerrainKind::Grid | TerrainKind::NearlyFlat => generate::column_kind(self, column),
            TerrainKind::StairsCourse | TerrainKind::SlopeCourse | TerrainKind::LongCourse => TileKind::Course,
        }
    }

    /// Checks ranges; names the field at fault.
    pub fn validate(&self) -> Result<()> {
        if self.num_levels == 0 || self.num_columns == 0 {
            return Err(invalid("terrain.num_levels", "levels and columns must be at least 1"));
        }
        if !(self.horizontal_scale > 0.0) || !(self.vertical_scale > 0.0) {
            return Err(invalid("terrain.horizontal_scale", "scales must be positive"));
        }
        if !(self.tile_size_m >= 4.0 * self.horizontal_scale) {
            return Err(invalid("terrain.tile_size_m", "a tile needs at least 4 cells"));
        }
        if !(self.border_m >= 0.0) {
            return Err(invalid("terrain.border_m", "must be non-negative"));
        }
        if self.proportions.iter().any(|value| !(*value >= 0.0)) || self.proportions.iter().sum::<f32>() <= 0.0 {
            return Err(invalid("terrain.proportions", "must be non-negative with a positive sum"));
        }
        if self.max_initial_level >= self.num_levels {
            return Err(invalid("terrain.max_initial_level", "must be below num_levels"));
        }
        if !(self.friction > 0.0) {
            return Err(invalid("terrain.friction", "must be positive"));
        }
        if !(self.stairs_tread_m > 0.0) || !(self.course_length_m > 0.0) {
            return Err(invalid("terrain.stairs_tread_m", "course sizes must be positive"));
        }
        if !(self.long_course_length_m > 0.0 && self.long_course_length_m <= 5000.0) {
            return Err(invalid("terrain.long_course_length_m", "must be in (0, 5000] m"));
        }
        Ok(())
    }
}

/// A vertex grid of heights; vertex (ix, iy) sits at (ix * scale, iy * scale) in the world.
#[derive(Debug, Clone)]
pub struct HeightGrid {
    /// Vertices along x.
    pub nx: usize,
    /// Vertices along y.
    pub ny: usize,
    /// Spacing between vertices, m.
    pub scale: f32,
    /// Heights, m, index `ix + iy * nx`.
    pub heights: Vec<f32>,
}

impl HeightGrid {
    /// Height at vertex (ix, iy), m.
    #[inline]
    pub fn vertex(&self, ix: usize, iy: usize) -> f32 {
        self.heights[ix + iy * self.nx]
    }

    /// Height at (x, y), m, on the heightfield's triangles; clamped to the grid's edge outside it.
    ///
    /// Cell (i, j) is split along the diagonal from vertex (i+1, j) to (i, j+1), as parry does.
    pub fn height_at(&self, x: f32, y: f32) -> f32 {
        let max_x = (self.nx - 1) as f32;
        let max_y = (self.ny - 1) as f32;
        let gx = (x / self.scale).clamp(0.0, max_x);
        let gy = (y / self.scale).clamp(0.0, max_y);
        let ix = (gx.floor() as usize).min(self.nx - 2);
        let iy = (gy.floor() as usize).min(self.ny - 2);
        let u = gx - ix as f32;
        let v = gy - iy as f32;
        let h00 = self.vertex(ix, iy);
        let h10 = self.vertex(ix + 1, iy);
        let h01 = self.vertex(ix, iy + 1);
        let h11 = self.vertex(ix + 1, iy + 1);
        if u + v <= 1.0 {
            h00 + u * (h10 - h00) + v * (h01 - h00)
        } else {
            h11 + (1.0 - u) * (h01 - h11) + (1.0 - v) * (h10 - h11)
        }
    }

    /// World extent along x and y, m.
    pub fn extent(&self) -> (f32, f32) {
        ((self.nx - 1) as f32 * self.scale, (self.ny - 1) as f32 * self.scale)
    }
}

/// A built terrain: its surface, the spawn origins of its tiles, and the collider shape.
#[derive(Debug, Clone)]
pub struct Terrain {
    /// The configuration it was built from.
    pub config: TerrainConfig,
    /// `None` for the infinite plane.
    pub grid: Option<HeightGrid>,
    /// Spawn origin of tile (level, column), world frame, m; index `level * columns + column`.
    origins: Vec<[f32; 3]>,
    /// Kind of each column.
    pub column_kinds: Vec<TileKind>,
    levels: usize,
    columns: usize,
}

impl Terrain {
    /// Builds the terrain deterministically from its configuration and seed.
    pub fn build(config: &TerrainConfig) -> Result<Self> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        match config.kind {
            TerrainKind::Flat => Ok(Self {
                config: config.clone(),
                grid: None,
                origins: vec![[0.0, 0.0, 0.0]],
                column_kinds: vec![TileKind::Flat],
                levels: 1,
                columns: 1,
            }),
            TerrainKind::Grid | TerrainKind::NearlyFlat => {
                let built = generate::build_grid(config, &mut rng);
                Ok(Self {
                    config: config.clone(),
                    grid: Some(built.grid),
                    origins: built.origins,
                    column_kinds: built.column_kinds,
                    levels: config.num_levels,
                    columns: config.num_columns,
                })
            }
            TerrainKind::StairsCourse | TerrainKind::SlopeCourse | TerrainKind::LongCourse => {
                let (grid, origin) = match config.kind {
                    TerrainKind::LongCourse => long_course::build(config, config.long_course_length_m, &mut rng),
                    _ => generate::build_course(config),
                };
                Ok(Self {
                    config: config.clone(),
                    grid: Some(grid),
                    origins: vec![origin],
                    column_kinds: vec![TileKind::Course],
                    levels: 1,
                    columns: 1,
                })
            }
        }
    }

    /// Terrain height at world (x, y), m.
    #[inline]
    pub fn height_at(&self, x: f32, y: f32) -> f32 {
        match &self.grid {
            Some(grid) => grid.height_at(x, y),
            None => 0.0,
        }
    }

    /// Number of difficulty levels (rows).
    pub fn num_levels(&self) -> usize {
        self.levels
    }

    /// Number of columns (terrain types).
    pub fn num_columns(&self) -> usize {
        self.columns
    }

    /// Spawn origin of a tile, m; level and column are clamped to the grid.
    pub fn origin(&self, level: usize, column: usize) -> [f32; 3] {
        let level = level.min(self.levels - 1);
        let column = column.min(self.columns - 1);
        self.origins[level * self.columns + column]
    }

    /// The rapier collider of the ground; heightfields share one `Arc`ed shape across worlds.
    pub fn collider_shape(&self) -> Option<(SharedShape, [f32; 3])> {
        let grid = self.grid.as_ref()?;
        Some(generate::heightfield_shape(grid))
    }

    /// A collider builder for the ground (plane or heightfield).
    pub fn collider_builder(&self, shape: Option<&(SharedShape, [f32; 3])>) -> ColliderBuilder {
        generate::ground_collider(shape, self.config.friction)
    }
}

#[cfg(test)]
mod tests;
