//! The paper's step-command experiment (Fig. 6): robots standing on flat ground with every motor at
//! 30 or 58 C get simultaneous steps in forward speed, lateral speed and yaw rate; how fast and how
//! well does each policy follow? Per axis: the rise time (10 % to 90 % of the step, of the robots'
//! mean response), the overshoot (past the command, in % of the step) and the steady-state error
//! (mean |response - command| over the last second of the hold). No randomisation, no payload.

use serde::Serialize;
use thermoloco_actor::ActingPolicy;
use thermoloco_core::TrainConfig;
use thermoloco_envs::calibration::yaw_of;
use thermoloco_envs::config::{RandomizationConfig, SimConfig};
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::EnvConfig;

use crate::error::Result;
use crate::scenario::{envs_from, hold_commands, step_policy, Control};
use crate::walk::standing_spawn_height;

/// Settings of the step commands.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepCommands {
    /// Robots per start temperature.
    pub robots: usize,
    /// Every motor's start temperature, one run each, C (30, 58).
    pub start_temperatures_c: Vec<f32>,
    /// The step: forward m/s, lateral m/s, yaw rad/s (1.0, 0.5, 1.0).
    pub step: [f32; 3],
    /// Standing still before the step, s (1).
    pub before_s: f32,
    /// Holding the step, s (4).
    pub hold_s: f32,
    /// Ambient temperature, C (25).
    pub ambient_c: f32,
    /// Seed.
    pub seed: u64,
}

impl Default for StepCommands {
    fn default() -> Self {
        Self {
            robots: 16,
            start_temperatures_c: vec![30.0, 58.0],
            step: [1.0, 0.5, 1.0],
            before_s: 1.0,
            hold_s: 4.0,
            ambient_c: 25.0,
            seed: 0,
        }
    }
}

/// The names of the three axes, in `step`'s order.
pub const AXES: [&str; 3] = ["vx", "vy", "yaw"];

/// One axis's step response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisResponse {
    /// Time from 10 % to 90 % of the step, s (`None`: never reached 90 %).
    pub rise_time_s: Option<f32>,
    /// Largest excess past the command, % of the step (0 when it never passes it).
    pub overshoot_percent: f32,
    /// Mean |response - command| over the last second of the hold, in the axis's unit.
    pub steady_state_error: f32,
}

/// One start temperature's run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepRun {
    /// Every motor's start temperature, C.
    pub start_c: f32,
    /// Per axis (`AXES`).
    pub axes: Vec<AxisResponse>,
    /// Time of each sample, s, shape [T].
    pub time_s: Vec<f32>,
    /// The command per axis, shape [3][T].
    pub command: Vec<Vec<f32>>,
    /// The robots' mean response per axis (heading-frame velocity, yaw rate), shape [3][T].
    pub response: Vec<Vec<f32>>,
    /// Robots that fell.
    pub fell: usize,
}

/// The step commands of one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepCommandsReport {
    /// One run per start temperature.
    pub runs: Vec<StepRun>,
    /// The settings.
    pub settings: StepCommands,
}

/// The step response of a sampled signal whose command steps from 0 to `target` at `step_s`.
pub fn axis_response(time_s: &[f32], response: &[f32], target: f32, step_s: f32, settle_window_s: f32) -> AxisResponse {
    debug_assert_eq!(time_s.len(), response.len());
    let after: Vec<(f32, f32)> =
        time_s.iter().zip(response).filter(|(time, _)| **time >= step_s).map(|(time, value)| (*time, *value)).collect();
    let sign = if target < 0.0 { -1.0 } else { 1.0 };
    let magnitude = target.abs().max(f32::EPSILON);
    let fraction = |value: f32| value * sign / magnitude;
    let first_past = |level: f32| after.iter().find(|(_, value)| fraction(*value) >= level).map(|(time, _)| *time);
    let rise_time_s = match (first_past(0.1), first_past(0.9)) {
        (Some(low), Some(high)) => Some(high - low),
        _ => None,
    };
    let peak = after.iter().map(|(_, value)| fraction(*value)).fold(f32::NEG_INFINITY, f32::max);
    let end = time_s.last().copied().unwrap_or(0.0);
    let settled: Vec<f32> = after
        .iter()
        .filter(|(time, _)| *time > end - settle_window_s)
        .map(|(_, value)| (value - target).abs())
        .collect();
    AxisResponse {
        rise_time_s,
        overshoot_percent: ((peak - 1.0) * 100.0).max(0.0),
        steady_state_error: settled.iter().sum::<f32>() / settled.len().max(1) as f32,
    }
}

/// The envs' settings (the start temperature is set by `envs_from`).
fn step_env(trained: &TrainConfig, settings: &StepCommands) -> EnvConfig {
    let mut env = EnvConfig {
        num_envs: settings.robots,
        seed: settings.seed,
        terrain: TerrainConfig { kind: TerrainKind::Flat, ..trained.env.terrain.clone() },
        randomization: RandomizationConfig::none(),
        sim: SimConfig { episode_length_s: settings.before_s + settings.hold_s + 5.0, ..trained.env.sim.clone() },
        spawn_height_m: Some(standing_spawn_height()),
        ..trained.env.clone()
    };
    hold_commands(&mut env, [0.0; 3]);
    env
}

/// Runs the step commands with `policy` (trained under `trained`).
pub fn run(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    settings: &StepCommands,
    control: &mut Control<'_>,
) -> Result<StepCommandsReport> {
    let mut runs = Vec::new();
    for &start_c in &settings.start_temperatures_c {
        runs.push(run_one(policy, trained, settings, start_c, control)?);
    }
    Ok(StepCommandsReport { runs, settings: settings.clone() })
}

fn run_one(
    policy: &ActingPolicy,
    trained: &TrainConfig,
    settings: &StepCommands,
    start_c: f32,
    control: &mut Control<'_>,
) -> Result<StepRun> {
    let env = step_env(trained, settings);
    let dt = env.policy_dt();
    let mut envs = envs_from(env, start_c, settings.ambient_c, control.threads)?;
    control.watch(&mut envs, &format!("step_commands_{start_c:.0}C"));
    let steps = ((settings.before_s + settings.hold_s) / dt).round() as usize;
    let mut time_s = Vec::with_capacity(steps);
    let mut command: Vec<Vec<f32>> = (0..3).map(|_| Vec::with_capacity(steps)).collect();
    let mut response: Vec<Vec<f32>> = (0..3).map(|_| Vec::with_capacity(steps)).collect();
    let mut fallen = vec![false; settings.robots];
    for step in 0..steps {
        control.check_cancelled()?;
        let now = (step + 1) as f32 * dt;
        let commanded = if now > settings.before_s { settings.step } else { [0.0; 3] };
        for env in envs.envs_mut() {
            env.set_commands(commanded);
        }
        step_policy(policy, &mut envs)?;
        for report in envs.drain_reports() {
            fallen[report.env_id] = true;
        }
        let mut sums = [0.0f32; 3];
        let mut standing = 0;
        for (env, _) in envs.envs().iter().zip(&fallen).filter(|(_, fell)| !**fell) {
            let base = env.world().base_state();
            let yaw = yaw_of(base.rotation);
            let velocity = base.linear_velocity;
            sums[0] += velocity.x * yaw.cos() + velocity.y * yaw.sin();
            sums[1] += -velocity.x * yaw.sin() + velocity.y * yaw.cos();
            sums[2] += base.angular_velocity.z;
            standing += 1;
        }
        time_s.push(now);
        for axis in 0..3 {
            command[axis].push(commanded[axis]);
            response[axis].push(sums[axis] / standing.max(1) as f32);
        }
    }
    control.advance(settings.robots as u64);
    let axes = (0..3)
        .map(|axis| axis_response(&time_s, &response[axis], settings.step[axis], settings.before_s, 1.0))
        .collect();
    Ok(StepRun { start_c, axes, time_s, command, response, fell: fallen.iter().filter(|fell| **fell).count() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_first_order_lag_rises_in_ln9_time_constants_without_overshoot() {
        // y = 1 - exp(-(t - 1) / tau) after a unit step at 1 s: 10 % to 90 % takes tau ln 9.
        let tau = 0.3f32;
        let time: Vec<f32> = (1..=300).map(|step| step as f32 * 0.02).collect();
        let response: Vec<f32> =
            time.iter().map(|time| if *time < 1.0 { 0.0 } else { 1.0 - (-(time - 1.0) / tau).exp() }).collect();
        let axis = axis_response(&time, &response, 1.0, 1.0, 1.0);
        assert!((axis.rise_time_s.unwrap() - tau * 9f32.ln()).abs() < 0.03, "{:?}", axis.rise_time_s);
        assert_eq!(axis.overshoot_percent, 0.0);
        assert!(axis.steady_state_error < 1e-3, "{}", axis.steady_state_error);
    }

    #[test]
    fn overshoot_and_steady_error_of_a_negative_step() {
        // A step to -2 that swings to -2.5 and settles at -1.9.
        let time: Vec<f32> = (1..=250).map(|step| step as f32 * 0.02).collect();
        let response: Vec<f32> = time
            .iter()
            .map(|time| match *time {
                t if t < 1.0 => 0.0,
                t if t < 1.5 => -2.5 * (t - 1.0) / 0.5,
                t if t < 1.6 => -2.5,
                _ => -1.9,
            })
            .collect();
        let axis = axis_response(&time, &response, -2.0, 1.0, 1.0);
        assert!((axis.overshoot_percent - 25.0).abs() < 0.5, "{}", axis.overshoot_percent);
        assert!((axis.steady_state_error - 0.1).abs() < 1e-4, "{}", axis.steady_state_error);
        // 10 % (0.2) at 1.04 s, 90 % (1.8) at 1.36 s.
        assert!((axis.rise_time_s.unwrap() - 0.32).abs() < 0.03, "{:?}", axis.rise_time_s);
    }

    #[test]
    fn a_response_that_never_reaches_ninety_percent_has_no_rise_time() {
        let time: Vec<f32> = (1..=100).map(|step| step as f32 * 0.05).collect();
        let response = vec![0.5; time.len()];
        let axis = axis_response(&time, &response, 1.0, 1.0, 1.0);
        assert_eq!(axis.rise_time_s, None);
        assert!((axis.steady_state_error - 0.5).abs() < 1e-6);
    }
}
