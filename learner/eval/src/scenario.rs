//! The evaluation scenarios behind the Evaluator service: each request's parameters checked into
//! a typed scenario before any work, then run policy by policy on the calling (blocking) thread
//! with progress and cancellation, into one result with its tables and CSV files.

use std::collections::BTreeMap;

use serde::Serialize;
use thermoloco_actor::ActingPolicy;
use thermoloco_core::TrainConfig;
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::terrain::TerrainKind;
use thermoloco_envs::thermal::Protection;
use thermoloco_envs::{EnvConfig, VecEnv};

use crate::error::{invalid, EvalError, Result};
use crate::long_course::LongCourse;
use crate::long_horizon::LongHorizon;
use crate::step_commands::StepCommands;
use crate::terrain_trials::{Steering, TerrainTrials};
use crate::walk::WalkCheck;

/// The scenario names a request can give.
pub const SCENARIOS: [&str; 5] = ["walk", "long_horizon", "step_commands", "terrain_trials", "long_course"];

/// Limits on what a request may ask (the evaluator's config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// Most robots (or trials) in one run.
    pub max_robots: usize,
    /// Longest simulated duration of one run, s.
    pub max_duration_s: f32,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_robots: 1024, max_duration_s: 3600.0 }
    }
}

/// A request's parameters, as the protocol carries them (unset: the scenario's default).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Parameters {
    /// Robots per run.
    pub robots: Option<u32>,
    /// Forward command, m/s.
    pub speed: Option<f32>,
    /// Duration, s.
    pub duration_s: Option<f32>,
    /// Every motor's start temperature, C.
    pub motor_c: Option<f32>,
    /// Start temperatures, one run each, C.
    pub start_temperatures_c: Vec<f32>,
    /// Trials per terrain per start temperature.
    pub trials: Option<u32>,
    /// Terrains.
    pub terrains: Vec<String>,
    /// Payload, kg.
    pub payload_kg: Option<f32>,
    /// Seconds between command draws.
    pub command_interval_s: Option<f32>,
    /// Base height at the start, m (walk: standing on the ground).
    pub spawn_height_m: Option<f32>,
    /// Largest |forward command| drawn, m/s.
    pub max_lin_vel_x: Option<f32>,
    /// Largest |lateral command| drawn, m/s.
    pub max_lin_vel_y: Option<f32>,
    /// Largest |yaw-rate command| drawn, rad/s.
    pub max_ang_vel_yaw: Option<f32>,
    /// Course length, m (long course).
    pub course_length_m: Option<f32>,
    /// How the yaw command is set (terrain trials: `held` or `lane`).
    pub steering: Option<String>,
}

/// A checked scenario with all its settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "scenario", rename_all = "snake_case")]
pub enum Scenario {
    /// The walking check.
    Walk(WalkCheck),
    /// The paper's long-horizon walk (Fig. 5).
    LongHorizon(LongHorizon),
    /// Step commands at two temperatures (Fig. 6).
    StepCommands(StepCommands),
    /// Terrain traversal trials (Fig. 7, Table II).
    TerrainTrials(TerrainTrials),
    /// The long course (Fig. 8).
    LongCourse(LongCourse),
}

/// Start temperatures accepted, C.
const TEMPERATURE_RANGE_C: (f32, f32) = (-20.0, 90.0);

fn check_temperature(field: &str, value: f32) -> Result<f32> {
    let (low, high) = TEMPERATURE_RANGE_C;
    if !(value.is_finite() && (low..=high).contains(&value)) {
        return Err(invalid(field, format!("must be between {low} and {high} C, got {value}")));
    }
    Ok(value)
}

fn check_count(field: &str, value: Option<u32>, default: usize, limits: &Limits) -> Result<usize> {
    let Some(value) = value else { return Ok(default) };
    if value == 0 || value as usize > limits.max_robots {
        return Err(invalid(field, format!("must be between 1 and {}, got {value}", limits.max_robots)));
    }
    Ok(value as usize)
}

fn check_seconds(field: &str, value: Option<f32>, default: f32, limits: &Limits) -> Result<f32> {
    let Some(value) = value else { return Ok(default) };
    if !(value.is_finite() && value > 0.0 && value <= limits.max_duration_s) {
        return Err(invalid(field, format!("must be a duration in (0, {}] s, got {value}", limits.max_duration_s)));
    }
    Ok(value)
}

fn check_within(field: &str, value: Option<f32>, default: f32, (low, high): (f32, f32)) -> Result<f32> {
    let Some(value) = value else { return Ok(default) };
    if !(value.is_finite() && (low..=high).contains(&value)) {
        return Err(invalid(field, format!("must be between {low} and {high}, got {value}")));
    }
    Ok(value)
}

fn check_temperatures(field: &str, values: &[f32], default: &[f32]) -> Result<Vec<f32>> {
    if values.is_empty() {
        return Ok(default.to_vec());
    }
    values.iter().map(|value| check_temperature(field, *value)).collect()
}

fn check_terrains(values: &[String], allowed: &[TerrainKind], default: &[TerrainKind]) -> Result<Vec<TerrainKind>> {
    if values.is_empty() {
        return Ok(default.to_vec());
    }
    let names: Vec<&str> = allowed.iter().map(|kind| kind.name()).collect();
    values
        .iter()
        .map(|value| {
            TerrainKind::parse(value)
                .filter(|kind| allowed.contains(kind))
                .ok_or_else(|| invalid("terrains", format!("unknown terrain `{value}` (one of {})", names.join(", "))))
        })
        .collect()
}

impl Scenario {
    /// Checks `parameters` for scenario `name`; names the parameter at fault. An unknown scenario
    /// is [`EvalError::NotFound`].
    pub fn from_request(name: &str, parameters: &Parameters, seed: u64, limits: &Limits) -> Result<Self> {
        let speed_range = (-3.0, 3.0);
        match name {
            "walk" => {
                let default = WalkCheck::default();
                let terrains = check_terrains(
                    &parameters.terrains,
                    &[TerrainKind::Flat, TerrainKind::NearlyFlat, TerrainKind::StairsCourse, TerrainKind::SlopeCourse],
                    &[default.terrain],
                )?;
                let [terrain] = terrains[..] else {
                    return Err(invalid("terrains", "the walking check takes one terrain"));
                };
                Ok(Scenario::Walk(WalkCheck {
                    robots: check_count("robots", parameters.robots, default.robots, limits)?,
                    speed: check_within("speed", parameters.speed, default.speed, speed_range)?,
                    duration_s: check_seconds("duration_s", parameters.duration_s, default.duration_s, limits)?,
                    motor_c: check_temperature("motor_c", parameters.motor_c.unwrap_or(default.motor_c))?,
                    terrain,
                    seed,
                    spawn_height_m: parameters
                        .spawn_height_m
                        .map(|height| check_within("spawn_height_m", Some(height), 0.0, (0.1, 2.0)))
                        .transpose()?,
                }))
            }
            "long_horizon" => {
                let default = LongHorizon::default();
                Ok(Scenario::LongHorizon(LongHorizon {
                    robots: check_count("robots", parameters.robots, default.robots, limits)?,
                    duration_s: check_seconds("duration_s", parameters.duration_s, default.duration_s, limits)?,
                    command_interval_s: check_seconds(
                        "command_interval_s",
                        parameters.command_interval_s,
                        default.command_interval_s,
                        limits,
                    )?,
                    motor_c: check_temperature("motor_c", parameters.motor_c.unwrap_or(default.motor_c))?,
                    max_lin_vel_x: check_within(
                        "max_lin_vel_x",
                        parameters.max_lin_vel_x,
                        default.max_lin_vel_x,
                        (0.0, 3.0),
                    )?,
                    max_lin_vel_y: check_within(
                        "max_lin_vel_y",
                        parameters.max_lin_vel_y,
                        default.max_lin_vel_y,
                        (0.0, 2.0),
                    )?,
                    max_ang_vel_yaw: check_within(
                        "max_ang_vel_yaw",
                        parameters.max_ang_vel_yaw,
                        default.max_ang_vel_yaw,
                        (0.0, 4.0),
                    )?,
                    seed,
                }))
            }
            "step_commands" => {
                let default = StepCommands::default();
                Ok(Scenario::StepCommands(StepCommands {
                    robots: check_count("robots", parameters.robots, default.robots, limits)?,
                    hold_s: check_seconds("duration_s", parameters.duration_s, default.hold_s, limits)?,
                    start_temperatures_c: check_temperatures(
                        "start_temperatures_c",
                        &parameters.start_temperatures_c,
                        &default.start_temperatures_c,
                    )?,
                    seed,
                    ..default
                }))
            }
            "terrain_trials" => {
                let default = TerrainTrials::default();
                let courses = [TerrainKind::StairsCourse, TerrainKind::SlopeCourse];
                Ok(Scenario::TerrainTrials(TerrainTrials {
                    trials: check_count("trials", parameters.trials, default.trials, limits)?,
                    terrains: check_terrains(&parameters.terrains, &courses, &default.terrains)?,
                    start_temperatures_c: check_temperatures(
                        "start_temperatures_c",
                        &parameters.start_temperatures_c,
                        &default.start_temperatures_c,
                    )?,
                    payload_kg: check_within("payload_kg", parameters.payload_kg, default.payload_kg, (0.0, 10.0))?,
                    speed: check_within("speed", parameters.speed, default.speed, speed_range)?,
                    steering: Steering::from_parameter(parameters.steering.as_deref(), default.steering)?,
                    seed,
                    ..default
                }))
            }
            "long_course" => long_course_from(parameters, seed, limits),
            other => Err(EvalError::NotFound {
                what: "scenario".to_string(),
                name: format!("{other} (one of {})", SCENARIOS.join(", ")),
            }),
        }
    }

    /// The scenario's name.
    pub fn name(&self) -> &'static str {
        match self {
            Scenario::Walk(_) => "walk",
            Scenario::LongHorizon(_) => "long_horizon",
            Scenario::StepCommands(_) => "step_commands",
            Scenario::TerrainTrials(_) => "terrain_trials",
            Scenario::LongCourse(_) => "long_course",
        }
    }

    /// Units of progress per policy (robots, simulated seconds, or trials).
    pub fn units_per_policy(&self) -> u64 {
        match self {
            Scenario::Walk(check) => check.robots as u64,
            Scenario::LongHorizon(walk) => walk.duration_s.ceil() as u64,
            Scenario::StepCommands(steps) => (steps.robots * steps.start_temperatures_c.len()) as u64,
            Scenario::TerrainTrials(trials) => {
                (trials.trials * trials.terrains.len() * trials.start_temperatures_c.len()) as u64
            }
            Scenario::LongCourse(course) => course.robots as u64 * course.length_m.floor() as u64,
        }
    }
}

/// The long course's settings from a request: `duration_s` is its time limit (default: twice the
/// course at the commanded speed), `motor_c` every motor's start temperature.
fn long_course_from(parameters: &Parameters, seed: u64, limits: &Limits) -> Result<Scenario> {
    let default = LongCourse::default();
    let length_m = check_within("course_length_m", parameters.course_length_m, default.length_m, (1.0, 5000.0))?;
    let speed = check_within("speed", parameters.speed, default.speed, (0.2, 3.0))?;
    let walk_s = (2.0 * length_m / speed).min(limits.max_duration_s);
    Ok(Scenario::LongCourse(LongCourse {
        robots: check_count("robots", parameters.robots, default.robots, limits)?,
        length_m,
        speed,
        payload_kg: check_within("payload_kg", parameters.payload_kg, default.payload_kg, (0.0, 10.0))?,
        motor_c: check_temperature("motor_c", parameters.motor_c.unwrap_or(default.motor_c))?,
        time_limit_s: check_seconds("duration_s", parameters.duration_s, walk_s, limits)?,
        seed,
        ..default
    }))
}

/// Progress and cancellation of a running evaluation.
pub struct Control<'a> {
    /// Threads of the envs it builds.
    pub threads: usize,
    /// Whether the evaluation has been cancelled (asked, or its client gone).
    cancelled: &'a (dyn Fn() -> bool + Sync),
    /// Called with each increment of units done.
    progress: &'a mut dyn FnMut(u64),
    /// The evaluation's replay and the policy being run, when one was asked.
    #[cfg(feature = "replay")]
    replay: Option<(&'a crate::replay::Replay, &'a str)>,
}

impl<'a> Control<'a> {
    /// A control that asks `cancelled` between steps and reports increments to `progress`.
    pub fn new(threads: usize, cancelled: &'a (dyn Fn() -> bool + Sync), progress: &'a mut dyn FnMut(u64)) -> Self {
        Self {
            threads: threads.max(1),
            cancelled,
            progress,
            #[cfg(feature = "replay")]
            replay: None,
        }
    }

    /// Records the runs of `policy` into `replay`.
    #[cfg(feature = "replay")]
    pub fn with_replay(mut self, replay: &'a crate::replay::Replay, policy: &'a str) -> Self {
        self.replay = Some((replay, policy));
        self
    }

    /// Records the first robots of `envs` into the evaluation's replay as the run `run`, when a
    /// replay was asked (otherwise nothing).
    pub fn watch(&self, envs: &mut VecEnv, run: &str) {
        #[cfg(feature = "replay")]
        if let Some((replay, policy)) = self.replay {
            replay.watch(envs, policy, run);
        }
        #[cfg(not(feature = "replay"))]
        let _ = (envs, run);
    }

    /// [`EvalError::Cancelled`] once the evaluation is cancelled.
    pub fn check_cancelled(&self) -> Result<()> {
        if (self.cancelled)() {
            return Err(EvalError::Cancelled);
        }
        Ok(())
    }

    /// Reports `units` more done.
    pub fn advance(&mut self, units: u64) {
        if units > 0 {
            (self.progress)(units);
        }
    }
}

/// Holds every env's command at `commands` (forward m/s, lateral m/s, yaw rad/s): never resampled,
/// never zeroed, never steered (heading mode off).
pub fn hold_commands(env: &mut EnvConfig, [forward, lateral, yaw]: [f32; 3]) {
    env.commands.lin_vel_x = [forward, forward];
    env.commands.lin_vel_y = [lateral, lateral];
    env.commands.ang_vel_yaw = [yaw, yaw];
    env.commands.zero_below = 0.0;
    env.commands.resample_interval_s = 1.0e6;
    env.commands.heading_command = false;
}

/// The envs of `env` with every motor at `start_c` in `ambient_c` ambient and thermal protection
/// off, on `threads` threads.
pub fn envs_from(env: EnvConfig, start_c: f32, ambient_c: f32, threads: usize) -> Result<VecEnv> {
    envs_with(env, start_c, ambient_c, Protection::Off, threads)
}

/// The envs of `env` with every motor at `start_c` in `ambient_c` ambient and `protection` above
/// T_max, on `threads` threads.
pub fn envs_with(
    mut env: EnvConfig,
    start_c: f32,
    ambient_c: f32,
    protection: Protection,
    threads: usize,
) -> Result<VecEnv> {
    env.thermal.protection = protection;
    env.thermal.initial_motor_c = [start_c, start_c];
    env.thermal.ambient_c = [ambient_c, ambient_c];
    env.validate()?;
    let count = env.num_envs;
    let mut envs = VecEnv::new(env, threads)?;
    for index in 0..count {
        envs.set_temperatures(index, f64::from(ambient_c), &[f64::from(start_c); NUM_JOINTS]);
    }
    Ok(envs)
}

/// One policy step of `envs` with `policy` acting with its means (a residual on its frozen nominal).
pub fn step_policy(policy: &ActingPolicy, envs: &mut VecEnv) -> Result<()> {
    step_policy_observed(policy, envs, |_, _| {})
}

/// [`step_policy`], first showing `observe` the envs and what the policy chose (`Acted::mean`, shape
/// [N, 12]: a residual policy's residual actions, its frozen nominal's in `Acted::nominal`).
pub fn step_policy_observed(
    policy: &ActingPolicy,
    envs: &mut VecEnv,
    observe: impl FnOnce(&VecEnv, &thermoloco_actor::Acted),
) -> Result<()> {
    let buffers = envs.buffers();
    let acted = policy.act(&buffers.histories, &buffers.residual, envs.num_envs());
    observe(envs, &acted);
    match acted.nominal {
        Some(nominal) => envs.step(&nominal, Some(&acted.mean))?,
        None => envs.step(&acted.mean, None)?,
    };
    Ok(())
}

/// One policy's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum PolicyReport {
    /// The walking check's.
    Walk(crate::walk::WalkReport),
    /// The long-horizon walk's.
    LongHorizon(crate::long_horizon::LongHorizonReport),
    /// The step commands'.
    StepCommands(crate::step_commands::StepCommandsReport),
    /// The terrain trials'.
    TerrainTrials(crate::terrain_trials::TerrainTrialsReport),
    /// The long course's.
    LongCourse(crate::long_course::LongCourseReport),
}

/// Runs `scenario` with one policy.
pub fn run_policy(
    scenario: &Scenario,
    policy: &ActingPolicy,
    trained: &TrainConfig,
    control: &mut Control<'_>,
) -> Result<PolicyReport> {
    control.check_cancelled()?;
    Ok(match scenario {
        Scenario::Walk(check) => {
            let report = crate::walk::walk_watched(policy, trained, check, control)?;
            control.advance(check.robots as u64);
            PolicyReport::Walk(report)
        }
        Scenario::LongHorizon(walk) => {
            PolicyReport::LongHorizon(crate::long_horizon::run(policy, trained, walk, control)?)
        }
        Scenario::StepCommands(steps) => {
            PolicyReport::StepCommands(crate::step_commands::run(policy, trained, steps, control)?)
        }
        Scenario::TerrainTrials(trials) => {
            PolicyReport::TerrainTrials(crate::terrain_trials::run(policy, trained, trials, control)?)
        }
        Scenario::LongCourse(course) => {
            PolicyReport::LongCourse(crate::long_course::run(policy, trained, course, control)?)
        }
    })
}

fn to_json(value: &impl Serialize) -> Result<serde_json::Value> {
    serde_json::to_value(value).map_err(|error| invalid("report", error.to_string()))
}

/// The reports of every policy, by name, in request order.
pub type Reports = Vec<(String, PolicyReport)>;

/// What one evaluation returns: every number, its tables and its files.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `result.json`'s text.
    pub result_json: String,
    /// `tables.md`'s text.
    pub tables_md: String,
    /// Every file of the results folder, by name (result.json, tables.md, CSVs, PNG plots).
    pub files: BTreeMap<String, Vec<u8>>,
}

/// Assembles an evaluation's result from its reports.
pub fn assemble(scenario: &Scenario, reports: &Reports) -> Result<Evaluation> {
    let by_policy = reports
        .iter()
        .map(|(name, report)| Ok((name.clone(), to_json(report)?)))
        .collect::<Result<serde_json::Map<String, serde_json::Value>>>()?;
    let value = serde_json::json!({
        "scenario": scenario.name(),
        "policies": reports.iter().map(|(name, _)| name.clone()).collect::<Vec<_>>(),
        "request": to_json(scenario)?,
        "reports": by_policy,
    });
    let result_json = serde_json::to_string_pretty(&value).map_err(|error| invalid("report", error.to_string()))?;
    let tables_md = crate::tables::markdown(scenario, reports);
    let mut files = crate::tables::csv_files(scenario, reports);
    files.extend(crate::plots::png_files(scenario, reports));
    files.insert("result.json".to_string(), result_json.clone().into_bytes());
    files.insert("tables.md".to_string(), tables_md.clone().into_bytes());
    Ok(Evaluation { result_json, tables_md, files })
}
