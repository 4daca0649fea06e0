//! The paper's long-horizon walk (section V-A, Fig. 6): robots walk for 800 s on nearly flat
//! ground with every motor starting at 20 C, new velocity commands every 30 s (x in [-2, 2] m/s,
//! y in [-1, 1] m/s, yaw in [-2, 2] rad/s), payload, centre-of-mass shift, persistent force and
//! ambient temperature drawn from the training ranges; when does each robot's first motor pass
//! T_max? A robot's trial ends at its fall (the env's reset would bring fresh temperatures).

use serde::Serialize;
use thermoloco_actor::{ActingPolicy, Rollout, RolloutWorker};
use thermoloco_core::TrainConfig;
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::thermal::MOTOR_NAMES;
use thermoloco_envs::{EnvConfig, VecEnv};

use crate::error::{invalid, Result};
use crate::scenario::Control;
use crate::walk::act;

/// Settings of the long-horizon walk.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongHorizon {
    /// Robots (each its own seed stream).
    pub robots: usize,
    /// Walk duration, s (800, paper).
    pub duration_s: f32,
    /// Seconds between command draws (30, paper).
    pub command_interval_s: f32,
    /// Every motor's temperature at the start, C (20, paper).
    pub motor_c: f32,
    /// Largest |forward command|, m/s (2, paper).
    pub max_lin_vel_x: f32,
    /// Largest |lateral command|, m/s (1, paper).
    pub max_lin_vel_y: f32,
    /// Largest |yaw-rate command|, rad/s (2, paper).
    pub max_ang_vel_yaw: f32,
    /// Seed.
    pub seed: u64,
}

impl Default for LongHorizon {
    fn default() -> Self {
        Self {
            robots: 64,
            duration_s: 800.0,
            command_interval_s: 30.0,
            motor_c: 20.0,
            max_lin_vel_x: 2.0,
            max_lin_vel_y: 1.0,
            max_ang_vel_yaw: 2.0,
            seed: 0,
        }
    }
}

/// One robot's walk.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RobotWalk {
    /// When its first motor passed T_max, s (`None`: never within the walk).
    pub first_overheat_s: Option<f32>,
    /// Which motor did (`MOTOR_NAMES`).
    pub overheated_motor: Option<String>,
    /// When it fell, s (`None`: walked to the end).
    pub fell_s: Option<f32>,
    /// Its hottest motor temperature of the walk, C.
    pub peak_c: f32,
    /// Mean planar velocity-tracking error |v_xy - command_xy| while it walked, m/s.
    pub mean_lin_vel_error: f32,
    /// Its payload, kg.
    pub payload_kg: f32,
    /// The magnitude of its persistent base force, N.
    pub force_n: f32,
    /// Its command when the walk ended (its fall, or the end): vx m/s, vy m/s, yaw rad/s.
    pub last_command: [f32; 3],
    /// Why its episode ended early (`base_contact`, `link_contact`, `tilt`, `blow_up`), if it fell.
    pub fall_reason: Option<String>,
}

/// What the long-horizon walk reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongHorizonReport {
    /// Robots whose first motor passed T_max before the end (or their fall).
    pub overheated: usize,
    /// Robots that fell.
    pub fell: usize,
    /// Median time to the first overheat over all robots, s; `None` when half or more never overheat.
    pub median_first_overheat_s: Option<f32>,
    /// Share of robots overheated by the end of each minute, shape [ceil(duration / 60)].
    pub overheated_by_minute: Vec<f32>,
    /// Mean hottest-motor temperature of the robots still walking at the end of each 10 s, C.
    pub mean_hottest_c_every_10s: Vec<f32>,
    /// Mean of the robots' tracking errors, m/s.
    pub mean_lin_vel_error: f32,
    /// Each robot.
    pub robots: Vec<RobotWalk>,
    /// The settings.
    pub scenario: LongHorizon,
}

/// Per-robot running state of the walk.
#[derive(Default)]
struct Tracker {
    fell_s: Option<f32>,
    fall_reason: Option<String>,
    error_sum: f64,
    error_steps: usize,
    payload_kg: f32,
    force_n: f32,
    last_command: [f32; 3],
}

/// The walk's envs: the trained physics, control, observations and rewards; nearly flat ground;
/// the training randomisation without pushes; fixed start temperatures and the paper's commands.
fn walk_env(trained: &TrainConfig, scenario: &LongHorizon) -> EnvConfig {
    let mut env = EnvConfig {
        num_envs: scenario.robots,
        seed: scenario.seed,
        terrain: TerrainConfig { kind: TerrainKind::NearlyFlat, ..trained.env.terrain.clone() },
        ..trained.env.clone()
    };
    env.sim.episode_length_s = scenario.duration_s + 10.0;
    env.randomization.pushes = false;
    env.randomization.random_initial_episode_step = false;
    env.commands.resample_interval_s = scenario.command_interval_s;
    env.commands.lin_vel_x = [-scenario.max_lin_vel_x, scenario.max_lin_vel_x];
    env.commands.lin_vel_y = [-scenario.max_lin_vel_y, scenario.max_lin_vel_y];
    env.commands.ang_vel_yaw = [-scenario.max_ang_vel_yaw, scenario.max_ang_vel_yaw];
    // The paper samples the yaw rate itself in this walk, whatever mode the policy trained in.
    env.commands.heading_command = false;
    env.thermal.initial_motor_c = [scenario.motor_c, scenario.motor_c];
    env.thermal.initial_motor_draw = thermoloco_envs::thermal::InitialMotorDraw::PerMotor;
    env
}

/// Runs the long-horizon walk with `policy` (trained under `trained`), one second at a time;
/// `control` counts each second walked and can cancel between them.
pub fn run(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    scenario: &LongHorizon,
    control: &mut Control<'_>,
) -> Result<LongHorizonReport> {
    if scenario.robots == 0 || !(scenario.duration_s > 0.0) || !(scenario.command_interval_s > 0.0) {
        return Err(invalid("long_horizon", "robots, duration and command interval must be positive"));
    }
    let env = walk_env(trained, scenario);
    env.validate()?;
    let dt = env.policy_dt();
    let mut envs = VecEnv::new(env, control.threads)?;
    control.watch(&mut envs, "long_horizon");
    let layout = envs.layout().clone();
    let (velocity_offset, _) = layout.critic_block("base_lin_vel").expect("critic carries the base velocity");
    let (command_offset, _) = layout.critic_block("commands").expect("critic carries the commands");
    let scales = thermoloco_envs::observations::command_scales(&trained.env.observations);
    let velocity_scale = trained.env.observations.lin_vel_scale;
    let mut worker = RolloutWorker::new(envs, scenario.seed);
    let chunk = (1.0 / dt).round().max(1.0) as usize;
    let chunks = (scenario.duration_s / (chunk as f32 * dt)).ceil() as usize;
    let mut trackers: Vec<Tracker> = worker
        .envs
        .envs()
        .iter()
        .map(|env| Tracker {
            payload_kg: env.payload_kg(),
            force_n: env.external_force_n().iter().map(|part| part * part).sum::<f32>().sqrt(),
            ..Tracker::default()
        })
        .collect();
    let mut outcomes: Vec<Option<RobotWalk>> = vec![None; scenario.robots];
    let mut hottest_every_10s = Vec::new();
    let mut seconds_reported = 0u64;
    for index in 0..chunks {
        control.check_cancelled()?;
        for (tracker, env) in trackers.iter_mut().zip(worker.envs.envs()) {
            if tracker.fell_s.is_none() {
                tracker.last_command = env.commands();
            }
        }
        let rollout = act(policy, &mut worker, chunk)?;
        let start_s = (index * chunk) as f32 * dt;
        let critic = layout.critic_size;
        for step in 0..chunk {
            for (robot, tracker) in trackers.iter_mut().enumerate() {
                if tracker.fell_s.is_some() {
                    continue;
                }
                let row = &rollout.next_critic[(step * scenario.robots + robot) * critic..][..critic];
                let error_x = row[velocity_offset] / velocity_scale - row[command_offset] / scales[0];
                let error_y = row[velocity_offset + 1] / velocity_scale - row[command_offset + 1] / scales[1];
                tracker.error_sum += f64::from(error_x.hypot(error_y));
                tracker.error_steps += 1;
            }
        }
        record_falls(&rollout, &mut trackers, &mut outcomes, start_s, dt);
        let seconds = (index + 1) as f32 * chunk as f32 * dt;
        if (index + 1) % 10 == 0 || index + 1 == chunks {
            hottest_every_10s.push(mean_hottest_of_walking(&worker.envs, &trackers));
        }
        let seconds_done = (seconds.round() as u64).min(scenario.duration_s.ceil() as u64);
        control.advance(seconds_done - seconds_reported);
        seconds_reported = seconds_done;
    }
    for (robot, outcome) in outcomes.iter_mut().enumerate() {
        if outcome.is_none() {
            let thermal = worker.envs.envs()[robot].thermal();
            *outcome = Some(robot_walk(thermal.first_overheat, thermal.peak_c, &trackers[robot]));
        }
    }
    let robots: Vec<RobotWalk> =
        outcomes.into_iter().map(|outcome| outcome.expect("every robot is recorded")).collect();
    Ok(summarise(robots, hottest_every_10s, scenario))
}

/// Ends the trial of each robot whose episode ended in this chunk, with its episode report.
fn record_falls(
    rollout: &Rollout,
    trackers: &mut [Tracker],
    outcomes: &mut [Option<RobotWalk>],
    start_s: f32,
    dt: f32,
) {
    let robots = trackers.len();
    let mut reports = rollout.reports.iter();
    for step in 0..rollout.steps {
        for robot in 0..robots {
            if rollout.dones[step * robots + robot] == 0 {
                continue;
            }
            // Reports come in step order, robots ascending within a step.
            let report = reports.next().expect("a report for every done");
            if trackers[robot].fell_s.is_some() {
                continue;
            }
            trackers[robot].fell_s = Some(start_s + (step + 1) as f32 * dt);
            trackers[robot].fall_reason = Some(report.reason.name().to_string());
            outcomes[robot] =
                Some(robot_walk(report.first_overheat, report.peak_motor_temperature_c, &trackers[robot]));
        }
    }
}

fn robot_walk(
    first_overheat: Option<thermoloco_envs::thermal::OverheatEvent>,
    peak_c: f32,
    tracker: &Tracker,
) -> RobotWalk {
    RobotWalk {
        first_overheat_s: first_overheat.map(|event| event.time_s),
        overheated_motor: first_overheat.map(|event| MOTOR_NAMES[event.motor].to_string()),
        fell_s: tracker.fell_s,
        peak_c,
        mean_lin_vel_error: (tracker.error_sum / tracker.error_steps.max(1) as f64) as f32,
        payload_kg: tracker.payload_kg,
        force_n: tracker.force_n,
        last_command: tracker.last_command,
        fall_reason: tracker.fall_reason.clone(),
    }
}

fn mean_hottest_of_walking(envs: &VecEnv, trackers: &[Tracker]) -> f32 {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (env, tracker) in envs.envs().iter().zip(trackers) {
        if tracker.fell_s.is_none() {
            let hottest = env.thermal().motor_temperatures().into_iter().fold(f32::MIN, f32::max);
            sum += f64::from(hottest);
            count += 1;
        }
    }
    if count == 0 {
        return f32::NAN;
    }
    (sum / count as f64) as f32
}

/// The report's summary figures from the robots' walks.
fn summarise(robots: Vec<RobotWalk>, mean_hottest_c_every_10s: Vec<f32>, scenario: &LongHorizon) -> LongHorizonReport {
    let mut times: Vec<f32> = robots.iter().filter_map(|robot| robot.first_overheat_s).collect();
    times.sort_by(f32::total_cmp);
    let count = robots.len();
    // The median over all robots, never-overheated ones counting as later than any time.
    let median_first_overheat_s = (times.len() * 2 > count).then(|| times[(count - 1) / 2]);
    let minutes = (scenario.duration_s / 60.0).ceil() as usize;
    let overheated_by_minute = (1..=minutes)
        .map(|minute| times.iter().filter(|time| **time <= minute as f32 * 60.0).count() as f32 / count as f32)
        .collect();
    let mean_lin_vel_error = robots.iter().map(|robot| robot.mean_lin_vel_error).sum::<f32>() / count as f32;
    LongHorizonReport {
        overheated: times.len(),
        fell: robots.iter().filter(|robot| robot.fell_s.is_some()).count(),
        median_first_overheat_s,
        overheated_by_minute,
        mean_hottest_c_every_10s,
        mean_lin_vel_error,
        robots,
        scenario: scenario.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(first_overheat_s: Option<f32>) -> RobotWalk {
        RobotWalk {
            first_overheat_s,
            overheated_motor: None,
            fell_s: None,
            peak_c: 0.0,
            mean_lin_vel_error: 0.1,
            payload_kg: 0.0,
            force_n: 0.0,
            last_command: [0.0; 3],
            fall_reason: None,
        }
    }

    #[test]
    fn a_policy_trained_in_heading_mode_walks_on_drawn_yaw_rates() {
        let mut trained = TrainConfig::laptop();
        trained.env.commands.heading_command = true;
        let env = walk_env(&trained, &LongHorizon::default());
        assert!(!env.commands.heading_command);
        assert_eq!(env.commands.ang_vel_yaw, [-2.0, 2.0]);
    }

    #[test]
    fn the_median_counts_robots_that_never_overheat_as_latest() {
        let scenario = LongHorizon { duration_s: 150.0, ..LongHorizon::default() };
        // Overheats at 30, 100, 130 s; two robots never: the median of five is the third, 130 s.
        let robots = vec![walk(Some(130.0)), walk(None), walk(Some(30.0)), walk(Some(100.0)), walk(None)];
        let report = summarise(robots, vec![], &scenario);
        assert_eq!(report.overheated, 3);
        assert_eq!(report.median_first_overheat_s, Some(130.0));
        assert_eq!(report.overheated_by_minute, vec![0.2, 0.4, 0.6]);
        // With three never overheating the median is "after the walk".
        let robots = vec![walk(Some(90.0)), walk(None), walk(None), walk(Some(100.0)), walk(None)];
        assert_eq!(summarise(robots, vec![], &scenario).median_first_overheat_s, None);
    }
}
