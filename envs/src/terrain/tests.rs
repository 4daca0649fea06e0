use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Vector};
use rapier3d::parry::query::Ray;

use super::*;

fn small_grid() -> TerrainConfig {
    TerrainConfig { num_levels: 3, num_columns: 5, border_m: 2.0, max_initial_level: 2, ..TerrainConfig::default() }
}

#[test]
fn height_function_agrees_with_the_collision_heightfield() {
    // Independent reference: parry's own ray cast against the rotated heightfield.
    let terrain = Terrain::build(&small_grid()).unwrap();
    let (shape, translation) = terrain.collider_shape().unwrap();
    let pose =
        Pose::from_parts(Vector::new(translation[0], translation[1], translation[2]), generate::heightfield_rotation());
    let (extent_x, extent_y) = terrain.grid.as_ref().unwrap().extent();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = 0.0f32;
    for _ in 0..2000 {
        // Offset 1 mm from vertices (parry's heightfield ray casts exactly through a vertex can miss it).
        let x = rng.random_range(0.0..extent_x) + 0.001;
        let y = rng.random_range(0.0..extent_y) + 0.001;
        let ray = Ray::new(Vector::new(x, y, 10.0), Vector::new(0.0, 0.0, -1.0));
        let Some(time) = shape.cast_ray(&pose, &ray, 100.0, true) else { continue };
        worst = worst.max(((10.0 - time) - terrain.height_at(x, y)).abs());
    }
    assert!(worst < 1e-4, "height function differs from the heightfield by {worst} m");
}

#[test]
fn terrain_is_deterministic_from_its_seed() {
    let first = Terrain::build(&small_grid()).unwrap();
    let second = Terrain::build(&small_grid()).unwrap();
    assert_eq!(first.grid.as_ref().unwrap().heights, second.grid.as_ref().unwrap().heights);
    let other = Terrain::build(&TerrainConfig { seed: 1, ..small_grid() }).unwrap();
    assert_ne!(first.grid.as_ref().unwrap().heights, other.grid.as_ref().unwrap().heights);
}

#[test]
fn columns_follow_the_proportions() {
    let terrain = Terrain::build(&TerrainConfig {
        num_levels: 1,
        num_columns: 20,
        border_m: 0.0,
        max_initial_level: 0,
        ..TerrainConfig::default()
    })
    .unwrap();
    let count = |kind| terrain.column_kinds.iter().filter(|candidate| **candidate == kind).count();
    // legged_gym proportions [0.1, 0.1, 0.35, 0.25, 0.2] of 20 columns.
    assert_eq!(count(TileKind::SmoothSlope), 2);
    assert_eq!(count(TileKind::RoughSlope), 2);
    assert_eq!(count(TileKind::StairsUp), 7);
    assert_eq!(count(TileKind::StairsDown), 5);
    assert_eq!(count(TileKind::DiscreteObstacles), 4);
}

#[test]
fn the_config_names_each_columns_kind_as_the_built_terrain_lays_it_out() {
    let config = TerrainConfig {
        num_levels: 2,
        num_columns: 20,
        border_m: 0.0,
        max_initial_level: 1,
        ..TerrainConfig::default()
    };
    let terrain = Terrain::build(&config).unwrap();
    let from_config: Vec<TileKind> = (0..20).map(|column| config.column_kind(column)).collect();
    assert_eq!(from_config, terrain.column_kinds);
    assert_eq!(TerrainConfig::flat().column_kind(3), TileKind::Flat);
    let course = TerrainConfig { kind: TerrainKind::StairsCourse, ..config };
    assert_eq!(course.column_kind(0), TileKind::Course);
    assert_eq!(TileKind::StairsUp.name(), "stairs_up");
    assert_eq!(serde_json::to_string(&TileKind::DiscreteObstacles).unwrap(), "\"discrete_obstacles\"");
}

#[test]
fn stairs_step_height_grows_with_level() {
    let config = TerrainConfig { num_levels: 10, num_columns: 20, border_m: 0.0, ..TerrainConfig::default() };
    let terrain = Terrain::build(&config).unwrap();
    let column = terrain.column_kinds.iter().position(|kind| *kind == TileKind::StairsDown).unwrap();
    for level in [0usize, 5, 9] {
        let origin = terrain.origin(level, column);
        // Walk out from the platform edge along x: the first drop is one step (0.05 + 0.18 d).
        let expected = 0.05 + 0.18 * level as f32 / 10.0;
        let top = terrain.height_at(origin[0], origin[1]);
        let mut drops = Vec::new();
        let mut last = top;
        for index in 0..40 {
            let height = terrain.height_at(origin[0] + 1e-4 + 0.1 * index as f32, origin[1] + 1e-4);
            if (last - height) > 0.01 {
                drops.push(last - height);
            }
            last = height;
        }
        assert!(!drops.is_empty(), "no steps at level {level}");
        for drop in drops {
            assert!((drop - expected).abs() <= 0.0051, "level {level}: step {drop} vs {expected}");
        }
    }
}

#[test]
fn evaluation_courses_have_the_papers_geometry() {
    let stairs =
        Terrain::build(&TerrainConfig { kind: TerrainKind::StairsCourse, ..TerrainConfig::default() }).unwrap();
    let origin = stairs.origin(0, 0);
    assert_eq!(stairs.height_at(origin[0], origin[1]), 0.0);
    // 6 m of 0.3 m treads with 0.1 m rises: 2 m at the top, 0.1 m per tread in between.
    assert!((stairs.height_at(3.0 + 6.0 + 1.0, 4.0) - 2.0).abs() < 1e-5);
    assert!((stairs.height_at(3.0 + 0.35, 4.0) - 0.2).abs() < 1e-5);
    assert!((stairs.height_at(3.0 + 0.65, 4.0) - 0.3).abs() < 1e-5);
    let slope = Terrain::build(&TerrainConfig { kind: TerrainKind::SlopeCourse, ..TerrainConfig::default() }).unwrap();
    let rise = slope.height_at(3.0 + 5.0, 4.0) - slope.height_at(3.0 + 1.0, 4.0);
    let angle = (rise / 4.0).atan().to_degrees();
    assert!((angle - 20.0).abs() < 0.2, "slope {angle} deg");
}

#[test]
fn nearly_flat_stays_within_the_papers_bounds() {
    let config = TerrainConfig {
        kind: TerrainKind::NearlyFlat,
        num_levels: 2,
        num_columns: 4,
        border_m: 0.0,
        max_initial_level: 1,
        ..TerrainConfig::default()
    };
    let terrain = Terrain::build(&config).unwrap();
    let grid = terrain.grid.as_ref().unwrap();
    let max_slope = 5f32.to_radians().tan();
    // Each tile: pyramid of at most 5 deg (4 m half-width) plus at most 2 cm noise.
    let bound = max_slope * 4.0 + 0.02 + 0.005;
    assert!(grid.heights.iter().all(|height| height.abs() <= bound));
    let roughest = grid.heights.windows(2).map(|pair| (pair[1] - pair[0]).abs()).fold(0.0f32, f32::max);
    assert!(roughest < 0.06, "neighbour difference {roughest}");
}

#[test]
fn bad_config_names_the_field() {
    let error = Terrain::build(&TerrainConfig { max_initial_level: 10, ..TerrainConfig::default() }).unwrap_err();
    assert!(error.to_string().contains("terrain.max_initial_level"), "{error}");
}

#[test]
fn the_long_course_climbs_and_descends_the_table_two_obstacles_in_every_lap() {
    use super::long_course::{lap_height, LAP_M, RUN_UP_M, WIDTH_M};
    let config =
        TerrainConfig { kind: TerrainKind::LongCourse, long_course_length_m: 130.0, ..TerrainConfig::default() };
    let course = Terrain::build(&config).unwrap();
    let (extent_x, extent_y) = course.grid.as_ref().unwrap().extent();
    assert!((extent_x - (130.0 + 2.0 * RUN_UP_M)).abs() < 1e-3 && (extent_y - WIDTH_M).abs() < 1e-3);
    let origin = course.origin(0, 0);
    assert_eq!(course.height_at(origin[0], origin[1]), 0.0);
    let middle = WIDTH_M / 2.0;
    for lap in 0..2 {
        let start = RUN_UP_M + lap as f32 * LAP_M;
        // The slope: 6 m at 20 degrees up to a 3 m top (6 tan 20 = 2.18 m), then down again.
        let up = course.height_at(start + 29.0, middle) - course.height_at(start + 26.0, middle);
        assert!(((up / 3.0).atan().to_degrees() - 20.0).abs() < 0.3, "lap {lap}: rise {up}");
        assert!((course.height_at(start + 32.5, middle) - 6.0 * 20f32.to_radians().tan()).abs() < 0.01);
        let down = course.height_at(start + 36.0, middle) - course.height_at(start + 39.0, middle);
        assert!((down - up).abs() < 0.02, "lap {lap}: down {down} up {up}");
        // The stairs: 8 rises of 0.1 m on 0.3 m treads to a 0.8 m landing, then 8 drops.
        assert!((course.height_at(start + 45.15, middle) - 0.1).abs() < 1e-4);
        assert!((course.height_at(start + 45.0 + 0.3 * 7.0 + 0.15, middle) - 0.8).abs() < 1e-4);
        assert!((course.height_at(start + 49.0, middle) - 0.8).abs() < 1e-4);
        assert!((course.height_at(start + 50.4 + 0.15, middle) - 0.7).abs() < 1e-4);
        assert!(course.height_at(start + 53.0, middle).abs() < 1e-4);
        // Rough ground: within +-2 cm, and not flat.
        let rough: Vec<f32> =
            (0..100).map(|index| course.height_at(start + 12.0 + 0.1 * index as f32, middle)).collect();
        assert!(rough.iter().all(|height| height.abs() <= 0.0201));
        assert!(rough.iter().any(|height| height.abs() > 0.005));
    }
    // Every lap ends where it began.
    assert_eq!(lap_height(0.0, &config), 0.0);
    assert_eq!(lap_height(LAP_M - 0.01, &config), 0.0);
    let error = Terrain::build(&TerrainConfig { long_course_length_m: -1.0, ..config }).unwrap_err();
    assert!(error.to_string().contains("terrain.long_course_length_m"), "{error}");
}
