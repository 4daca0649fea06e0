//! The long course (Fig. 8, the simulated stand-in for the paper's 650 m hardware walk): robots
//! carry 3 kg along a straight lane of flat, rough, slope and stairs ground, up and down
//! (`thermoloco_envs::terrain::long_course`), at 1 m/s with a heading controller holding them on
//! the lane's middle, the real robot's torque cut above T_max on, from 30 C in 25 C air. Per robot:
//! the first overheat, completion or fall (and where), the hottest motor every second; for a
//! residual policy, its RMS action per joint per band of the hottest motor's temperature (Fig. 8c).

use serde::Serialize;
use thermoloco_actor::ActingPolicy;
use thermoloco_core::TrainConfig;
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::terrain::long_course::{lap_section, LapSection, LAP_M, RUN_UP_M, WIDTH_M};
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::thermal::{Protection, MOTOR_NAMES};
use thermoloco_envs::{EndReason, EnvConfig, VecEnv};

use crate::error::Result;
use crate::scenario::{envs_with, hold_commands, step_policy_observed, Control};
use crate::terrain_trials::hottest_of;

/// Settings of the long course.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongCourse {
    /// Robots, each with its own friction, centre-of-mass shift and spawn offset (8).
    pub robots: usize,
    /// Course length, m (650, paper).
    pub length_m: f32,
    /// Forward command, m/s (1).
    pub speed: f32,
    /// Payload on the base, kg (3, paper).
    pub payload_kg: f32,
    /// Every motor's start temperature, C (30).
    pub motor_c: f32,
    /// Ambient temperature, C (25).
    pub ambient_c: f32,
    /// Longest walk, s (twice the course at the commanded speed).
    pub time_limit_s: f32,
    /// What the motor driver does above T_max (`cut`, as the hardware's protection).
    pub protection: Protection,
    /// Seed.
    pub seed: u64,
}

impl Default for LongCourse {
    fn default() -> Self {
        Self {
            robots: 8,
            length_m: 650.0,
            speed: 1.0,
            payload_kg: 3.0,
            motor_c: 30.0,
            ambient_c: 25.0,
            time_limit_s: 1300.0,
            protection: Protection::Cut,
            seed: 0,
        }
    }
}

/// How a robot's walk of the course ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CourseOutcome {
    /// It reached the end.
    Completed,
    /// Its trunk touched the ground or it tipped over.
    Fell,
    /// Less than [`STUCK_PROGRESS_M`] forward in the last [`STUCK_WINDOW_S`].
    Stuck,
    /// Still walking at the time limit.
    TimedOut,
}

/// A robot that gained less than this in [`STUCK_WINDOW_S`] is stuck, m.
pub const STUCK_PROGRESS_M: f32 = 1.0;
/// The window of the stuck rule, s.
pub const STUCK_WINDOW_S: usize = 30;
/// How far ahead on the lane's middle the heading controller aims, m.
pub const LOOKAHEAD_M: f32 = 2.0;

/// Bands of the hottest motor's temperature for the residual's RMS action, C: below the first
/// edge, between edges, at or above the last.
pub const BAND_EDGES_C: [f32; 5] = [40.0, 45.0, 50.0, 55.0, 60.0];

/// One robot's walk.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CourseWalk {
    /// How it ended.
    pub outcome: CourseOutcome,
    /// When it ended, s.
    pub ended_s: f32,
    /// Distance along the course when it ended, m.
    pub distance_m: f32,
    /// Section of the lap where it ended (`flat`, `rough`, `slope`, `stairs`).
    pub ended_on: String,
    /// Why its episode ended, if it fell (`base_contact`, `link_contact`, `tilt`, `blow_up`).
    pub fall_reason: Option<String>,
    /// When its first motor passed T_max, s.
    pub first_overheat_s: Option<f32>,
    /// Which motor (`MOTOR_NAMES`).
    pub overheated_motor: Option<String>,
    /// Hottest motor temperature of the walk, C.
    pub peak_c: f32,
    /// Hottest motor temperature at the end of each second walked, C.
    pub hottest_c_every_s: Vec<f32>,
}

/// The residual policy's RMS action per joint per band of the hottest motor's temperature (Fig. 8c).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualRms {
    /// Band labels (`<40`, `40-45`, ..., `>=60`).
    pub bands: Vec<String>,
    /// RMS of the residual's mean action per band and joint (`None`: no step in the band), shape [bands][12].
    pub rms: Vec<Option<[f32; NUM_JOINTS]>>,
    /// Policy steps per band.
    pub steps: Vec<u64>,
}

/// What the long course reports for one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongCourseReport {
    /// Robots that reached the end.
    pub completed: usize,
    /// Robots that fell.
    pub fell: usize,
    /// Robots that got stuck.
    pub stuck: usize,
    /// Robots still walking at the time limit.
    pub timed_out: usize,
    /// Robots whose first motor passed T_max.
    pub overheated: usize,
    /// Each robot.
    pub robots: Vec<CourseWalk>,
    /// The residual's RMS action by temperature band (a residual policy only).
    pub residual_rms: Option<ResidualRms>,
    /// The settings.
    pub settings: LongCourse,
}

/// legged_gym's heading command: a yaw rate of 0.5 times the heading error, clipped to +-1 rad/s,
/// the target heading pointing at the lane's middle [`LOOKAHEAD_M`] ahead. `lateral_m` is the
/// base's offset to the left of the middle, `yaw` its heading, rad (0 along the course).
pub fn heading_command(lateral_m: f32, yaw: f32) -> f32 {
    let target = (-lateral_m).atan2(LOOKAHEAD_M);
    let error = (target - yaw + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
    (0.5 * error).clamp(-1.0, 1.0)
}

/// Band index of a hottest-motor temperature.
pub fn band_of(hottest_c: f32) -> usize {
    BAND_EDGES_C.iter().take_while(|edge| hottest_c >= **edge).count()
}

/// Labels of the bands.
pub fn band_labels() -> Vec<String> {
    let mut labels = vec![format!("<{:.0}", BAND_EDGES_C[0])];
    labels.extend(BAND_EDGES_C.windows(2).map(|pair| format!("{:.0}-{:.0}", pair[0], pair[1])));
    labels.push(format!(">={:.0}", BAND_EDGES_C[BAND_EDGES_C.len() - 1]));
    labels
}

/// Sums of squared residual actions per band and joint.
#[derive(Debug, Clone)]
pub struct RmsAccumulator {
    squares: Vec<[f64; NUM_JOINTS]>,
    steps: Vec<u64>,
}

impl Default for RmsAccumulator {
    fn default() -> Self {
        Self { squares: vec![[0.0; NUM_JOINTS]; BAND_EDGES_C.len() + 1], steps: vec![0; BAND_EDGES_C.len() + 1] }
    }
}

impl RmsAccumulator {
    /// Adds one robot's residual action, shape [12], taken with its hottest motor at `hottest_c`.
    pub fn add(&mut self, hottest_c: f32, action: &[f32]) {
        debug_assert_eq!(action.len(), NUM_JOINTS);
        let band = band_of(hottest_c);
        for (sum, value) in self.squares[band].iter_mut().zip(action) {
            *sum += f64::from(*value) * f64::from(*value);
        }
        self.steps[band] += 1;
    }

    /// The RMS per band and joint.
    pub fn finish(&self) -> ResidualRms {
        let rms = self
            .squares
            .iter()
            .zip(&self.steps)
            .map(|(sums, steps)| (*steps > 0).then(|| sums.map(|sum| (sum / *steps as f64).sqrt() as f32)))
            .collect();
        ResidualRms { bands: band_labels(), rms, steps: self.steps.clone() }
    }
}

/// The course's envs: the trained physics, control and observations on the long course; payload,
/// friction and centre-of-mass shift as trials draw them; commands set by the heading controller.
fn course_env(trained: &TrainConfig, settings: &LongCourse) -> EnvConfig {
    let mut env = EnvConfig {
        num_envs: settings.robots,
        seed: settings.seed,
        terrain: TerrainConfig {
            kind: TerrainKind::LongCourse,
            long_course_length_m: settings.length_m,
            ..trained.env.terrain.clone()
        },
        randomization: crate::terrain_trials::course_randomization(trained, settings.payload_kg),
        ..trained.env.clone()
    };
    env.sim.episode_length_s = settings.time_limit_s + 10.0;
    hold_commands(&mut env, [settings.speed, 0.0, 0.0]);
    env
}

/// A robot's walk while it lasts.
#[derive(Default)]
struct Walker {
    ended: Option<(CourseOutcome, f32)>,
    fall_reason: Option<String>,
    first_overheat: Option<(f32, usize)>,
    peak_c: f32,
    distance_m: f32,
    distance_every_s: Vec<f32>,
    hottest_every_s: Vec<f32>,
    reported_m: u64,
}

/// Runs the long course with `policy` (trained under `trained`); `control` counts metres walked.
pub fn run(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    settings: &LongCourse,
    control: &mut Control<'_>,
) -> Result<LongCourseReport> {
    let env = course_env(trained, settings);
    let dt = env.policy_dt();
    let steps_per_second = (1.0 / dt).round().max(1.0) as usize;
    let mut envs = envs_with(env, settings.motor_c, settings.ambient_c, settings.protection, control.threads)?;
    control.watch(&mut envs, "long_course");
    let start_x = RUN_UP_M;
    let mut walkers: Vec<Walker> =
        (0..settings.robots).map(|_| Walker { peak_c: settings.motor_c, ..Walker::default() }).collect();
    let mut rms = RmsAccumulator::default();
    let steps = (settings.time_limit_s / dt).ceil() as usize;
    for step in 1..=steps {
        control.check_cancelled()?;
        steer(&mut envs, &walkers, settings.speed);
        step_and_measure(policy, &mut envs, &walkers, &mut rms)?;
        let time_s = step as f32 * dt;
        let fell = falls(&mut envs);
        for (index, walker) in walkers.iter_mut().enumerate() {
            if walker.ended.is_some() {
                continue;
            }
            if let Some(reason) = fell.iter().find(|(robot, _)| *robot == index).map(|(_, reason)| reason) {
                walker.ended = Some((CourseOutcome::Fell, time_s));
                walker.fall_reason = Some(reason.name().to_string());
                continue;
            }
            let env = &envs.envs()[index];
            let temperatures = env.thermal().motor_temperatures();
            let hottest = hottest_of(&temperatures);
            walker.peak_c = walker.peak_c.max(temperatures[hottest]);
            if walker.first_overheat.is_none() && temperatures[hottest] > crate::terrain_trials::RULES.max_temperature_c
            {
                walker.first_overheat = Some((time_s, hottest));
            }
            walker.distance_m = env.world().base_state().position.x - start_x;
            if walker.distance_m >= settings.length_m {
                walker.ended = Some((CourseOutcome::Completed, time_s));
            } else if step % steps_per_second == 0 {
                walker.hottest_every_s.push(temperatures[hottest]);
                walker.distance_every_s.push(walker.distance_m);
                let seconds = walker.distance_every_s.len();
                if seconds > STUCK_WINDOW_S
                    && walker.distance_m - walker.distance_every_s[seconds - 1 - STUCK_WINDOW_S] < STUCK_PROGRESS_M
                {
                    walker.ended = Some((CourseOutcome::Stuck, time_s));
                }
            }
        }
        if step % steps_per_second == 0 || walkers.iter().all(|walker| walker.ended.is_some()) {
            report_metres(&mut walkers, settings.length_m, control);
        }
        if walkers.iter().all(|walker| walker.ended.is_some()) {
            break;
        }
    }
    report_metres(&mut walkers, settings.length_m, control);
    let is_residual = policy.stage() == thermoloco_envs::Stage::Residual;
    Ok(summarise(walkers, is_residual.then(|| rms.finish()), settings))
}

/// Sets each walking robot's command: the forward speed and the heading controller's yaw rate.
fn steer(envs: &mut VecEnv, walkers: &[Walker], speed: f32) {
    let middle = WIDTH_M / 2.0;
    for (env, walker) in envs.envs_mut().iter_mut().zip(walkers) {
        if walker.ended.is_some() {
            continue;
        }
        let base = env.world().base_state();
        let yaw = thermoloco_envs::calibration::yaw_of(base.rotation);
        env.set_commands([speed, 0.0, heading_command(base.position.y - middle, yaw)]);
    }
}

/// One policy step; the residual's actions of the walking robots go into `rms` by their hottest motor.
fn step_and_measure(
    policy: &ActingPolicy,
    envs: &mut VecEnv,
    walkers: &[Walker],
    rms: &mut RmsAccumulator,
) -> Result<()> {
    step_policy_observed(policy, envs, |envs, acted| {
        // Only a residual policy has residual actions to measure.
        if acted.nominal.is_none() {
            return;
        }
        for (index, (env, walker)) in envs.envs().iter().zip(walkers).enumerate() {
            if walker.ended.is_none() {
                let temperatures = env.thermal().motor_temperatures();
                rms.add(temperatures[hottest_of(&temperatures)], &acted.mean[index * NUM_JOINTS..][..NUM_JOINTS]);
            }
        }
    })
}

/// The robots whose episode ended in a fall this step, with the reason.
fn falls(envs: &mut VecEnv) -> Vec<(usize, EndReason)> {
    envs.drain_reports()
        .into_iter()
        .filter(|report| report.reason != EndReason::TimeOut)
        .map(|report| (report.env_id, report.reason))
        .collect()
}

/// Reports the metres walked since the last report (a robot that ended counts the whole course).
fn report_metres(walkers: &mut [Walker], length_m: f32, control: &mut Control<'_>) {
    let mut advanced = 0;
    for walker in walkers {
        let done = if walker.ended.is_some() { length_m } else { walker.distance_m.clamp(0.0, length_m) };
        let done = (done.floor() as u64).max(walker.reported_m);
        advanced += done - walker.reported_m;
        walker.reported_m = done;
    }
    control.advance(advanced);
}

fn section_name(section: LapSection) -> &'static str {
    match section {
        LapSection::Flat => "flat",
        LapSection::Rough => "rough",
        LapSection::Slope => "slope",
        LapSection::Stairs => "stairs",
    }
}

/// The report from the robots' walks.
fn summarise(walkers: Vec<Walker>, residual_rms: Option<ResidualRms>, settings: &LongCourse) -> LongCourseReport {
    let terrain = TerrainConfig { long_course_length_m: settings.length_m, ..TerrainConfig::default() };
    let robots: Vec<CourseWalk> = walkers
        .into_iter()
        .map(|walker| {
            let (outcome, ended_s) = walker.ended.unwrap_or((CourseOutcome::TimedOut, settings.time_limit_s));
            let along = walker.distance_m.clamp(0.0, settings.length_m).rem_euclid(LAP_M);
            CourseWalk {
                outcome,
                ended_s,
                distance_m: walker.distance_m,
                ended_on: section_name(lap_section(along, &terrain)).to_string(),
                fall_reason: walker.fall_reason,
                first_overheat_s: walker.first_overheat.map(|(time, _)| time),
                overheated_motor: walker.first_overheat.map(|(_, motor)| MOTOR_NAMES[motor].to_string()),
                peak_c: walker.peak_c,
                hottest_c_every_s: walker.hottest_every_s,
            }
        })
        .collect();
    let count = |outcome: CourseOutcome| robots.iter().filter(|robot| robot.outcome == outcome).count();
    LongCourseReport {
        completed: count(CourseOutcome::Completed),
        fell: count(CourseOutcome::Fell),
        stuck: count(CourseOutcome::Stuck),
        timed_out: count(CourseOutcome::TimedOut),
        overheated: robots.iter().filter(|robot| robot.first_overheat_s.is_some()).count(),
        robots,
        residual_rms,
        settings: settings.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heading_controller_steers_back_to_the_middle_and_clips() {
        assert_eq!(heading_command(0.0, 0.0), 0.0);
        // 1 m left of the middle, facing along the course: aim atan(1/2) to the right, half of it.
        let expected = 0.5 * (-1.0f32).atan2(LOOKAHEAD_M);
        assert!((heading_command(1.0, 0.0) - expected).abs() < 1e-6);
        assert!(heading_command(-1.0, 0.0) > 0.0);
        // Facing backwards the error is about pi: clipped to 1 rad/s.
        assert_eq!(heading_command(0.0, 3.0).abs(), 1.0);
        // Already turned toward the target: no command; the wrap keeps a full turn the same.
        let target = (-0.5f32).atan2(LOOKAHEAD_M);
        assert!(heading_command(0.5, target).abs() < 1e-6);
        assert!((heading_command(0.5, target + std::f32::consts::TAU)).abs() < 1e-5);
    }

    #[test]
    fn residual_rms_goes_into_the_hottest_motors_band() {
        assert_eq!(band_labels(), vec!["<40", "40-45", "45-50", "50-55", "55-60", ">=60"]);
        assert_eq!((band_of(39.9), band_of(40.0), band_of(59.99), band_of(60.0), band_of(75.0)), (0, 1, 4, 5, 5));
        let mut rms = RmsAccumulator::default();
        let mut action = [0.0f32; NUM_JOINTS];
        action[2] = 3.0;
        rms.add(52.0, &action);
        action[2] = 4.0;
        action[0] = 1.0;
        rms.add(54.0, &action);
        let finished = rms.finish();
        assert_eq!(finished.steps, vec![0, 0, 0, 2, 0, 0]);
        assert_eq!(finished.rms[0], None);
        let band = finished.rms[3].unwrap();
        // sqrt((9 + 16) / 2) and sqrt((0 + 1) / 2).
        assert!((band[2] - 12.5f32.sqrt()).abs() < 1e-6);
        assert!((band[0] - 0.5f32.sqrt()).abs() < 1e-6);
        assert_eq!(band[1], 0.0);
    }
}
