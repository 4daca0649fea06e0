//! The paper's terrain traversal trials (Fig. 7, Table II): the 0.1 m stairs and the 20-degree
//! slope courses, each 6 m long past a 3 m run-up; 3 kg payload, 1 m/s forward, every motor
//! starting at 30, 50 or 58 C, ambient 25 C, no thermal protection. Each trial is one outcome
//! (`outcome`); the report holds every trial, the outcome shares (Fig. 7) and Table II's cells.
//!
//! Trials differ by their spawn point (+-0.3 m), friction and centre-of-mass shift, drawn from the
//! ranges the policy was trained under, and by observation noise as trained; the trials of one
//! terrain and start temperature run side by side in one set of envs.
//!
//! The yaw command is held at zero (`Steering::Held`, the default: the policy alone keeps the
//! course straight) or set every step by the long course's lane controller aimed at the spawn line
//! (`Steering::Lane`: an operator holding the course direction, which separates a policy's terrain
//! skill from its yaw bias).

use serde::Serialize;
use thermoloco_actor::ActingPolicy;
use thermoloco_core::TrainConfig;
use thermoloco_envs::config::{RandomizationConfig, SimConfig};
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::sim::Vector;
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::thermal::MOTOR_NAMES;
use thermoloco_envs::{EndReason, EnvConfig, VecEnv};

use crate::error::{invalid, Result};
use crate::long_course::heading_command;
use crate::outcome::{Outcome, TrialRules, TrialSample, TrialTracker};
use crate::scenario::{envs_from, hold_commands, step_policy, Control};

/// Settings of the terrain trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainTrials {
    /// Courses (`stairs_course`, `slope_course`).
    pub terrains: Vec<TerrainKind>,
    /// Every motor's start temperature, one set of trials each, C (30, 50, 58).
    pub start_temperatures_c: Vec<f32>,
    /// Trials per course per start temperature (300).
    pub trials: usize,
    /// Payload on the base, kg (3).
    pub payload_kg: f32,
    /// Forward command, m/s (1).
    pub speed: f32,
    /// Ambient temperature, C (25).
    pub ambient_c: f32,
    /// How the yaw command is set (held at zero).
    pub steering: Steering,
    /// Seed.
    pub seed: u64,
}

/// How the trials' yaw command is set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Steering {
    /// Held at zero for the whole trial: the policy alone keeps the course direction.
    #[default]
    Held,
    /// Set every policy step by the lane controller (`long_course::heading_command`) aimed at the
    /// spawn line 2 m ahead: legged_gym's heading command, as an operator holding the course.
    Lane,
}

impl Steering {
    /// Every steering, by name.
    pub const ALL: [Steering; 2] = [Steering::Held, Steering::Lane];

    /// The steering's name in requests and reports (`held`, `lane`).
    pub fn name(self) -> &'static str {
        match self {
            Steering::Held => "held",
            Steering::Lane => "lane",
        }
    }

    /// The steering called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|steering| steering.name() == name)
    }

    /// The request's `steering` parameter checked: `default` when unset, an invalid parameter
    /// naming the field when unknown.
    pub fn from_parameter(value: Option<&str>, default: Self) -> Result<Self> {
        let Some(value) = value else {
            return Ok(default);
        };
        Self::from_name(value).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|steering| steering.name()).collect();
            invalid("steering", format!("unknown steering `{value}` (one of {})", names.join(", ")))
        })
    }
}

impl Default for TerrainTrials {
    fn default() -> Self {
        Self {
            terrains: vec![TerrainKind::StairsCourse, TerrainKind::SlopeCourse],
            start_temperatures_c: vec![30.0, 50.0, 58.0],
            trials: 300,
            payload_kg: 3.0,
            speed: 1.0,
            ambient_c: 25.0,
            steering: Steering::Held,
            seed: 0,
        }
    }
}

/// The rules every trial is judged by (README, "Evaluation scenarios").
pub const RULES: TrialRules = TrialRules {
    cross_progress_m: 1.5 + 6.0,
    course_start_m: 1.5,
    time_limit_s: 30.0,
    stuck_window_s: 10.0,
    stuck_progress_m: 0.5,
    corridor_half_width_m: 0.5,
    // A metre inside the edge: the spawn offset (0.3 m) and half the robot's length (0.2 m) and more.
    course_half_width_m: thermoloco_envs::terrain::COURSE_WIDTH_M / 2.0 - 1.0,
    max_turn_deg: 45.0,
    max_temperature_c: 60.0,
};

/// One trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialRecord {
    /// Course.
    pub terrain: String,
    /// Every motor's start temperature, C.
    pub start_c: f32,
    /// Index of the trial within its course and temperature.
    pub trial: usize,
    /// Its outcome.
    pub outcome: Outcome,
    /// Hottest motor temperature of the trial, C.
    pub peak_c: f32,
    /// The motor that reached the peak (`MOTOR_NAMES`).
    pub hottest_motor: String,
    /// Time on the course (entry to exit), s, for a crossed trial.
    pub traversal_s: Option<f32>,
    /// When the trial ended, s.
    pub ended_s: f32,
    /// Forward progress at the end, m.
    pub progress_m: f32,
    /// Largest |lateral offset|, m.
    pub max_lateral_m: f32,
    /// Largest |heading change|, degrees.
    pub max_turn_deg: f32,
}

/// The trials of one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainTrialsReport {
    /// Every trial, course by course, temperature by temperature.
    pub trials: Vec<TrialRecord>,
    /// The settings.
    pub settings: TerrainTrials,
    /// The rules.
    pub rules: TrialRules,
}

/// A mean with its offsets to the smallest and largest value (Table II's cells).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Mean.
    pub mean: f32,
    /// Smallest value minus the mean (zero or less).
    pub below: f32,
    /// Largest value minus the mean (zero or more).
    pub above: f32,
    /// Values.
    pub count: usize,
}

impl Spread {
    /// The spread of `values` (`None` when there are none).
    pub fn of(values: &[f32]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mean = values.iter().sum::<f32>() / values.len() as f32;
        let low = values.iter().copied().fold(f32::INFINITY, f32::min);
        let high = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        Some(Self { mean, below: low - mean, above: high - mean, count: values.len() })
    }

    /// As the paper prints it: `59.3 (-0.4/+0.6)`.
    pub fn cell(spread: Option<Self>) -> String {
        match spread {
            Some(spread) => format!("{:.1} ({:+.1}/{:+.1})", spread.mean, spread.below, spread.above),
            None => "--".to_string(),
        }
    }
}

impl TerrainTrialsReport {
    /// The trials on `terrain` from `start_c`.
    pub fn group(&self, terrain: &str, start_c: f32) -> impl Iterator<Item = &TrialRecord> + '_ {
        let terrain = terrain.to_string();
        self.trials.iter().filter(move |trial| trial.terrain == terrain && trial.start_c == start_c)
    }

    /// Outcome shares of one course and temperature, in `Outcome::ALL`'s order (Fig. 7).
    pub fn shares(&self, terrain: &str, start_c: f32) -> [f32; 5] {
        let mut counts = [0usize; 5];
        let mut total = 0;
        for trial in self.group(terrain, start_c) {
            counts[Outcome::ALL.iter().position(|outcome| *outcome == trial.outcome).expect("known outcome")] += 1;
            total += 1;
        }
        counts.map(|count| count as f32 / total.max(1) as f32)
    }

    /// Mean of the per-trial peak motor temperatures (Table II at 58 C).
    pub fn peak_spread(&self, terrain: &str, start_c: f32) -> Option<Spread> {
        Spread::of(&self.group(terrain, start_c).map(|trial| trial.peak_c).collect::<Vec<_>>())
    }

    /// Traversal time of the successful trials (Table II at 30 and 50 C).
    pub fn traversal_spread(&self, terrain: &str, start_c: f32) -> Option<Spread> {
        let times: Vec<f32> = self
            .group(terrain, start_c)
            .filter(|trial| trial.outcome == Outcome::Success)
            .filter_map(|trial| trial.traversal_s)
            .collect();
        Spread::of(&times)
    }
}

/// The randomisation of a course walk: a fixed `payload_kg`, spawn points within +-0.3 m, and the
/// friction and centre-of-mass shift ranges the policy was trained under; nothing else.
pub fn course_randomization(trained: &TrainConfig, payload_kg: f32) -> RandomizationConfig {
    RandomizationConfig {
        added_mass_kg: [payload_kg, payload_kg],
        xy_offset_m: 0.3,
        friction: trained.env.randomization.friction,
        com_shift_m: trained.env.randomization.com_shift_m,
        ..RandomizationConfig::none()
    }
}

/// The envs' settings on one course (the start temperature is set by `envs_from`).
fn trial_env(trained: &TrainConfig, settings: &TerrainTrials, terrain: TerrainKind) -> EnvConfig {
    let mut env = EnvConfig {
        num_envs: settings.trials,
        seed: settings.seed,
        terrain: TerrainConfig { kind: terrain, ..trained.env.terrain.clone() },
        randomization: course_randomization(trained, settings.payload_kg),
        sim: SimConfig { episode_length_s: RULES.time_limit_s + 10.0, ..trained.env.sim.clone() },
        ..trained.env.clone()
    };
    hold_commands(&mut env, [settings.speed, 0.0, 0.0]);
    env
}

/// Runs every trial of `settings` with `policy` (trained under `trained`); `control` gets each
/// finished trial and can cancel between steps.
pub fn run(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    settings: &TerrainTrials,
    control: &mut Control<'_>,
) -> Result<TerrainTrialsReport> {
    let mut trials = Vec::new();
    for &terrain in &settings.terrains {
        for &start_c in &settings.start_temperatures_c {
            trials.extend(run_group(policy, trained, settings, terrain, start_c, control)?);
        }
    }
    Ok(TerrainTrialsReport { trials, settings: settings.clone(), rules: RULES })
}

/// The trials of one course and start temperature, side by side.
fn run_group(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    settings: &TerrainTrials,
    terrain: TerrainKind,
    start_c: f32,
    control: &mut Control<'_>,
) -> Result<Vec<TrialRecord>> {
    let env = trial_env(trained, settings, terrain);
    let dt = env.policy_dt();
    let mut envs = envs_from(env, start_c, settings.ambient_c, control.threads)?;
    control.watch(&mut envs, &format!("{}_{start_c:.0}C", terrain.name()));
    let starts: Vec<_> = envs.envs().iter().map(|env| env.world().base_state().position).collect();
    let mut trackers = vec![TrialTracker::new(start_c); settings.trials];
    let steps = (RULES.time_limit_s / dt).ceil() as usize;
    for step in 1..=steps {
        control.check_cancelled()?;
        if settings.steering == Steering::Lane {
            steer_to_spawn_line(&mut envs, &starts, &trackers, settings.speed);
        }
        step_policy(policy, &mut envs)?;
        let fell: Vec<usize> = envs
            .drain_reports()
            .into_iter()
            .filter(|report| report.reason != EndReason::TimeOut)
            .map(|report| report.env_id)
            .collect();
        let mut newly_over = 0;
        for (index, (env, tracker)) in envs.envs().iter().zip(trackers.iter_mut()).enumerate() {
            if tracker.is_over() {
                continue;
            }
            let temperatures = env.thermal().motor_temperatures();
            let hottest_motor = hottest_of(&temperatures);
            let base = env.world().base_state();
            let offset = base.position - starts[index];
            let sample = TrialSample {
                time_s: step as f32 * dt,
                progress_m: offset.x,
                lateral_m: offset.y,
                turn_deg: thermoloco_envs::calibration::yaw_of(base.rotation).to_degrees(),
                hottest_c: temperatures[hottest_motor],
                hottest_motor,
                fell: fell.contains(&index),
            };
            tracker.record(sample, &RULES);
            newly_over += usize::from(tracker.is_over());
        }
        control.advance(newly_over as u64);
        if trackers.iter().all(TrialTracker::is_over) {
            break;
        }
    }
    let name = terrain.name().to_string();
    Ok(trackers
        .iter()
        .enumerate()
        .map(|(index, tracker)| TrialRecord {
            terrain: name.clone(),
            start_c,
            trial: index,
            outcome: tracker.outcome(),
            peak_c: tracker.peak_c,
            hottest_motor: MOTOR_NAMES[tracker.peak_motor].to_string(),
            traversal_s: tracker.traversal_s(),
            ended_s: tracker.ended_s().unwrap_or(RULES.time_limit_s),
            progress_m: tracker.progress_m,
            max_lateral_m: tracker.max_lateral_m,
            max_turn_deg: tracker.max_turn_deg,
        })
        .collect())
}

/// Sets the yaw command of every running trial from the lane controller, the lane being the line
/// through the trial's spawn point along the course (the corridor's middle).
fn steer_to_spawn_line(envs: &mut VecEnv, starts: &[Vector], trackers: &[TrialTracker], speed: f32) {
    for ((env, start), tracker) in envs.envs_mut().iter_mut().zip(starts).zip(trackers) {
        if tracker.is_over() {
            continue;
        }
        let base = env.world().base_state();
        let yaw = thermoloco_envs::calibration::yaw_of(base.rotation);
        env.set_commands([speed, 0.0, heading_command(base.position.y - start.y, yaw)]);
    }
}

/// The index of the hottest motor.
pub fn hottest_of(temperatures: &[f32; NUM_JOINTS]) -> usize {
    (0..NUM_JOINTS).max_by(|a, b| temperatures[*a].total_cmp(&temperatures[*b])).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_policy_trained_in_heading_mode_is_held_at_the_trials_command() {
        let mut trained = TrainConfig::laptop();
        trained.env.commands.heading_command = true;
        let settings = TerrainTrials::default();
        let env = trial_env(&trained, &settings, TerrainKind::StairsCourse);
        assert!(!env.commands.heading_command, "heading mode would steer the held yaw command");
        assert_eq!(env.commands.lin_vel_x, [settings.speed, settings.speed]);
        assert_eq!(env.commands.ang_vel_yaw, [0.0, 0.0]);
    }

    #[test]
    fn lane_steering_turns_a_robot_back_to_its_spawn_line_and_leaves_finished_trials_alone() {
        let trained = TrainConfig::laptop();
        let settings = TerrainTrials { trials: 3, steering: Steering::Lane, ..TerrainTrials::default() };
        let env = trial_env(&trained, &settings, TerrainKind::SlopeCourse);
        let mut envs = crate::scenario::envs_from(env, 30.0, 25.0, 1).unwrap();
        let mut starts: Vec<Vector> = envs.envs().iter().map(|env| env.world().base_state().position).collect();
        // Robot 0's line lies 1 m to its left: it is 1 m right of the middle and must turn left.
        starts[0].y += 1.0;
        let mut trackers = vec![TrialTracker::new(30.0); 3];
        let fall = TrialSample {
            time_s: 0.02,
            progress_m: 0.0,
            lateral_m: 0.0,
            turn_deg: 0.0,
            hottest_c: 30.0,
            hottest_motor: 0,
            fell: true,
        };
        trackers[2].record(fall, &RULES);
        assert!(trackers[2].is_over());
        steer_to_spawn_line(&mut envs, &starts, &trackers, 0.8);
        let yaws: Vec<f32> = envs
            .envs()
            .iter()
            .map(|env| thermoloco_envs::calibration::yaw_of(env.world().base_state().rotation))
            .collect();
        let commands: Vec<[f32; 3]> = envs.envs().iter().map(|env| env.commands()).collect();
        assert_eq!(commands[0][..2], [0.8, 0.0]);
        assert!((commands[0][2] - heading_command(-1.0, yaws[0])).abs() < 1e-6, "{commands:?}");
        assert!(commands[0][2] > 0.2, "1 m right of the line turns left: {commands:?}");
        assert!((commands[1][2] - heading_command(0.0, yaws[1])).abs() < 1e-6, "{commands:?}");
        assert!(commands[1][2].abs() < 0.05, "on its line and facing along it: {commands:?}");
        assert_eq!(commands[2], [settings.speed, 0.0, 0.0], "a finished trial keeps its held command");
        assert_eq!(Steering::from_name("lane"), Some(Steering::Lane));
        assert_eq!(Steering::from_name("wander"), None);
    }
}
