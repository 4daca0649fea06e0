//! The thermal calibration scenario and its report (`thermal-calibrate`).
//!
//! Scenario (paper's hardware run; ambient and start temperature are our assumptions, the paper gives
//! neither): flat ground, 3 kg payload, 1 m/s forward under the scripted trot, ambient 25 C, every motor
//! at 30 C. Targets: the hottest motor is a knee (calf) motor and crosses 60 C at 5 min +- 1 min; at rest
//! with zero torque motors cool toward ambient with time constants between 10 and 30 min.
//! A trained policy can drive the same scenarios ([`Driver`]); it reads noise-free observations, as
//! legged_gym's `play` evaluates.

use serde::Serialize;

use crate::config::{ObservationConfig, RandomizationConfig, SimConfig};
use crate::error::Result;
use crate::gait::TrotController;
use crate::layout::NUM_JOINTS;
use crate::terrain::TerrainConfig;
use crate::thermal::{NodeVector, ThermalModel, ThermalParams, MOTOR_NAMES, NUM_MOTORS};
use crate::{EnvConfig, Stage, VecEnv};

/// Settings of the calibration scenario.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationScenario {
    /// Payload on the base, kg (3, paper).
    pub payload_kg: f32,
    /// Forward speed, m/s (1, paper).
    pub speed_m_s: f32,
    /// Ambient temperature, C (25, ours).
    pub ambient_c: f64,
    /// Initial motor temperature, C (30, ours).
    pub initial_c: f64,
    /// Longest simulated time, s.
    pub max_duration_s: f32,
    /// Thermal parameters (`None`: the driver's, by default the embedded A1 file).
    pub params: Option<ThermalParams>,
    /// The scripted trot's physics: the robot file's joint losses on (`sim.joint_losses`); a trained
    /// policy walks in the physics it was trained in instead.
    pub joint_losses: bool,
}

impl Default for CalibrationScenario {
    fn default() -> Self {
        Self {
            payload_kg: 3.0,
            speed_m_s: 1.0,
            ambient_c: 25.0,
            initial_c: 30.0,
            max_duration_s: 600.0,
            params: None,
            joint_losses: false,
        }
    }
}

/// What `thermal-calibrate` prints and writes.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    /// Seconds until the first motor exceeds 60 C (`None` if none did within the duration).
    pub seconds_to_60c: Option<f32>,
    /// When the walk ended in a fall, s (`None`: it did not).
    pub terminated_s: Option<f32>,
    /// The first motor over 60 C (or the hottest at the end), e.g. `FL_calf`.
    pub hottest_motor: String,
    /// Motor temperatures at the end of the walk, C, shape [12].
    pub final_temperatures_c: Vec<f32>,
    /// Mean planar body speed over the walk, m/s.
    pub mean_speed_m_s: f32,
    /// Simulated walking time, s.
    pub walked_s: f32,
    /// Rest cooling time constants of each motor from 60 C, s, shape [12].
    pub cooling_time_constants_s: Vec<f64>,
    /// The scenario that produced it.
    pub scenario: CalibrationScenario,
}

/// The heading (yaw about world z) of a rotation, rad.
pub fn yaw_of(rotation: crate::sim::Rotation) -> f32 {
    let (x, y, z, w) = (rotation.x, rotation.y, rotation.z, rotation.w);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// One policy step's raw actions for every env.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverActions {
    /// Raw actions (stage 2: the nominal policy's), shape [N, 12].
    pub nominal: Vec<f32>,
    /// Stage 2's residual actions, shape [N, 12] (`None` for a driver without a residual policy).
    pub residual: Option<Vec<f32>>,
}

impl From<Vec<f32>> for DriverActions {
    fn from(nominal: Vec<f32>) -> Self {
        Self { nominal, residual: None }
    }
}

/// Chooses every env's raw actions at each policy step: the scripted trot here, a trained policy
/// (nominal, MTP, or nominal plus residual) in the learner crate (`thermoloco calibrate --policy`).
pub trait Driver {
    /// The stage whose observations the envs compute for this driver (nominal unless overridden).
    fn stage(&self) -> Stage {
        Stage::Nominal
    }
    /// The env settings the driver was trained under (the defaults unless overridden); a scenario
    /// keeps their physics, control, observations (noise off), rewards and termination.
    fn trained_env(&self) -> EnvConfig {
        EnvConfig::default()
    }
    /// Actions for policy step `step` given the envs' current state and observations.
    fn actions(&mut self, envs: &VecEnv, step: usize) -> DriverActions;
}

/// The scripted heading/speed-controlled trot, one controller per env.
pub struct ScriptedTrot {
    controllers: Vec<TrotController>,
    joint_losses: bool,
}

impl ScriptedTrot {
    /// Trot controllers for `envs` envs at `speed` m/s, on frictionless joints.
    pub fn new(envs: usize, speed: f32) -> Self {
        Self { controllers: vec![TrotController::new(speed); envs], joint_losses: false }
    }

    /// The same trot with the robot file's joint losses on (`sim.joint_losses`) or off.
    pub fn with_joint_losses(mut self, joint_losses: bool) -> Self {
        self.joint_losses = joint_losses;
        self
    }
}

impl Driver for ScriptedTrot {
    fn trained_env(&self) -> EnvConfig {
        let defaults = EnvConfig::default();
        EnvConfig { sim: SimConfig { joint_losses: self.joint_losses, ..defaults.sim }, ..defaults }
    }

    fn actions(&mut self, envs: &VecEnv, step: usize) -> DriverActions {
        let (dt, scale) = (envs.config().policy_dt(), envs.config().control.action_scale);
        let mut actions = Vec::with_capacity(envs.num_envs() * NUM_JOINTS);
        for (env, controller) in envs.envs().iter().zip(self.controllers.iter_mut()) {
            let base = env.world().base_state();
            let yaw = yaw_of(base.rotation);
            let velocity = base.linear_velocity;
            let forward = velocity.x * yaw.cos() + velocity.y * yaw.sin();
            let lateral = -velocity.x * yaw.sin() + velocity.y * yaw.cos();
            actions.extend(controller.actions(step as f32 * dt, scale, yaw, base.angular_velocity.z, forward, lateral));
        }
        actions.into()
    }
}

/// Steps `envs` one policy step with `driver`'s actions for step `step`.
fn drive(envs: &mut VecEnv, driver: &mut dyn Driver, step: usize) -> Result<()> {
    let actions = driver.actions(envs, step);
    envs.step(&actions.nominal, actions.residual.as_deref())?;
    Ok(())
}

/// Commands held at `speed` m/s straight ahead (what a policy driver follows).
fn straight_commands(config: &mut EnvConfig, speed: f32) {
    config.commands.lin_vel_x = [speed, speed];
    config.commands.lin_vel_y = [0.0, 0.0];
    config.commands.ang_vel_yaw = [0.0, 0.0];
    config.commands.zero_below = 0.0;
}

/// A scenario's envs: the driver's trained physics, control, observations (noise off), rewards and
/// termination; the scenario's count, terrain, randomisation and episode length; the scenario's
/// thermal parameters, else the driver's (resolved for its physics by the envs).
fn scenario_env(
    driver: &dyn Driver,
    num_envs: usize,
    terrain: TerrainConfig,
    randomization: RandomizationConfig,
    episode_length_s: f32,
    params: Option<ThermalParams>,
) -> EnvConfig {
    let trained = driver.trained_env();
    EnvConfig {
        num_envs,
        stage: driver.stage(),
        sim: SimConfig { episode_length_s, ..trained.sim },
        control: trained.control,
        terrain,
        randomization,
        observations: ObservationConfig { noise: false, ..trained.observations },
        rewards: trained.rewards,
        termination: trained.termination,
        thermal: crate::thermal::ThermalConfig { params: params.or(trained.thermal.params), ..Default::default() },
        ..EnvConfig::default()
    }
}

/// Runs the walk under the scripted trot and the cooling analysis.
pub fn run(scenario: &CalibrationScenario) -> Result<CalibrationReport> {
    run_with(scenario, &mut ScriptedTrot::new(1, scenario.speed_m_s).with_joint_losses(scenario.joint_losses))
}

/// Runs the walk under `driver` and the cooling analysis.
pub fn run_with(scenario: &CalibrationScenario, driver: &mut dyn Driver) -> Result<CalibrationReport> {
    let mut config = scenario_env(
        driver,
        1,
        TerrainConfig::flat(),
        RandomizationConfig { added_mass_kg: [scenario.payload_kg; 2], ..RandomizationConfig::none() },
        scenario.max_duration_s + 10.0,
        scenario.params.clone(),
    );
    straight_commands(&mut config, scenario.speed_m_s);
    let dt = config.policy_dt();
    let model = ThermalModel::new(config.thermal.resolved_params(config.sim.joint_losses));
    let physics = CalibrationScenario { joint_losses: config.sim.joint_losses, ..scenario.clone() };
    let mut envs = VecEnv::new(config, 1)?;
    envs.set_temperatures(0, scenario.ambient_c, &[scenario.initial_c; NUM_MOTORS]);
    let (mut speed_sum, mut steps) = (0.0f32, 0usize);
    let (mut crossing, mut terminated_s) = (None, None);
    let mut final_temperatures = envs.envs()[0].thermal().motor_temperatures();
    let max_steps = (scenario.max_duration_s / dt) as usize;
    while steps < max_steps {
        let velocity = envs.envs()[0].world().base_state().linear_velocity;
        drive(&mut envs, driver, steps)?;
        steps += 1;
        speed_sum += velocity.x.hypot(velocity.y);
        // The episode outlasts the walk, so a report is a fall: the env has reset with fresh
        // temperatures, and the walk ends there.
        if !envs.drain_reports().is_empty() {
            terminated_s = Some(steps as f32 * dt);
            break;
        }
        final_temperatures = envs.envs()[0].thermal().motor_temperatures();
        if let Some(event) = envs.envs()[0].thermal().first_overheat {
            crossing = Some(event);
            break;
        }
    }
    let hottest = crossing.map(|event| event.motor).unwrap_or_else(|| argmax(&final_temperatures));
    Ok(CalibrationReport {
        seconds_to_60c: crossing.map(|event| event.time_s),
        terminated_s,
        hottest_motor: MOTOR_NAMES[hottest].to_string(),
        final_temperatures_c: final_temperatures.to_vec(),
        mean_speed_m_s: speed_sum / steps.max(1) as f32,
        walked_s: steps as f32 * dt,
        cooling_time_constants_s: cooling_time_constants(&model, scenario.ambient_c, 60.0),
        scenario: physics,
    })
}

fn argmax(values: &[f32; NUM_JOINTS]) -> usize {
    (0..values.len()).fold(0, |best, index| if values[index] > values[best] { index } else { best })
}

/// Time for each motor to cover 1 - 1/e of its way from `start` (C) to its rest steady state, s.
pub fn cooling_time_constants(model: &ThermalModel, ambient: f64, start: f64) -> Vec<f64> {
    let mut temperatures = NodeVector::from_element(ambient);
    for motor in 0..NUM_MOTORS {
        temperatures[motor] = start;
    }
    temperatures[crate::thermal::COMPUTER] = ambient + model.computer_steady_offset();
    let rest_heat = |t: &NodeVector| model.heat_inputs(&[0.0; NUM_MOTORS], &[0.0; NUM_MOTORS], t);
    // Steady state at rest: march four hours.
    let mut steady = temperatures;
    for _ in 0..(4.0 * 3600.0 / model.params.interval_s) as usize {
        let heat = rest_heat(&steady);
        model.step(&mut steady, &heat, 0.0);
    }
    let mut constants = vec![f64::NAN; NUM_MOTORS];
    let mut time = 0.0;
    while constants.iter().any(|value| value.is_nan()) && time < 4.0 * 3600.0 {
        let heat = rest_heat(&temperatures);
        model.step(&mut temperatures, &heat, 0.0);
        time += model.params.interval_s;
        for motor in 0..NUM_MOTORS {
            let remaining = (temperatures[motor] - steady[motor]) / (start - steady[motor]);
            if constants[motor].is_nan() && remaining <= (-1.0f64).exp() {
                constants[motor] = time;
            }
        }
    }
    constants
}

/// The Table II heating check on one evaluation course, with the scripted trot standing in for the
/// nominal policy until one exists: 3 kg, motors at 58 C, 1 m/s forward, up to 30 s per trial.
#[derive(Debug, Clone, Serialize)]
pub struct CourseReport {
    /// `stairs_course` or `slope_course`.
    pub terrain: String,
    /// Trials run.
    pub trials: usize,
    /// Trials that crossed the 6 m course.
    pub crossed: usize,
    /// Trials whose episode ended (a fall; episodes outlast the 30 s limit) before crossing.
    pub terminated: usize,
    /// Trials in which a motor exceeded 60 C before the trial ended.
    pub overheated: usize,
    /// Mean over trials of the peak motor temperature until the trial ended, C.
    pub mean_peak_c: f32,
    /// Mean heating rate of the hottest motor, C/s.
    pub mean_heating_rate_c_per_s: f32,
}

/// Runs `trials` scripted-trot trials on a course (`TerrainKind::StairsCourse` or `SlopeCourse`).
pub fn run_course(
    kind: crate::terrain::TerrainKind,
    trials: usize,
    params: Option<ThermalParams>,
    joint_losses: bool,
) -> Result<CourseReport> {
    run_course_with(kind, trials, params, &mut ScriptedTrot::new(trials, 1.0).with_joint_losses(joint_losses))
}

/// Runs `trials` trials on a course under `driver`.
pub fn run_course_with(
    kind: crate::terrain::TerrainKind,
    trials: usize,
    params: Option<ThermalParams>,
    driver: &mut dyn Driver,
) -> Result<CourseReport> {
    let terrain = TerrainConfig { kind, ..TerrainConfig::default() };
    let randomization =
        RandomizationConfig { added_mass_kg: [3.0, 3.0], xy_offset_m: 0.3, ..RandomizationConfig::none() };
    let mut config = scenario_env(driver, trials, terrain, randomization, 40.0, params);
    straight_commands(&mut config, 1.0);
    let dt = config.policy_dt();
    let mut envs = VecEnv::new(config, 1)?;
    for index in 0..trials {
        envs.set_temperatures(index, 25.0, &[58.0; NUM_MOTORS]);
    }
    let start_x: Vec<f32> = envs.envs().iter().map(|env| env.world().base_state().position.x).collect();
    // Each trial's outcome: (crossed, seconds), and its thermal record up to then. A trial whose
    // episode ends is over: its env resets with fresh temperatures, which must not count.
    let mut finished = vec![None::<(bool, f32)>; trials];
    let mut peaks = vec![58.0f32; trials];
    let mut overheated = vec![false; trials];
    let steps = (30.0 / dt) as usize;
    for step in 0..steps {
        drive(&mut envs, driver, step)?;
        for report in envs.drain_reports() {
            finished[report.env_id].get_or_insert((false, step as f32 * dt));
        }
        for (index, env) in envs.envs().iter().enumerate() {
            if finished[index].is_some() {
                continue;
            }
            peaks[index] = peaks[index].max(env.thermal().peak_c);
            overheated[index] |= env.thermal().first_overheat.is_some();
            // Crossed: 6 m of course past the 3 m run-up, measured from the spawn point at x = 1.5.
            if env.world().base_state().position.x - start_x[index] > 1.5 + 6.0 {
                finished[index] = Some((true, step as f32 * dt));
            }
        }
        if finished.iter().all(Option::is_some) {
            break;
        }
    }
    let durations: Vec<f32> = finished.iter().map(|value| value.map_or(30.0, |(_, time)| time.max(dt))).collect();
    let rate = peaks.iter().zip(&durations).map(|(peak, time)| (peak - 58.0) / time).sum::<f32>() / trials as f32;
    Ok(CourseReport {
        terrain: format!("{kind:?}"),
        trials,
        crossed: finished.iter().filter(|value| matches!(value, Some((true, _)))).count(),
        terminated: finished.iter().filter(|value| matches!(value, Some((false, _)))).count(),
        overheated: overheated.iter().filter(|value| **value).count(),
        mean_peak_c: peaks.iter().sum::<f32>() / trials as f32,
        mean_heating_rate_c_per_s: rate,
    })
}
