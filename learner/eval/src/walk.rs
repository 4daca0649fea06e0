//! Evaluations against a trained policy: the walking check (issue 5's definition).
//!
//! Robots start standing in the default pose on flat ground (spawned at standing height), with no
//! payload, force, push or other randomisation, commanded `speed` m/s forward (no lateral or yaw
//! command) for 20 s; the check passes when the mean forward-speed error after the first 2 s is
//! below 0.1 m/s, the robots' mean yaw rate after 2 s stays below 0.05 rad/s in magnitude (a
//! policy walking a slow circle fails), the base stays upright (tilt below 25 degrees) and no
//! robot terminates. The thermal calibration with a trained
//! policy (`thermoloco calibrate --policy`). Both drive any stage's checkpoint: a nominal or MTP
//! policy, or a residual policy on its frozen nominal (acting with their means).

use std::path::Path;

use serde::Serialize;
use thermoloco_actor::{ActingPolicy, Rollout, RolloutWorker};
use thermoloco_core::checkpoint;
use thermoloco_core::{trained_of, TrainConfig};
use thermoloco_envs::calibration::DriverActions;
use thermoloco_envs::config::{RandomizationConfig, SimConfig};
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::{EnvConfig, Stage, VecEnv};

use crate::error::{invalid, Result};
use crate::scenario::Control;

/// Settings of the walking check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WalkCheck {
    /// Robots (each its own seed stream).
    pub robots: usize,
    /// Forward command, m/s.
    pub speed: f32,
    /// Seed.
    pub seed: u64,
    /// Terrain.
    pub terrain: TerrainKind,
    /// Walk duration, s.
    pub duration_s: f32,
    /// Base height at the start, m (default: standing on the ground, [`standing_spawn_height`]).
    pub spawn_height_m: Option<f32>,
    /// Every motor's temperature at the start, C (30: cold; ambient is 25 C).
    pub motor_c: f32,
}

impl Default for WalkCheck {
    fn default() -> Self {
        Self {
            robots: 64,
            speed: 0.5,
            seed: 0,
            terrain: TerrainKind::Flat,
            duration_s: 20.0,
            spawn_height_m: None,
            motor_c: 30.0,
        }
    }
}

/// What `thermoloco eval walk` writes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WalkReport {
    /// Mean |v_x - command| over robots and steps after the first 2 s, m/s.
    pub mean_speed_error: f32,
    /// Mean forward speed after the first 2 s, m/s.
    pub mean_speed: f32,
    /// Mean of the policy's own forward-speed estimate (the HIM encoder's v_hat) over the same robots
    /// and steps, m/s; none without an estimator. Far from `mean_speed`, the policy acts on a wrong
    /// estimate of its speed rather than failing to reach the one it estimates.
    pub mean_estimated_speed: Option<f32>,
    /// Robots whose episode terminated (base contact or tilt).
    pub terminations: usize,
    /// The terminations by reason (`base_contact`, `link_contact`, `tilt`, `blow_up`).
    pub termination_reasons: std::collections::BTreeMap<String, usize>,
    /// Time of the earliest termination, s (none when no robot terminated).
    pub first_termination_s: Option<f32>,
    /// Fraction of robot-steps with the base tilted less than 25 degrees.
    pub upright_fraction: f32,
    /// Mean over robots of |the robot's mean lateral speed after the first 2 s|, m/s.
    pub mean_abs_lateral_speed: f32,
    /// Mean over robots of |the robot's mean yaw rate after the first 2 s|, rad/s (pass: below
    /// [`MAX_MEAN_YAW_RATE`]).
    pub mean_abs_yaw_rate: f32,
    /// Mean over the robots that never terminated of |heading change over the walk|, degrees.
    pub mean_heading_drift_deg: f32,
    /// Whether the walking check passes.
    pub passed: bool,
    /// The settings.
    pub check: WalkCheck,
}

/// Largest mean |yaw rate| of a robot commanded straight ahead that passes the check, rad/s.
pub const MAX_MEAN_YAW_RATE: f32 = 0.05;

/// Per-robot sums of the lateral speed and yaw rate after the settling time.
struct Drift {
    lateral: Vec<f64>,
    yaw_rate: Vec<f64>,
}

impl Drift {
    /// Mean over robots of |mean of each robot's sums over `steps`|: lateral m/s, yaw rate rad/s.
    fn means(&self, steps: usize) -> (f32, f32) {
        let mean_abs = |sums: &[f64]| {
            (sums.iter().map(|sum| (sum / steps.max(1) as f64).abs()).sum::<f64>() / sums.len().max(1) as f64) as f32
        };
        (mean_abs(&self.lateral), mean_abs(&self.yaw_rate))
    }
}

/// Standing on the ground in the default pose, no drop: the A1's feet 5 mm above flat ground.
pub fn standing_spawn_height() -> f32 {
    thermoloco_envs::RobotDescription::a1().standing_height() + 0.005
}

/// Runs the walking check with `policy` (trained under `trained`'s env settings).
pub fn walk(policy: &ActingPolicy, trained: &TrainConfig, check: &WalkCheck) -> Result<WalkReport> {
    let never = || false;
    let mut ignore = |_| {};
    walk_watched(policy, trained, check, &Control::new(1, &never, &mut ignore))
}

/// [`walk`], with its robots recorded into `control`'s replay when one was asked.
pub fn walk_watched(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    check: &WalkCheck,
    control: &Control<'_>,
) -> Result<WalkReport> {
    let mut env = EnvConfig {
        num_envs: check.robots,
        seed: check.seed,
        stage: trained.env.stage,
        terrain: TerrainConfig { kind: check.terrain, ..trained.env.terrain.clone() },
        randomization: RandomizationConfig::none(),
        sim: SimConfig { episode_length_s: check.duration_s + 1.0, ..trained.env.sim.clone() },
        control: trained.env.control.clone(),
        observations: trained.env.observations.clone(),
        rewards: trained.env.rewards.clone(),
        spawn_height_m: Some(check.spawn_height_m.unwrap_or_else(standing_spawn_height)),
        ..EnvConfig::default()
    };
    env.commands.lin_vel_x = [check.speed, check.speed];
    env.commands.lin_vel_y = [0.0, 0.0];
    env.commands.ang_vel_yaw = [0.0, 0.0];
    env.commands.zero_below = 0.0;
    env.thermal.initial_motor_c = [check.motor_c, check.motor_c];
    env.thermal.ambient_c = [25.0, 25.0];
    let mut envs = VecEnv::new(env, std::thread::available_parallelism().map_or(1, |count| count.get()))?;
    control.watch(&mut envs, &format!("walk_{:.1}mps", check.speed));
    let layout = envs.layout().clone();
    let (velocity_offset, _) = layout.critic_block("base_lin_vel").expect("critic carries the base velocity");
    let (gravity_offset, _) = layout.critic_block("projected_gravity").expect("critic carries gravity");
    let (ang_vel_offset, _) = layout.critic_block("ang_vel").expect("critic carries the angular velocity");
    let velocity_scale = trained.env.observations.lin_vel_scale;
    let ang_vel_scale = trained.env.observations.ang_vel_scale;
    let steps = (check.duration_s / trained.env.policy_dt()).round() as usize;
    let settle = (2.0 / trained.env.policy_dt()).round() as usize;
    let mut worker = RolloutWorker::new(envs, check.seed);
    let headings = |worker: &RolloutWorker| -> Vec<f32> {
        let yaw =
            |env: &thermoloco_envs::env::Env| thermoloco_envs::calibration::yaw_of(env.world().base_state().rotation);
        worker.envs.envs().iter().map(yaw).collect()
    };
    let start_headings = headings(&worker);
    let rollout = act(policy, &mut worker, steps)?;
    let end_headings = headings(&worker);
    let critic = layout.critic_size;
    let (mut error_sum, mut speed_sum, mut counted, mut upright) = (0.0f64, 0.0f64, 0usize, 0usize);
    let mut drift = Drift { lateral: vec![0.0; check.robots], yaw_rate: vec![0.0; check.robots] };
    let cos_limit = 25f32.to_radians().cos();
    for step in 0..steps {
        for robot in 0..check.robots {
            let row = &rollout.next_critic[(step * check.robots + robot) * critic..][..critic];
            if -row[gravity_offset + 2] > cos_limit {
                upright += 1;
            }
            if step >= settle {
                let forward = row[velocity_offset] / velocity_scale;
                error_sum += f64::from((forward - check.speed).abs());
                speed_sum += f64::from(forward);
                counted += 1;
                drift.lateral[robot] += f64::from(row[velocity_offset + 1] / velocity_scale);
                drift.yaw_rate[robot] += f64::from(row[ang_vel_offset + 2] / ang_vel_scale);
            }
        }
    }
    let mean_estimated_speed = mean_estimated_speed(policy, &rollout, settle, velocity_scale);
    let failures: Vec<_> =
        rollout.reports.iter().filter(|report| report.reason != thermoloco_envs::EndReason::TimeOut).collect();
    let terminations = failures.len();
    let mut termination_reasons = std::collections::BTreeMap::new();
    for report in &failures {
        *termination_reasons.entry(report.reason.name().to_string()).or_insert(0) += 1;
    }
    let first_termination_s = failures
        .iter()
        .map(|report| report.length_steps as f32 * trained.env.policy_dt())
        .min_by(|left, right| left.total_cmp(right));
    let mean_speed_error = (error_sum / counted.max(1) as f64) as f32;
    let upright_fraction = upright as f32 / (steps * check.robots).max(1) as f32;
    let (mean_abs_lateral_speed, mean_abs_yaw_rate) = drift.means(steps.saturating_sub(settle));
    let walked_through: Vec<usize> =
        (0..check.robots).filter(|robot| failures.iter().all(|report| report.env_id != *robot)).collect();
    let turns = walked_through.iter().map(|robot| {
        let turn = end_headings[*robot] - start_headings[*robot];
        (turn + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
    });
    let mean_heading_drift_deg =
        turns.map(|turn| turn.abs().to_degrees()).sum::<f32>() / walked_through.len().max(1) as f32;
    Ok(WalkReport {
        mean_speed_error,
        mean_speed: (speed_sum / counted.max(1) as f64) as f32,
        mean_estimated_speed,
        terminations,
        termination_reasons,
        first_termination_s,
        upright_fraction,
        mean_abs_lateral_speed,
        mean_abs_yaw_rate,
        mean_heading_drift_deg,
        passed: mean_speed_error < 0.1
            && mean_abs_yaw_rate < MAX_MEAN_YAW_RATE
            && terminations == 0
            && upright_fraction >= 1.0,
        check: check.clone(),
    })
}

/// Mean forward component of the encoder's velocity estimates over the rollout's steps from
/// `settle` on, m/s (the estimates are in the critic's units, scaled by `velocity_scale`).
fn mean_estimated_speed(policy: &ActingPolicy, rollout: &Rollout, settle: usize, velocity_scale: f32) -> Option<f32> {
    let history = rollout.histories.len() / (rollout.steps * rollout.envs).max(1);
    let counted = rollout.steps.saturating_sub(settle) * rollout.envs;
    if counted == 0 {
        return None;
    }
    let settled = &rollout.histories[settle * rollout.envs * history..];
    let estimates = policy.velocity_estimates(settled, counted)?;
    debug_assert_eq!(estimates.len(), counted * 3);
    let forward_sum: f64 = estimates.chunks_exact(3).map(|estimate| f64::from(estimate[0])).sum();
    Some((forward_sum / counted as f64) as f32 / velocity_scale)
}

/// One checkpoint of a run and its walking check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRow {
    /// Checkpoint folder.
    pub checkpoint: String,
    /// Iterations completed at the checkpoint.
    pub iteration: usize,
    /// Samples collected at the checkpoint.
    pub samples: u64,
    /// Training wall time at the checkpoint, s.
    pub wall_time_s: f64,
    /// The walking check's result.
    pub report: WalkReport,
}

/// Runs the walking check on every `stride`-th checkpoint of a run, oldest first, up to the first
/// that passes (or on all of them with `all`): when the run first walked, in wall time and samples.
pub fn sweep(
    run_dir: &Path,
    check: &WalkCheck,
    all: bool,
    stride: usize,
    mut progress: impl FnMut(&SweepRow),
) -> Result<Vec<SweepRow>> {
    let mut rows = Vec::new();
    for path in checkpoint::list(&checkpoint::folder(run_dir)).into_iter().step_by(stride.max(1)) {
        let loaded = checkpoint::load(&path).and_then(|found| Ok((trained_of(&found)?, found.meta)));
        let ((policy, trained), meta) = match loaded {
            Ok(loaded) => loaded,
            Err(error) => {
                tracing::warn!(path = %path.display(), %error, "skipping unusable checkpoint");
                continue;
            }
        };
        let report = walk(&policy, &trained, check)?;
        let passed = report.passed;
        let row = SweepRow {
            checkpoint: path.display().to_string(),
            iteration: meta.iteration,
            samples: meta.samples,
            wall_time_s: meta.wall_time_s,
            report,
        };
        progress(&row);
        rows.push(row);
        if passed && !all {
            break;
        }
    }
    if rows.is_empty() {
        return Err(invalid("run_dir", format!("no usable checkpoint under {}", run_dir.display())));
    }
    Ok(rows)
}

/// Steps `worker`'s envs for `steps` policy steps with `policy`, acting with its means (a residual
/// on its frozen nominal): the one place the evaluations act a trained policy.
pub fn act(policy: &ActingPolicy, worker: &mut RolloutWorker, steps: usize) -> Result<Rollout> {
    Ok(worker.collect(policy, steps, true, &mut |_, _| {})?)
}

/// Drives calibration scenarios with a trained policy (acting with its mean).
pub struct PolicyDriver<'a> {
    /// The policy.
    pub policy: &'a ActingPolicy,
    /// The config it was trained under (its env settings drive the scenarios' envs).
    pub trained: &'a TrainConfig,
    /// Called with each step's number before it is acted (a progress bar).
    pub progress: &'a dyn Fn(usize),
}

impl thermoloco_envs::calibration::Driver for PolicyDriver<'_> {
    fn stage(&self) -> Stage {
        self.policy.stage()
    }

    fn trained_env(&self) -> EnvConfig {
        self.trained.env.clone()
    }

    fn actions(&mut self, envs: &VecEnv, step: usize) -> DriverActions {
        (self.progress)(step);
        let buffers = envs.buffers();
        let acted = self.policy.act(&buffers.histories, &buffers.residual, envs.num_envs());
        match acted.nominal {
            Some(nominal) => DriverActions { nominal, residual: Some(acted.mean) },
            None => acted.mean.into(),
        }
    }
}

/// The thermal calibration with a trained policy (in the envs of `trained`, its config): the flat
/// 3 kg walk from 30 C and the cooling analysis. The Table II heating check on the courses is the
/// terrain-trials scenario (`terrain_trials`).
pub fn calibrate(
    policy: &ActingPolicy,
    trained: &TrainConfig,
) -> Result<thermoloco_envs::calibration::CalibrationReport> {
    calibrate_with_progress(policy, trained, &|_| {})
}

/// [`calibrate`], calling `progress` with the walk's simulated seconds before each policy step (the
/// walk lasts at most `CalibrationScenario::default().max_duration_s`).
pub fn calibrate_with_progress(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    progress: &dyn Fn(f32),
) -> Result<thermoloco_envs::calibration::CalibrationReport> {
    use thermoloco_envs::calibration::{self, CalibrationScenario};
    let dt = trained.env.policy_dt();
    let seconds = |step: usize| progress(step as f32 * dt);
    let mut driver = PolicyDriver { policy, trained, progress: &seconds };
    Ok(calibration::run_with(&CalibrationScenario::default(), &mut driver)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_is_the_mean_of_each_robots_own_mean_so_opposite_circles_do_not_cancel() {
        // Two robots over 4 steps: one turns left at 0.1 rad/s, one right at 0.3 rad/s; lateral
        // speeds 0.02 and -0.04 m/s.
        let drift = Drift { lateral: vec![0.08, -0.16], yaw_rate: vec![0.4, -1.2] };
        let (lateral, yaw_rate) = drift.means(4);
        assert!((lateral - 0.03).abs() < 1e-6, "{lateral}");
        assert!((yaw_rate - 0.2).abs() < 1e-6, "{yaw_rate}");
        assert!(yaw_rate > MAX_MEAN_YAW_RATE);
    }

    /// A 2-input policy whose encoder passes its first history value through as the forward
    /// estimate (identity weights on positive values, ELU's identity range).
    fn pass_through_policy() -> ActingPolicy {
        use thermoloco_actor::{NamedTensors, NominalPolicy, PolicyShape, Tensor};
        let shape = PolicyShape {
            frame_size: 1,
            history_size: 2,
            encoder_hidden: vec![1],
            actor_hidden: vec![1],
            estimator: true,
        };
        let mut tensors = NamedTensors::new();
        let mut put = |name: &str, rows: usize, columns: usize, first: f32| {
            let mut values = vec![0.0; rows * columns.max(1)];
            values[0] = first;
            let shape = if columns == 0 { vec![rows] } else { vec![rows, columns] };
            tensors.insert(name.to_string(), Tensor { shape, values });
        };
        let encoder = shape.encoder_sizes();
        for (index, pair) in encoder.windows(2).enumerate() {
            put(&format!("encoder.{index}.weight"), pair[1], pair[0], 1.0);
            put(&format!("encoder.{index}.bias"), pair[1], 0, 0.0);
        }
        let actor = shape.actor_sizes();
        for (index, pair) in actor.windows(2).enumerate() {
            put(&format!("actor.{index}.weight"), pair[1], pair[0], 0.0);
            put(&format!("actor.{index}.bias"), pair[1], 0, 0.0);
        }
        put("std", thermoloco_envs::layout::NUM_JOINTS, 0, 1.0);
        let policy = NominalPolicy::from_tensors(shape, &tensors).unwrap();
        ActingPolicy::Nominal { policy, stage: Stage::Nominal }
    }

    #[test]
    fn the_estimated_speed_is_the_mean_forward_estimate_after_the_settling_steps_in_m_per_s() {
        // 3 steps x 2 robots; histories [T, N, 2] whose first value the encoder estimates as v_x
        // (scaled): steps 1 and 2 hold 0.4, 0.8, 1.2, 1.6 -> mean 1.0 scaled, 0.5 m/s at scale 2.
        let histories = vec![9.0, 0.0, 9.0, 0.0, 0.4, 0.0, 0.8, 0.0, 1.2, 0.0, 1.6, 0.0];
        let rollout = Rollout { steps: 3, envs: 2, histories, ..Default::default() };
        let policy = pass_through_policy();
        let estimate = mean_estimated_speed(&policy, &rollout, 1, 2.0).unwrap();
        assert!((estimate - 0.5).abs() < 1e-6, "{estimate}");
        assert_eq!(mean_estimated_speed(&policy, &rollout, 3, 2.0), None, "no step after settling");
    }
}
