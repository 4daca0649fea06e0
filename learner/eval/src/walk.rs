//! Evaluations against a trained policy: the walking check (issue 5's definition).
//!
//! Robots start standing in the default pose on flat ground (spawned at standing height), with no
//! payload, force, push or other randomisation, commanded `speed` m/s forward for 20 s; the check
//! passes when the mean forward-speed error after the first 2 s is below 0.1 m/s, the base stays
//! upright (tilt below 25 degrees) and no robot terminates. The thermal calibration with a trained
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
    /// Robots whose episode terminated (base contact or tilt).
    pub terminations: usize,
    /// The terminations by reason (`base_contact`, `link_contact`, `tilt`, `blow_up`).
    pub termination_reasons: std::collections::BTreeMap<String, usize>,
    /// Time of the earliest termination, s (none when no robot terminated).
    pub first_termination_s: Option<f32>,
    /// Fraction of robot-steps with the base tilted less than 25 degrees.
    pub upright_fraction: f32,
    /// Whether the walking check passes.
    pub passed: bool,
    /// The settings.
    pub check: WalkCheck,
}

/// Standing on the ground in the default pose, no drop: the A1's feet 5 mm above flat ground.
pub fn standing_spawn_height() -> f32 {
    thermoloco_envs::RobotDescription::a1().standing_height() + 0.005
}

/// Runs the walking check with `policy` (trained under `trained`'s env settings).
pub fn walk(policy: &ActingPolicy, trained: &TrainConfig, check: &WalkCheck) -> Result<WalkReport> {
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
    let envs = VecEnv::new(env, std::thread::available_parallelism().map_or(1, |count| count.get()))?;
    let layout = envs.layout().clone();
    let (velocity_offset, _) = layout.critic_block("base_lin_vel").expect("critic carries the base velocity");
    let (gravity_offset, _) = layout.critic_block("projected_gravity").expect("critic carries gravity");
    let velocity_scale = trained.env.observations.lin_vel_scale;
    let steps = (check.duration_s / trained.env.policy_dt()).round() as usize;
    let settle = (2.0 / trained.env.policy_dt()).round() as usize;
    let mut worker = RolloutWorker::new(envs, check.seed);
    let rollout = act(policy, &mut worker, steps)?;
    let critic = layout.critic_size;
    let (mut error_sum, mut speed_sum, mut counted, mut upright) = (0.0f64, 0.0f64, 0usize, 0usize);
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
            }
        }
    }
    let failures: Vec<_> =
        rollout.reports.iter().filter(|report| report.reason != thermoloco_envs::EndReason::TimeOut).collect();
    let terminations = failures.len();
    let mut termination_reasons = std::collections::BTreeMap::new();
    for report in &failures {
        *termination_reasons.entry(thermoloco_actor::wire::reason_name(report.reason).to_string()).or_insert(0) += 1;
    }
    let first_termination_s = failures
        .iter()
        .map(|report| report.length_steps as f32 * trained.env.policy_dt())
        .min_by(|left, right| left.total_cmp(right));
    let mean_speed_error = (error_sum / counted.max(1) as f64) as f32;
    let upright_fraction = upright as f32 / (steps * check.robots).max(1) as f32;
    Ok(WalkReport {
        mean_speed_error,
        mean_speed: (speed_sum / counted.max(1) as f64) as f32,
        terminations,
        termination_reasons,
        first_termination_s,
        upright_fraction,
        passed: mean_speed_error < 0.1 && terminations == 0 && upright_fraction >= 1.0,
        check: check.clone(),
    })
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
}

impl thermoloco_envs::calibration::Driver for PolicyDriver<'_> {
    fn stage(&self) -> Stage {
        self.policy.stage()
    }

    fn trained_env(&self) -> EnvConfig {
        self.trained.env.clone()
    }

    fn actions(&mut self, envs: &VecEnv, _step: usize) -> DriverActions {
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
    use thermoloco_envs::calibration::{self, CalibrationScenario};
    let mut driver = PolicyDriver { policy, trained };
    Ok(calibration::run_with(&CalibrationScenario::default(), &mut driver)?)
}
