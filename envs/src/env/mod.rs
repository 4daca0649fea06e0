//! One environment: a robot world, its randomisation, commands, timers, rewards and observations.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Rotation, Vector};
use rapier3d::prelude::SharedShape;
use serde::Serialize;

use crate::config::EnvConfig;
use crate::layout::{ObservationLayout, Stage, NUM_HEIGHT_POINTS, NUM_JOINTS};
use crate::observations::{self, FrameInputs};
use crate::rewards::StepQuantities;
use crate::robot::RobotDescription;
use crate::sim::{lock, new_world, BaseState, Robot, RobotWorld, SharedWorld};
use crate::terrain::Terrain;
use rapier3d::prelude::PhysicsWorld;
mod commands;
mod losses;
mod observe;
mod reward;
use reward::EpisodeSums;
mod step;

use crate::thermal::{MotorThermalState, OverheatEvent, ThermalModel};
pub use losses::{joint_friction_torque, FRICTION_SMOOTHING_RAD_S};

/// Read-only data shared by every env of a vector.
pub struct EnvShared {
    /// The configuration.
    pub config: EnvConfig,
    /// The robot.
    pub robot: RobotDescription,
    /// The terrain (height function and tile origins).
    pub terrain: Terrain,
    /// The ground's collision shape, shared by every world (`None`: a plane).
    pub ground_shape: Option<(SharedShape, [f32; 3])>,
    /// Observation layout of the stage.
    pub layout: ObservationLayout,
    /// Default joint positions, rad, shape [12].
    pub q0: Vec<f32>,
    /// Height-scan points in the yaw-aligned base frame, m, shape [187][2].
    pub scan_points: Vec<[f32; 2]>,
    /// The discretised motor thermal model.
    pub thermal_model: ThermalModel,
    /// Links whose ground contact the collision reward counts (indices into the robot's links).
    pub collision_links: Vec<usize>,
    /// Links whose ground contact ends an episode (besides the trunk).
    pub termination_links: Vec<usize>,
    /// Soft joint limits [low, high] of the dof_pos_limits reward, rad, shape [12].
    pub soft_limits: Vec<[f32; 2]>,
}

impl EnvShared {
    /// Derives everything the envs share from the config, the robot and the terrain (computed once).
    pub fn new(config: EnvConfig, robot: RobotDescription, terrain: Terrain) -> Self {
        let robot = if config.sim.joint_losses { robot } else { robot.without_joint_losses() };
        let ground_shape = terrain.collider_shape();
        let thermal_params = config.thermal.resolved_params(config.sim.joint_losses);
        let links_named = |suffixes: &[String]| -> Vec<usize> {
            let matches = |name: &str| suffixes.iter().any(|suffix| name.ends_with(suffix.as_str()));
            robot.links.iter().enumerate().filter(|(_, link)| matches(&link.name)).map(|(index, _)| index).collect()
        };
        let soft = config.rewards.soft_dof_pos_limit;
        let soft_limits = robot
            .links
            .iter()
            .map(|link| {
                let middle = 0.5 * (link.joint.lower + link.joint.upper);
                let half_range = 0.5 * (link.joint.upper - link.joint.lower) * soft;
                [middle - half_range, middle + half_range]
            })
            .collect();
        Self {
            thermal_model: ThermalModel::new(thermal_params),
            q0: robot.default_joint_positions(),
            scan_points: observations::scan_points(),
            layout: config.layout(),
            collision_links: links_named(&config.rewards.collision_links),
            termination_links: links_named(&config.termination.contact_links),
            soft_limits,
            ground_shape,
            config,
            robot,
            terrain,
        }
    }
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The episode reached its length (bootstrapped, not a failure).
    TimeOut,
    /// The trunk touched the terrain.
    BaseContact,
    /// A link named in `termination.contact_links` touched the terrain.
    LinkContact,
    /// The base tilted beyond the limit.
    Tilt,
    /// The physics produced a non-finite or runaway state; the env was reset and counted.
    BlowUp,
}

/// What a curriculum needs from a finished episode.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EpisodeReport {
    /// Env index.
    pub env_id: usize,
    /// Policy steps in the episode.
    pub length_steps: u32,
    /// Policy steps this env ran in the episode: `length_steps` less the random initial step of an
    /// env's first episode (`randomization.random_initial_episode_step`), so fewer only for that one.
    pub steps_run: u32,
    /// Horizontal distance from the spawn point to the final base position, m.
    pub distance_m: f32,
    /// Mean commanded planar speed over the episode, m/s.
    pub mean_command_speed: f32,
    /// Sum of the weighted, dt-scaled lin-velocity tracking reward.
    pub tracking_lin_vel_sum: f32,
    /// Sum of the weighted, dt-scaled yaw tracking reward.
    pub tracking_ang_vel_sum: f32,
    /// Undiscounted return.
    pub return_sum: f32,
    /// Sum of each of [`crate::rewards::REWARD_TERMS`] (weighted, dt-scaled) over the episode.
    pub reward_terms: [f32; crate::rewards::NUM_REWARD_TERMS],
    /// Why it ended.
    pub reason: EndReason,
    /// Terrain level the episode ran on.
    pub terrain_level: usize,
    /// Terrain column the episode ran on.
    pub terrain_column: usize,
    /// First motor over T_max in the episode, if any.
    pub first_overheat: Option<OverheatEvent>,
    /// Highest motor temperature of the episode, C.
    pub peak_motor_temperature_c: f32,
}

/// Mutable output slices of one env inside the vector's flat buffers.
pub struct EnvSlices<'a> {
    /// Actor frame (noisy), shape [frame_size].
    pub frame: &'a mut [f32],
    /// Encoder history, newest first, shape [6 * frame_size].
    pub history: &'a mut [f32],
    /// Residual-policy observation (latent block left at zero for the encoder), shape [73]; empty outside stage 2.
    pub residual: &'a mut [f32],
    /// Motor temperatures, C, shape [12].
    pub temperatures: &'a mut [f32],
    /// Critic observation (noise-free), shape [critic_size].
    pub critic: &'a mut [f32],
    /// Critic observation of the state the episode ended in (valid where done), shape [critic_size].
    pub terminal_critic: &'a mut [f32],
    /// Encoder history of the state the episode ended in (valid where done), shape [6 * frame_size].
    pub terminal_history: &'a mut [f32],
    /// Reward of the step.
    pub reward: &'a mut f32,
    /// 1 where the episode ended at this step.
    pub done: &'a mut u8,
    /// 1 where it ended by time-out (to bootstrap).
    pub time_out: &'a mut u8,
}

/// One environment's state.
pub struct Env {
    /// Env index in its vector.
    pub id: usize,
    world: SharedWorld,
    robot: Robot,
    /// Joint targets of the current policy step, rad, shape [12].
    targets: [f32; NUM_JOINTS],
    rng: ChaCha8Rng,
    level: usize,
    column: usize,
    pending_level: Option<usize>,
    spawn_xy: [f32; 2],
    commands: [f32; 3],
    /// The heading the yaw command steers to in heading mode, rad (world z).
    target_heading: f32,
    /// Whether this resample steers to `target_heading` (heading mode, `heading_share`).
    steering_to_heading: bool,
    episode_step: u32,
    steps_since_push: u32,
    external_force: Vector,
    payload_kg: f32,
    /// This episode's joint damping, N m s/rad, shape [12].
    joint_damping: [f32; NUM_JOINTS],
    /// This episode's Coulomb joint friction, N m, shape [12].
    joint_friction: [f32; NUM_JOINTS],
    q: [f32; NUM_JOINTS],
    dq: [f32; NUM_JOINTS],
    dq_last: [f32; NUM_JOINTS],
    actions: [f32; NUM_JOINTS],
    last_actions: [f32; NUM_JOINTS],
    last_last_actions: [f32; NUM_JOINTS],
    torques: [f32; NUM_JOINTS],
    residual_actions: [f32; NUM_JOINTS],
    last_residual: [f32; NUM_JOINTS],
    last_last_residual: [f32; NUM_JOINTS],
    thermal: MotorThermalState,
    sums: EpisodeSums,
    blow_ups: u64,
    feet_air_time: [f32; 4],
    last_foot_contacts: [bool; 4],
}

/// Derived quantities of the current state, computed once per step.
struct Kinematics {
    base: BaseState,
    lin_vel: [f32; 3],
    ang_vel: [f32; 3],
    gravity: [f32; 3],
    heights: [f32; NUM_HEIGHT_POINTS],
}

fn to_array(vector: Vector) -> [f32; 3] {
    [vector.x, vector.y, vector.z]
}

use crate::calibration::yaw_of;

impl Env {
    /// A world with the ground of `shared`'s terrain for a group of envs.
    pub fn new_world(shared: &EnvShared) -> SharedWorld {
        let ground = shared.terrain.collider_builder(shared.ground_shape.as_ref());
        std::sync::Arc::new(std::sync::Mutex::new(new_world(ground, &shared.config.sim)))
    }

    /// Creates env `id` with its own random stream, its robot in `world` (shared with the other
    /// envs of its group), and resets it.
    pub fn new(id: usize, shared: &EnvShared, world: SharedWorld) -> Self {
        let config = &shared.config;
        let robot = Robot::insert(&mut lock(&world), &shared.robot);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(id as u64 + 1);
        let columns = shared.terrain.num_columns();
        let column = (id * columns / config.num_envs.max(1)).min(columns - 1);
        let max_level = config.terrain.max_initial_level.min(shared.terrain.num_levels() - 1);
        let level = rng.random_range(0..=max_level);
        let mut env = Self {
            id,
            world,
            robot,
            targets: [0.0; NUM_JOINTS],
            rng,
            level,
            column,
            pending_level: None,
            spawn_xy: [0.0; 2],
            commands: [0.0; 3],
            target_heading: 0.0,
            steering_to_heading: false,
            episode_step: 0,
            steps_since_push: 0,
            external_force: Vector::ZERO,
            payload_kg: 0.0,
            joint_damping: [0.0; NUM_JOINTS],
            joint_friction: [0.0; NUM_JOINTS],
            q: [0.0; NUM_JOINTS],
            dq: [0.0; NUM_JOINTS],
            dq_last: [0.0; NUM_JOINTS],
            actions: [0.0; NUM_JOINTS],
            last_actions: [0.0; NUM_JOINTS],
            last_last_actions: [0.0; NUM_JOINTS],
            torques: [0.0; NUM_JOINTS],
            residual_actions: [0.0; NUM_JOINTS],
            last_residual: [0.0; NUM_JOINTS],
            last_last_residual: [0.0; NUM_JOINTS],
            thermal: MotorThermalState::new(25.0),
            sums: EpisodeSums::default(),
            blow_ups: 0,
            feet_air_time: [0.0; 4],
            last_foot_contacts: [false; 4],
        };
        env.reset(shared);
        if config.randomization.random_initial_episode_step {
            env.episode_step = env.rng.random_range(0..config.max_episode_steps());
        }
        env
    }

    /// Terrain level the env runs on now.
    pub fn terrain_level(&self) -> usize {
        self.level
    }

    /// Terrain column of the env.
    pub fn terrain_column(&self) -> usize {
        self.column
    }

    /// Sets the level used from the next reset on (the learner's curriculum).
    pub fn set_pending_level(&mut self, level: usize) {
        self.pending_level = Some(level);
    }

    /// Number of physics blow-ups this env has recovered from.
    pub fn blow_ups(&self) -> u64 {
        self.blow_ups
    }

    /// The payload on the base this episode drew, kg.
    pub fn payload_kg(&self) -> f32 {
        self.payload_kg
    }

    /// The persistent force on the base this episode drew, N (world frame).
    pub fn external_force_n(&self) -> [f32; 3] {
        [self.external_force.x, self.external_force.y, self.external_force.z]
    }

    /// Current velocity command (vx m/s, vy m/s, yaw rate rad/s).
    pub fn commands(&self) -> [f32; 3] {
        self.commands
    }

    /// Overrides the velocity command (evaluations).
    pub fn set_commands(&mut self, commands: [f32; 3]) {
        self.commands = commands;
    }

    /// Joint torques of the last physics step, N m, shape [12].
    pub fn torques(&self) -> &[f32; NUM_JOINTS] {
        &self.torques
    }

    /// The thermal state (temperatures, rates, events).
    pub fn thermal(&self) -> &MotorThermalState {
        &self.thermal
    }

    /// Sets ambient and motor temperatures, C (evaluation scenarios).
    pub fn set_temperatures(&mut self, shared: &EnvShared, ambient: f64, motors: &[f64; NUM_JOINTS]) {
        self.thermal.set(&shared.thermal_model, ambient, motors);
    }

    /// The robot with its world (read access for tests and tools).
    pub fn world(&self) -> RobotWorld<'_> {
        RobotWorld::new(&self.world, &self.robot)
    }

    /// The robot with its world, to place it (tests and tools).
    pub fn world_mut(&mut self) -> RobotWorld<'_> {
        RobotWorld::new(&self.world, &self.robot)
    }

    /// The world this env's robot lives in (shared with the other envs of its group).
    pub fn shared_world(&self) -> &SharedWorld {
        &self.world
    }

    /// Resets the env: new level (if set), domain randomisation, pose, command, timers.
    pub fn reset(&mut self, shared: &EnvShared) {
        let world = self.world.clone();
        self.reset_in(shared, &mut lock(&world));
    }

    /// [`Self::reset`] in the already locked `world`.
    pub(crate) fn reset_in(&mut self, shared: &EnvShared, world: &mut PhysicsWorld) {
        let config = &shared.config;
        let randomization = &config.randomization;
        if let Some(level) = self.pending_level.take() {
            self.level = level.min(shared.terrain.num_levels() - 1);
        }
        let origin = shared.terrain.origin(self.level, self.column);
        let offset = randomization.xy_offset_m;
        let (dx, dy) = (sample(&mut self.rng, [-offset, offset]), sample(&mut self.rng, [-offset, offset]));
        let spawn_height = config.spawn_height_m.unwrap_or(shared.robot.spawn_height);
        let position = Vector::new(origin[0] + dx, origin[1] + dy, origin[2] + spawn_height);
        let mut q = [0.0; NUM_JOINTS];
        for (joint, value) in q.iter_mut().enumerate() {
            *value = shared.q0[joint] * sample(&mut self.rng, randomization.joint_position_scale);
        }
        let speed = randomization.base_velocity;
        let mut velocity = [0.0f32; 6];
        for value in &mut velocity {
            *value = sample(&mut self.rng, [-speed, speed]);
        }
        let linvel = Vector::new(velocity[0], velocity[1], velocity[2]);
        let angvel = Vector::new(velocity[3], velocity[4], velocity[5]);
        self.robot.set_state(world, position, Rotation::IDENTITY, &q, linvel, angvel);

        let shift = randomization.com_shift_m;
        let com_shift = Vector::new(
            sample(&mut self.rng, [-shift, shift]),
            sample(&mut self.rng, [-shift, shift]),
            sample(&mut self.rng, [-shift, shift]),
        );
        let added_mass = sample(&mut self.rng, randomization.added_mass_kg);
        self.robot.set_base_payload(world, added_mass, com_shift);
        self.payload_kg = added_mass;
        let force = randomization.external_force_n;
        self.external_force = Vector::new(
            sample(&mut self.rng, [-force, force]),
            sample(&mut self.rng, [-force, force]),
            sample(&mut self.rng, [-force, force]),
        );
        let friction = sample(&mut self.rng, randomization.friction);
        self.robot.set_friction(world, friction);
        let damping_scale = sample(&mut self.rng, randomization.joint_loss_scale);
        let friction_scale = sample(&mut self.rng, randomization.joint_loss_scale);
        for (joint, link) in shared.robot.links.iter().enumerate() {
            self.joint_damping[joint] = link.joint.damping * damping_scale;
            self.joint_friction[joint] = link.joint.friction * friction_scale;
        }
        self.robot.set_joint_damping(world, &self.joint_damping);

        // The reset pose faces heading 0 (`Rotation::IDENTITY` above).
        self.sample_commands(shared, 0.0);
        self.spawn_xy = [position.x, position.y];
        self.episode_step = 0;
        self.steps_since_push = 0;
        self.actions = [0.0; NUM_JOINTS];
        self.last_actions = [0.0; NUM_JOINTS];
        self.last_last_actions = [0.0; NUM_JOINTS];
        self.torques = [0.0; NUM_JOINTS];
        self.residual_actions = [0.0; NUM_JOINTS];
        self.last_residual = [0.0; NUM_JOINTS];
        self.last_last_residual = [0.0; NUM_JOINTS];
        self.thermal.randomise(&shared.thermal_model, &config.thermal, &mut self.rng);
        self.sums = EpisodeSums::default();
        self.feet_air_time = [0.0; 4];
        self.last_foot_contacts = [false; 4];
        self.robot.joint_state(world, &mut self.q, &mut self.dq);
        self.dq_last = self.dq;
    }

    fn kinematics(&self, shared: &EnvShared, world: &PhysicsWorld) -> Kinematics {
        let base = self.robot.base_state(world);
        let inverse = base.rotation.inverse();
        let yaw = yaw_of(base.rotation);
        let (sin_yaw, cos_yaw) = yaw.sin_cos();
        let mut heights = [0.0; NUM_HEIGHT_POINTS];
        for (height, point) in heights.iter_mut().zip(&shared.scan_points) {
            let x = base.position.x + cos_yaw * point[0] - sin_yaw * point[1];
            let y = base.position.y + sin_yaw * point[0] + cos_yaw * point[1];
            *height = shared.terrain.height_at(x, y);
        }
        Kinematics {
            lin_vel: to_array(inverse * base.linear_velocity),
            ang_vel: to_array(inverse * base.angular_velocity),
            gravity: to_array(inverse * Vector::new(0.0, 0.0, -1.0)),
            base,
            heights,
        }
    }

    /// Starts a policy step's PD loop: joint targets q0 + scale (a_nom + a_res) from the actions.
    pub(crate) fn begin_pd(&mut self, shared: &EnvShared) {
        let config = &shared.config;
        for joint in 0..NUM_JOINTS {
            let offset = self.actions[joint] + self.residual_actions[joint];
            self.targets[joint] = shared.q0[joint] + config.control.action_scale * offset;
        }
        self.dq_last = self.dq;
    }

    /// One physics step's PD torques (after the protection), applied to the robot in `world`;
    /// the world is stepped by the caller, once for every robot in it.
    pub(crate) fn apply_pd(&mut self, shared: &EnvShared, world: &mut PhysicsWorld) {
        let config = &shared.config;
        let max_temperature = shared.thermal_model.params.max_temperature_c;
        self.robot.joint_state(world, &mut self.q, &mut self.dq);
        for joint in 0..NUM_JOINTS {
            let error = self.targets[joint] - self.q[joint];
            self.torques[joint] = config.control.kp * error - config.control.kd * self.dq[joint];
        }
        self.thermal.protect(config.thermal.protection, max_temperature, &mut self.torques);
        let mut losses = [0.0; NUM_JOINTS];
        for (joint, loss) in losses.iter_mut().enumerate() {
            *loss = joint_friction_torque(self.dq[joint], self.joint_friction[joint]);
        }
        self.robot.apply_torques(world, &mut self.torques, &losses, self.external_force);
        self.thermal.accumulate(&self.torques, &self.dq);
    }

    fn blown_up(&self, kinematics: &Kinematics) -> bool {
        let base = &kinematics.base;
        let finite = base.position.is_finite()
            && base.linear_velocity.is_finite()
            && base.angular_velocity.is_finite()
            && self.q.iter().chain(&self.dq).all(|value| value.is_finite());
        !finite || base.linear_velocity.length() > 50.0 || base.angular_velocity.length() > 200.0
    }
}

/// Uniform sample in [low, high] (returns low when the range is empty).
pub(crate) fn sample(rng: &mut ChaCha8Rng, range: [f32; 2]) -> f32 {
    if range[1] <= range[0] {
        return range[0];
    }
    rng.random_range(range[0]..=range[1])
}
