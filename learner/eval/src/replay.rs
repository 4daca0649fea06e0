//! Replays of evaluation runs as rerun recordings (`replay.rrd`, open with `rerun replay.rrd`;
//! cargo feature `replay`).
//!
//! Entity tree, one run per VecEnv a scenario builds: `{policy}/{run}/robot_{i}/{link}` carries the
//! link's world pose (Transform3D) on the `time` timeline (seconds of simulated time, 25 Hz), and
//! under it `shape` the link's collision primitives in the link frame, coloured by its motor's
//! temperature (blue at 30 C, red at 60 C and above; the trunk grey). `{policy}/{run}/robot_{i}/`
//! `hottest_motor_c`, `command/{vx,vy,yaw}` and `speed/vx` are scalar series; `{policy}/{run}/terrain/`
//! `tile_{x}_{y}` the ground as static meshes of 4 m tiles at 0.1 m, logged as robots come near them.

use std::collections::BTreeSet;

use thermoloco_envs::env::Env;
use thermoloco_envs::robot::ColliderShape;
use thermoloco_envs::terrain::Terrain;
use thermoloco_envs::{RobotDescription, StepObserver, VecEnv};

use crate::error::{invalid, EvalError, Result};
use crate::service::MAX_REPLAY_ROBOTS;

/// Policy steps between two recorded frames (50 Hz policy: 25 Hz replay).
const FRAME_STRIDE: u64 = 2;
/// Side of a terrain tile, m.
const TILE_M: f32 = 4.0;
/// Spacing of the terrain mesh's vertices, m (the heightfield's own).
const TILE_SPACING_M: f32 = 0.1;
/// Tiles within this distance of a recorded robot are logged, m.
const TILE_REACH_M: f32 = 3.0;

/// One evaluation's recording, kept in memory until [`Replay::finish`].
pub struct Replay {
    stream: rerun::RecordingStream,
    storage: rerun::sink::MemorySinkStorage,
    robots: usize,
}

impl Replay {
    /// A recording of the first `robots` robots of every run (1 to [`MAX_REPLAY_ROBOTS`]).
    pub fn new(robots: u32) -> Result<Self> {
        if robots == 0 || robots > MAX_REPLAY_ROBOTS {
            return Err(invalid("parameters.replay_robots", format!("must be 1..={MAX_REPLAY_ROBOTS}, got {robots}")));
        }
        let (stream, storage) = rerun::RecordingStreamBuilder::new("thermoloco")
            .memory()
            .map_err(|error| EvalError::Replay(error.to_string()))?;
        Ok(Self { stream, storage, robots: robots as usize })
    }

    /// Records the first robots of `envs` under `{policy}/{run}` from its next step on.
    pub fn watch(&self, envs: &mut VecEnv, policy: &str, run: &str) {
        let path = format!("{}/{}", entity_name(policy), entity_name(run));
        let robots = self.robots.min(envs.num_envs());
        let robot = RobotDescription::a1();
        let links: Vec<String> =
            std::iter::once("trunk".to_string()).chain(robot.links.iter().map(|link| link.name.clone())).collect();
        let recorder = RunRecorder {
            stream: self.stream.clone(),
            path,
            robots,
            links,
            shapes: link_shapes(&robot),
            dt: envs.config().policy_dt(),
            tiles: BTreeSet::new(),
            logged_shapes: false,
        };
        envs.set_observer(Box::new(recorder));
    }

    /// The `.rrd` file's bytes.
    pub fn finish(self) -> Result<Vec<u8>> {
        self.stream.flush_blocking().map_err(|error| EvalError::Replay(error.to_string()))?;
        self.storage.drain_as_bytes().map_err(|error| EvalError::Replay(error.to_string()))
    }
}

/// An entity-path part: letters, digits, `-` and `_` kept, anything else `_`.
fn entity_name(text: &str) -> String {
    text.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The colour of a motor at `celsius`: blue at 30 C and below, through green to red at 60 C.
pub fn temperature_colour(celsius: f32) -> [u8; 3] {
    let t = ((celsius - 30.0) / 30.0).clamp(0.0, 1.0);
    let (red, green, blue) = if t < 0.5 { (0.0, 2.0 * t, 1.0 - 2.0 * t) } else { (2.0 * t - 1.0, 2.0 - 2.0 * t, 0.0) };
    [(red * 255.0).round() as u8, (green * 255.0).round() as u8, (blue * 255.0).round() as u8]
}

/// Records one run's robots (a [`StepObserver`] on its VecEnv).
struct RunRecorder {
    stream: rerun::RecordingStream,
    path: String,
    robots: usize,
    /// Entity names of the base ("trunk") and the 12 links, in joint order.
    links: Vec<String>,
    /// Collision primitives of the base and each link (feet included), in the link frame.
    shapes: Vec<Vec<ColliderShape>>,
    /// Policy step, s.
    dt: f32,
    /// Terrain tiles already logged, by index.
    tiles: BTreeSet<(i32, i32)>,
    logged_shapes: bool,
}

impl RunRecorder {
    fn log<T: ?Sized + rerun::AsComponents>(&self, path: String, archetype: &T, is_static: bool) {
        let result = match is_static {
            true => self.stream.log_static(path, archetype),
            false => self.stream.log(path, archetype),
        };
        if let Err(error) = result {
            tracing::warn!(%error, "replay: cannot log");
        }
    }

    fn log_shapes(&self) {
        for (link, colliders) in self.links.iter().zip(&self.shapes) {
            for index in 0..self.robots {
                for (number, shape) in colliders.iter().enumerate() {
                    let path = format!("{}/robot_{index}/{link}/shape_{number}", self.path);
                    log_collider(&self.stream, path, shape);
                }
            }
        }
    }

    fn log_tiles_near(&mut self, terrain: &Terrain, x: f32, y: f32) {
        let tile = |value: f32| (value / TILE_M).floor() as i32;
        for ix in tile(x - TILE_REACH_M)..=tile(x + TILE_REACH_M) {
            for iy in tile(y - TILE_REACH_M)..=tile(y + TILE_REACH_M) {
                if self.tiles.insert((ix, iy)) {
                    let mesh = terrain_tile(terrain, ix, iy);
                    self.log(format!("{}/terrain/tile_{ix}_{iy}", self.path), &mesh, true);
                }
            }
        }
    }

    fn log_robot(&mut self, index: usize, env: &Env, terrain: &Terrain) {
        let robot_path = format!("{}/robot_{index}", self.path);
        let poses = env.world().link_poses();
        let temperatures = env.thermal().temperatures;
        for (link_index, ((position, rotation), link)) in poses.iter().zip(&self.links).enumerate() {
            let transform = rerun::Transform3D::from_translation_rotation(
                [position.x, position.y, position.z],
                rerun::Quaternion::from_xyzw([rotation.x, rotation.y, rotation.z, rotation.w]),
            );
            self.log(format!("{robot_path}/{link}"), &transform, false);
            if link_index > 0 {
                let colour = temperature_colour(temperatures[link_index - 1] as f32);
                for (number, shape) in self.shapes[link_index].iter().enumerate() {
                    let path = format!("{robot_path}/{link}/shape_{number}");
                    if let Err(error) = log_colour(&self.stream, path, shape, colour) {
                        tracing::warn!(%error, "replay: cannot log a colour");
                    }
                }
            }
        }
        let hottest =
            (0..thermoloco_envs::thermal::NUM_MOTORS).map(|motor| temperatures[motor]).fold(f64::MIN, f64::max);
        self.log(format!("{robot_path}/hottest_motor_c"), &rerun::Scalars::single(hottest), false);
        let commands = env.commands();
        for (name, value) in ["vx", "vy", "yaw"].iter().zip(commands) {
            self.log(format!("{robot_path}/command/{name}"), &rerun::Scalars::single(f64::from(value)), false);
        }
        let base = env.world().base_state();
        let forward = base.rotation.inverse() * base.linear_velocity;
        self.log(format!("{robot_path}/speed/vx"), &rerun::Scalars::single(f64::from(forward.x)), false);
        self.log_tiles_near(terrain, poses[0].0.x, poses[0].0.y);
    }
}

impl StepObserver for RunRecorder {
    fn observe(&mut self, envs: &[Env], terrain: &Terrain, step: u64) {
        if !self.logged_shapes {
            self.log_shapes();
            self.logged_shapes = true;
        }
        if step % FRAME_STRIDE != 0 {
            return;
        }
        self.stream.set_duration_secs("time", f64::from(self.dt) * step as f64);
        for (index, env) in envs.iter().take(self.robots).enumerate() {
            self.log_robot(index, env, terrain);
        }
    }
}

/// The collision primitives of the base, then of each link with its foot sphere, in link frames.
fn link_shapes(robot: &RobotDescription) -> Vec<Vec<ColliderShape>> {
    let mut shapes: Vec<Vec<ColliderShape>> = std::iter::once(robot.base.colliders.clone())
        .chain(robot.links.iter().map(|link| link.colliders.clone()))
        .collect();
    for foot in &robot.feet {
        if let Some(index) = robot.links.iter().position(|link| link.name == foot.link) {
            shapes[index + 1].push(ColliderShape::Sphere { radius: foot.radius, offset: foot.offset });
        }
    }
    shapes
}

/// Recolours one logged primitive (a partial update of its archetype's colours).
fn log_colour(
    stream: &rerun::RecordingStream,
    path: String,
    shape: &ColliderShape,
    [red, green, blue]: [u8; 3],
) -> rerun::RecordingStreamResult<()> {
    let colours = [rerun::Color::from_rgb(red, green, blue)];
    match shape {
        ColliderShape::Box { .. } => stream.log(path, &rerun::Boxes3D::update_fields().with_colors(colours)),
        ColliderShape::Sphere { .. } => stream.log(path, &rerun::Ellipsoids3D::update_fields().with_colors(colours)),
        ColliderShape::Cylinder { .. } => stream.log(path, &rerun::Cylinders3D::update_fields().with_colors(colours)),
        ColliderShape::Capsule { .. } => stream.log(path, &rerun::Capsules3D::update_fields().with_colors(colours)),
    }
}

/// Logs one collision primitive as a static rerun shape in its link's frame (grey until recoloured).
fn log_collider(stream: &rerun::RecordingStream, path: String, shape: &ColliderShape) {
    let grey = rerun::Color::from_rgb(150, 150, 150);
    let result = match shape {
        ColliderShape::Box { half_extents, offset } => stream.log_static(
            path,
            &rerun::Boxes3D::from_centers_and_half_sizes([*offset], [*half_extents]).with_colors([grey]),
        ),
        ColliderShape::Sphere { radius, offset } => stream
            .log_static(path, &rerun::Ellipsoids3D::from_centers_and_radii([*offset], [*radius]).with_colors([grey])),
        ColliderShape::Cylinder { axis, radius, half_length, offset } => stream.log_static(
            path,
            &rerun::Cylinders3D::from_lengths_and_radii([2.0 * half_length], [*radius])
                .with_centers([*offset])
                .with_quaternions([axis_rotation(axis)])
                .with_colors([grey]),
        ),
        ColliderShape::Capsule { axis, radius, half_length, offset } => {
            // A rerun capsule runs from its origin along +Z: start it half a length before the centre.
            let start = along_axis(axis, -half_length, *offset);
            stream.log_static(
                path,
                &rerun::Capsules3D::from_lengths_and_radii([2.0 * half_length], [*radius])
                    .with_translations([start])
                    .with_quaternions([axis_rotation(axis)])
                    .with_colors([grey]),
            )
        }
    };
    if let Err(error) = result {
        tracing::warn!(%error, "replay: cannot log a link shape");
    }
}

/// The rotation taking +Z onto the link axis `axis` (`x`, `y` or `z`), xyzw.
fn axis_rotation(axis: &str) -> rerun::Quaternion {
    let half = std::f32::consts::FRAC_1_SQRT_2;
    match axis {
        "x" => rerun::Quaternion::from_xyzw([0.0, half, 0.0, half]),
        "y" => rerun::Quaternion::from_xyzw([-half, 0.0, 0.0, half]),
        _ => rerun::Quaternion::IDENTITY,
    }
}

/// `offset` moved by `distance` along the link axis `axis`.
fn along_axis(axis: &str, distance: f32, mut offset: [f32; 3]) -> [f32; 3] {
    let index = match axis {
        "x" => 0,
        "y" => 1,
        _ => 2,
    };
    offset[index] += distance;
    offset
}

/// The ground of tile (`ix`, `iy`) as a mesh of the terrain's heights.
fn terrain_tile(terrain: &Terrain, ix: i32, iy: i32) -> rerun::Mesh3D {
    let per_side = (TILE_M / TILE_SPACING_M).round() as u32 + 1;
    let (x0, y0) = (ix as f32 * TILE_M, iy as f32 * TILE_M);
    let mut positions = Vec::with_capacity((per_side * per_side) as usize);
    for row in 0..per_side {
        for column in 0..per_side {
            let (x, y) = (x0 + column as f32 * TILE_SPACING_M, y0 + row as f32 * TILE_SPACING_M);
            positions.push([x, y, terrain.height_at(x, y)]);
        }
    }
    let mut triangles = Vec::with_capacity((2 * (per_side - 1) * (per_side - 1)) as usize);
    for row in 0..per_side - 1 {
        for column in 0..per_side - 1 {
            let corner = row * per_side + column;
            triangles.push([corner, corner + 1, corner + per_side + 1]);
            triangles.push([corner, corner + per_side + 1, corner + per_side]);
        }
    }
    rerun::Mesh3D::new(positions).with_triangle_indices(triangles).with_albedo_factor(0xB4A88CFF)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motors_are_blue_when_cool_and_red_when_hot() {
        assert_eq!(temperature_colour(20.0), [0, 0, 255]);
        assert_eq!(temperature_colour(45.0), [0, 255, 0]);
        assert_eq!(temperature_colour(60.0), [255, 0, 0]);
        assert_eq!(temperature_colour(75.0), [255, 0, 0]);
    }

    #[test]
    fn a_capsule_starts_half_its_length_before_its_centre_along_its_axis() {
        assert_eq!(along_axis("z", -0.1, [0.0, 0.0, -0.1]), [0.0, 0.0, -0.2]);
        assert_eq!(along_axis("x", -0.05, [0.1, 0.0, 0.0]), [0.05, 0.0, 0.0]);
    }

    #[test]
    fn entity_names_keep_only_safe_characters() {
        assert_eq!(entity_name("stairs 58C/up"), "stairs_58C_up");
    }
}
