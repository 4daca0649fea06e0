//! Typed environment configuration: every number of the env lives here, with the paper's defaults.
//!
//! Loaded from TOML with `deny_unknown_fields`; [`EnvConfig::validate`] names the field at fault.

use serde::{Deserialize, Serialize};

use crate::checks::{non_negative, positive, range, within};
use crate::error::{invalid, EnvError, Result};
use crate::layout::{LayoutOptions, ObservationLayout, Stage};
use crate::terrain::TerrainConfig;
use crate::thermal::ThermalConfig;

/// Whole environment configuration.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Number of parallel environments.
    pub num_envs: usize,
    /// Master seed; env `i` draws from a stream derived from (seed, i).
    pub seed: u64,
    /// Training stage, which fixes the observation layout.
    pub stage: Stage,
    /// Physics integration.
    pub sim: SimConfig,
    /// PD control and action convention.
    pub control: ControlConfig,
    /// Terrain.
    pub terrain: TerrainConfig,
    /// Velocity commands.
    pub commands: CommandConfig,
    /// Domain randomisation and reset distribution.
    pub randomization: RandomizationConfig,
    /// Observation scales and noise.
    pub observations: ObservationConfig,
    /// Reward weights and targets.
    pub rewards: RewardConfig,
    /// Termination rules.
    pub termination: TerminationConfig,
    /// Motor thermal model settings.
    pub thermal: ThermalConfig,
    /// Base height above the tile origin at spawn, m (`None`: the robot file's, 0.42 for the A1,
    /// which drops the robot a few centimetres as legged_gym does; evaluations spawn standing).
    pub spawn_height_m: Option<f32>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            num_envs: 64,
            seed: 0,
            stage: Stage::Nominal,
            sim: SimConfig::default(),
            control: ControlConfig::default(),
            terrain: TerrainConfig::default(),
            commands: CommandConfig::default(),
            randomization: RandomizationConfig::default(),
            observations: ObservationConfig::default(),
            rewards: RewardConfig::default(),
            termination: TerminationConfig::default(),
            thermal: ThermalConfig::default(),
            spawn_height_m: None,
        }
    }
}

impl EnvConfig {
    /// Parses a TOML document and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let config: Self =
            toml::from_str(text).map_err(|source| EnvError::Toml { what: "env config".into(), source })?;
        config.validate()?;
        Ok(config)
    }

    /// The observation layout this config gives (stage plus observation options).
    pub fn layout(&self) -> ObservationLayout {
        let observations = &self.observations;
        let options = LayoutOptions {
            base_lin_vel: observations.base_lin_vel,
            privileged_critic: observations.privileged_critic,
            estimator: observations.estimator,
        };
        ObservationLayout::with_options(self.stage, options)
    }

    /// Policy time step, s (sim dt times decimation; 0.02 by default).
    pub fn policy_dt(&self) -> f32 {
        self.sim.dt * self.sim.decimation as f32
    }

    /// Episode length in policy steps (1000 by default).
    pub fn max_episode_steps(&self) -> u32 {
        (self.sim.episode_length_s / self.policy_dt()).round() as u32
    }

    /// Checks every range; the error names the first field at fault.
    pub fn validate(&self) -> Result<()> {
        if self.num_envs == 0 {
            return Err(invalid("num_envs", "must be at least 1"));
        }
        positive("sim.dt", self.sim.dt)?;
        if self.sim.decimation == 0 {
            return Err(invalid("sim.decimation", "must be at least 1"));
        }
        crate::checks::at_least_one("sim.robots_per_world", self.sim.robots_per_world)?;
        if self.sim.solver_iterations == 0 {
            return Err(invalid("sim.solver_iterations", "must be at least 1"));
        }
        positive("sim.episode_length_s", self.sim.episode_length_s)?;
        non_negative("control.kp", self.control.kp)?;
        non_negative("control.kd", self.control.kd)?;
        positive("control.action_scale", self.control.action_scale)?;
        positive("control.clip_actions", self.control.clip_actions)?;
        positive("commands.resample_interval_s", self.commands.resample_interval_s)?;
        range("commands.lin_vel_x", self.commands.lin_vel_x)?;
        range("commands.lin_vel_y", self.commands.lin_vel_y)?;
        range("commands.ang_vel_yaw", self.commands.ang_vel_yaw)?;
        within("commands.heading_share", self.commands.heading_share, 0.0, 1.0)?;
        let randomization = &self.randomization;
        non_negative("randomization.com_shift_m", randomization.com_shift_m)?;
        range("randomization.added_mass_kg", randomization.added_mass_kg)?;
        non_negative("randomization.external_force_n", randomization.external_force_n)?;
        range("randomization.friction", randomization.friction)?;
        if randomization.friction[0] <= 0.0 {
            return Err(invalid("randomization.friction", "friction must stay positive"));
        }
        positive("randomization.push_interval_s", randomization.push_interval_s)?;
        range("randomization.joint_position_scale", randomization.joint_position_scale)?;
        range("randomization.joint_loss_scale", randomization.joint_loss_scale)?;
        if randomization.joint_loss_scale[0] < 0.0 {
            return Err(invalid("randomization.joint_loss_scale", "must be non-negative"));
        }
        positive("rewards.tracking_sigma", self.rewards.tracking_sigma)?;
        positive("termination.max_tilt_rad", self.termination.max_tilt_rad)?;
        positive("observations.temperature_scale", self.observations.temperature_scale)?;
        non_negative("observations.noise_lin_vel", self.observations.noise_lin_vel)?;
        if self.stage == Stage::Residual && (self.observations.base_lin_vel || !self.observations.estimator) {
            return Err(invalid(
                "observations.base_lin_vel",
                "the residual stage's observation (eq. 5) has no base velocity and needs the estimator's latent",
            ));
        }
        if !(self.rewards.soft_dof_pos_limit > 0.0 && self.rewards.soft_dof_pos_limit <= 1.0) {
            return Err(invalid("rewards.soft_dof_pos_limit", "must be in (0, 1]"));
        }
        range("thermal.initial_motor_c", self.thermal.initial_motor_c)?;
        range("thermal.ambient_c", self.thermal.ambient_c)?;
        if let crate::thermal::InitialMotorDraw::PerRobot { spread_c } = self.thermal.initial_motor_draw {
            non_negative("thermal.initial_motor_draw.spread_c", spread_c)?;
        }
        positive("thermal.sigma", self.thermal.sigma)?;
        if let crate::thermal::Protection::Derate { factor } = self.thermal.protection {
            if !(0.0..=1.0).contains(&factor) {
                return Err(invalid("thermal.protection.factor", "must be in [0, 1]"));
            }
        }
        if let Some(params) = &self.thermal.params {
            params.validate()?;
        }
        self.terrain.validate()?;
        Ok(())
    }
}

/// Physics integration settings.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Physics (PD) time step, s (0.005: PD at 200 Hz, paper III-D).
    pub dt: f32,
    /// Physics steps per policy step (4: policy at 50 Hz).
    pub decimation: u32,
    /// rapier solver iterations per step.
    pub solver_iterations: usize,
    /// Episode length, s (20, legged_gym).
    pub episode_length_s: f32,
    /// Robots sharing one rapier world (they collide with the ground only); worlds step in
    /// parallel (16: 1.46x flat and 1.18x rough per core against one robot per world, measured;
    /// rapier SIMD-packs the joints of a world only from 64 joints on).
    pub robots_per_world: usize,
    /// rapier's continuous collision detection (off: measured 20 % of a flat step with no effect on
    /// the fidelity suite; a foot moves under 2 cm per 5 ms step, less than its radius).
    pub continuous_collision: bool,
    /// The robot file's joint losses: damping, rotor inertia (armature) and Coulomb friction (off:
    /// the frictionless joints the thermal model was calibrated with; with Menagerie's losses on,
    /// the calibration's scripted trot reaches 60 C in 73 s instead of about 5 min, measured).
    pub joint_losses: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 0.005,
            decimation: 4,
            solver_iterations: 4,
            episode_length_s: 20.0,
            robots_per_world: 16,
            continuous_collision: false,
            joint_losses: false,
        }
    }
}

/// PD control and the action convention q* = q0 + action_scale (a_nom + a_res).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Proportional gain, N m / rad (40, paper).
    pub kp: f32,
    /// Derivative gain, N m s / rad (1.0, paper).
    pub kd: f32,
    /// Scale from policy output to joint offset, rad (0.25, legged_gym; ours, the paper prints none).
    pub action_scale: f32,
    /// Raw policy outputs are clipped to +-this before use (100, legged_gym).
    pub clip_actions: f32,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self { kp: 40.0, kd: 1.0, action_scale: 0.25, clip_actions: 100.0 }
    }
}

/// Velocity command sampling. Ranges are owned by the learner's curriculum at run time.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CommandConfig {
    /// Seconds between resamples (10, legged_gym).
    pub resample_interval_s: f32,
    /// Forward velocity range, m/s (paper: [-1, 1] at the start).
    pub lin_vel_x: [f32; 2],
    /// Lateral velocity range, m/s (paper: [-1, 1]).
    pub lin_vel_y: [f32; 2],
    /// Yaw-rate range, rad/s (paper: [-2, 2]).
    pub ang_vel_yaw: [f32; 2],
    /// Planar commands with a norm below this are zeroed, m/s (0.2, legged_gym).
    pub zero_below: f32,
    /// Heading mode (legged_gym's and HIMLoco's `heading_command`; default off, the paper's literal
    /// reading): each resample draws a target heading from U[-pi, pi], and every policy step the
    /// yaw-rate command is 0.5 times the heading error, clipped to `ang_vel_yaw`.
    pub heading_command: bool,
    /// Heading mode only: the share of resamples that draw a target heading, the rest drawing a
    /// yaw rate and holding it (Isaac Lab's `rel_heading_envs`; 1, every resample).
    pub heading_share: f32,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            resample_interval_s: 10.0,
            lin_vel_x: [-1.0, 1.0],
            lin_vel_y: [-1.0, 1.0],
            ang_vel_yaw: [-2.0, 2.0],
            zero_below: 0.2,
            heading_command: false,
            heading_share: 1.0,
        }
    }
}

/// Domain randomisation (paper III-D, plus legged_gym's friction, pushes and reset noise) and resets.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RandomizationConfig {
    /// Paper: base CoM shift, U(+-this) per axis, m (0.05).
    pub com_shift_m: f32,
    /// Paper: mass added to the base, U[low, high], kg ([0, 5]).
    pub added_mass_kg: [f32; 2],
    /// Paper: persistent base force, each component U[-this, this], N (30).
    pub external_force_n: f32,
    /// Ours (legged_gym): robot friction coefficient range ([0.5, 1.25]).
    pub friction: [f32; 2],
    /// Ours (legged_gym): whether pushes happen.
    pub pushes: bool,
    /// Ours (legged_gym): seconds between pushes (15).
    pub push_interval_s: f32,
    /// Ours (legged_gym): a push sets base xy velocity to U(+-this), m/s (1.0).
    pub push_velocity: f32,
    /// Reset: joint positions q0 * U(low, high) (legged_gym [0.5, 1.5]).
    pub joint_position_scale: [f32; 2],
    /// Reset: base linear and angular velocities U(+-this) (legged_gym 0.5).
    pub base_velocity: f32,
    /// Reset: base xy offset from the tile origin U(+-this), m (legged_gym 1.0).
    pub xy_offset_m: f32,
    /// Reset: the robot file's joint damping and joint friction each scaled by U(low, high) (ours:
    /// [0.5, 1.5]; the armature is not randomised).
    pub joint_loss_scale: [f32; 2],
    /// At creation, start each env's episode clock at a random step in [0, episode length), as
    /// rsl_rl's `init_at_random_ep_len` (legged_gym, HIMLoco), so that time-outs do not come in waves
    /// (false here; the learner's presets turn it on for training).
    pub random_initial_episode_step: bool,
}

impl Default for RandomizationConfig {
    fn default() -> Self {
        Self {
            com_shift_m: 0.05,
            added_mass_kg: [0.0, 5.0],
            external_force_n: 30.0,
            friction: [0.5, 1.25],
            pushes: true,
            push_interval_s: 15.0,
            push_velocity: 1.0,
            joint_position_scale: [0.5, 1.5],
            base_velocity: 0.5,
            xy_offset_m: 1.0,
            joint_loss_scale: [0.5, 1.5],
            random_initial_episode_step: false,
        }
    }
}

impl RandomizationConfig {
    /// No randomisation at all: nominal robot, no force, no pushes, default pose, at rest.
    pub fn none() -> Self {
        Self {
            com_shift_m: 0.0,
            added_mass_kg: [0.0, 0.0],
            external_force_n: 0.0,
            friction: [1.0, 1.0],
            pushes: false,
            push_interval_s: 15.0,
            push_velocity: 0.0,
            joint_position_scale: [1.0, 1.0],
            base_velocity: 0.0,
            xy_offset_m: 0.0,
            joint_loss_scale: [1.0, 1.0],
            random_initial_episode_step: false,
        }
    }
}

/// Observation scales and noise (legged_gym's; each field's doc gives its value).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Add uniform noise to the actor's frame.
    pub noise: bool,
    /// Global multiplier of the noise amplitudes (1.0).
    pub noise_level: f32,
    /// Scale of base linear velocity (2.0).
    pub lin_vel_scale: f32,
    /// Scale of base angular velocity (0.25).
    pub ang_vel_scale: f32,
    /// Scale of joint velocity (0.05).
    pub dof_vel_scale: f32,
    /// Scale of the height scan (5.0).
    pub height_scale: f32,
    /// Scale of the external force in the critic observation, 1/N (0.1; ours).
    pub force_scale: f32,
    /// Noise amplitude of joint positions, rad (0.01).
    pub noise_dof_pos: f32,
    /// Noise amplitude of joint velocities, rad/s (1.5).
    pub noise_dof_vel: f32,
    /// Noise amplitude of angular velocity, rad/s (0.2).
    pub noise_ang_vel: f32,
    /// Noise amplitude of projected gravity (0.05).
    pub noise_gravity: f32,
    /// Temperatures enter as (T - offset) / scale; offset, C (40).
    pub temperature_offset: f32,
    /// Temperature scale, C (20).
    pub temperature_scale: f32,
    /// Every observation is clipped to +-this (100).
    pub clip: f32,
    /// Put the base linear velocity (x `lin_vel_scale`) at the head of the actor's frame, as legged_gym's
    /// flat recipe does (false: the paper's, the HIM encoder estimates it).
    pub base_lin_vel: bool,
    /// Noise amplitude of the observed base linear velocity, m/s (0.1, legged_gym).
    pub noise_lin_vel: f32,
    /// Give the critic the privileged tail (lin vel, force, heights; the paper's asymmetric critic).
    /// false: the critic sees the actor's frame without noise (legged_gym's flat recipe).
    pub privileged_critic: bool,
    /// The actor's input carries the HIM encoder's velocity estimate and latent (the paper); false:
    /// the actor sees its frame only (legged_gym's flat recipe).
    pub estimator: bool,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            noise: true,
            noise_level: 1.0,
            lin_vel_scale: 2.0,
            ang_vel_scale: 0.25,
            dof_vel_scale: 0.05,
            height_scale: 5.0,
            force_scale: 0.1,
            noise_dof_pos: 0.01,
            noise_dof_vel: 1.5,
            noise_ang_vel: 0.2,
            noise_gravity: 0.05,
            temperature_offset: 40.0,
            temperature_scale: 20.0,
            clip: 100.0,
            base_lin_vel: false,
            noise_lin_vel: 0.1,
            privileged_critic: true,
            estimator: true,
        }
    }
}

/// Reward weights of Table I (each multiplied by the policy dt at run time) and their targets.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Linear velocity tracking weight (1.0).
    pub tracking_lin_vel: f32,
    /// Yaw-rate tracking weight (0.5).
    pub tracking_ang_vel: f32,
    /// Vertical velocity penalty weight (-2.0).
    pub lin_vel_z: f32,
    /// Roll/pitch rate penalty weight (-0.05).
    pub ang_vel_xy: f32,
    /// Orientation (||g_xy||^2) penalty weight (-0.2).
    pub orientation: f32,
    /// Joint acceleration penalty weight (-2.5e-7).
    pub dof_acc: f32,
    /// Termination penalty weight (-200).
    pub termination: f32,
    /// Body height penalty weight (-1.0).
    pub base_height: f32,
    /// Foot clearance penalty weight (-0.01).
    pub foot_clearance: f32,
    /// Action rate penalty weight (-0.01).
    pub action_rate: f32,
    /// Action smoothness penalty weight (-0.01).
    pub smoothness: f32,
    /// Tracking sigma (0.25).
    pub tracking_sigma: f32,
    /// Target base height above the mean terrain under the base, m (0.38, paper).
    pub base_height_target: f32,
    /// Target foot z in the base frame, m (-0.20, HIMLoco's reading of the paper's 0.2 m).
    pub foot_clearance_target: f32,
    /// legged_gym (not in Table I): joint torque penalty weight on sum tau^2 (0; flat recipe -2e-4).
    pub torques: f32,
    /// legged_gym: feet air time reward weight (0; flat recipe 1.0), paid at touch-down as air time - 0.5 s.
    pub feet_air_time: f32,
    /// legged_gym: weight of the count of penalised links touching the ground with more than 0.1 N (0; flat recipe -1).
    pub collision: f32,
    /// legged_gym: weight of the joint-position excess beyond the soft limits, rad (0; flat recipe -10).
    pub dof_pos_limits: f32,
    /// legged_gym: soft joint limits are this fraction of the range around its middle (0.9).
    pub soft_dof_pos_limit: f32,
    /// Links (name suffixes, e.g. `thigh`) whose ground contact the collision term counts.
    pub collision_links: Vec<String>,
    /// legged_gym's only_positive_rewards: the step total (termination term excepted) is clipped at 0
    /// from below (false: the paper / HIMLoco).
    pub only_positive: bool,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            tracking_lin_vel: 1.0,
            tracking_ang_vel: 0.5,
            lin_vel_z: -2.0,
            ang_vel_xy: -0.05,
            orientation: -0.2,
            dof_acc: -2.5e-7,
            termination: -200.0,
            base_height: -1.0,
            foot_clearance: -0.01,
            action_rate: -0.01,
            smoothness: -0.01,
            tracking_sigma: 0.25,
            base_height_target: 0.38,
            foot_clearance_target: -0.20,
            torques: 0.0,
            feet_air_time: 0.0,
            collision: 0.0,
            dof_pos_limits: 0.0,
            soft_dof_pos_limit: 0.9,
            collision_links: vec!["thigh".into(), "calf".into()],
            only_positive: false,
        }
    }
}

/// Termination rules (time-outs are kept apart from these).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TerminationConfig {
    /// Terminate when the trunk touches the terrain (legged_gym).
    pub base_contact: bool,
    /// Terminate when roll or pitch exceeds this, rad (1.0; ours).
    pub max_tilt_rad: f32,
    /// Also terminate when one of these links (name suffixes, e.g. `hip`) touches the ground with more
    /// than 1 N (none by default; the MuJoCo peer's flat recipe: hip and thigh).
    pub contact_links: Vec<String>,
}

impl Default for TerminationConfig {
    fn default() -> Self {
        Self { base_contact: true, max_tilt_rad: 1.0, contact_links: Vec::new() }
    }
}

#[cfg(test)]
mod tests;
