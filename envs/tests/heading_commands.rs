//! Heading mode (legged_gym's and HIMLoco's `heading_command`): the yaw-rate command steers the
//! base toward a drawn heading every policy step, 0.5 times the heading error; without it the
//! drawn yaw rate is held until the next resample.

use std::f32::consts::PI;

use rapier3d::math::{Rotation, Vector};
use thermoloco_envs::calibration::yaw_of;
use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

const ENVS: usize = 6;

fn envs(heading_command: bool) -> VecEnv {
    envs_with(ENVS, 5, heading_command, 1.0)
}

/// `num_envs` envs on flat ground without randomisation, one command per 100 s episode.
fn envs_with(num_envs: usize, seed: u64, heading_command: bool, heading_share: f32) -> VecEnv {
    let mut config = EnvConfig {
        num_envs,
        seed,
        terrain: TerrainConfig::flat(),
        randomization: RandomizationConfig::none(),
        ..EnvConfig::default()
    };
    config.commands.heading_command = heading_command;
    config.commands.heading_share = heading_share;
    config.commands.resample_interval_s = 100.0;
    config.sim.episode_length_s = 100.0;
    VecEnv::new(config, 1).unwrap()
}

fn wrap(angle: f32) -> f32 {
    (angle + PI).rem_euclid(2.0 * PI) - PI
}

fn yaws(envs: &VecEnv) -> Vec<f32> {
    envs.envs().iter().map(|env| yaw_of(env.world().base_state().rotation)).collect()
}

/// Turns each robot in place to heading `yaw[i]`, rad, keeping its joints and position.
fn turn_to(envs: &mut VecEnv, yaw: &[f32]) {
    for (env, yaw) in envs.envs_mut().iter_mut().zip(yaw) {
        let world = env.world_mut();
        let base = world.base_state();
        let (mut q, mut dq) = ([0.0; 12], [0.0; 12]);
        world.joint_state(&mut q, &mut dq);
        world.set_state(base.position, Rotation::from_rotation_z(*yaw), &q, Vector::ZERO, Vector::ZERO);
    }
}

#[test]
fn in_heading_mode_the_yaw_command_is_half_the_heading_error_every_step() {
    let mut envs = envs(true);
    let actions = vec![0.0; ENVS * 12];
    // At the reset the robot faces heading 0 and 0.5 * pi < 2 rad/s, so no draw is clipped and
    // the target heading is twice the first yaw command.
    let targets: Vec<f32> = envs.envs().iter().map(|env| 2.0 * env.commands()[2]).collect();
    assert!(targets.iter().all(|target| target.abs() <= PI), "{targets:?}");
    assert!(targets.iter().any(|target| target.abs() > 0.5), "the draws should spread over U[-pi, pi]: {targets:?}");
    for _ in 0..5 {
        envs.step(&actions, None).unwrap();
        for ((env, target), yaw) in envs.envs().iter().zip(&targets).zip(yaws(&envs)) {
            let expected = 0.5 * wrap(target - yaw);
            assert!((env.commands()[2] - expected).abs() < 1e-4, "{} against {expected}", env.commands()[2]);
        }
    }
    // Turned to face the target, the command falls to (nearly) nothing.
    turn_to(&mut envs, &targets);
    envs.step(&actions, None).unwrap();
    for (env, (target, yaw)) in envs.envs().iter().zip(targets.iter().zip(yaws(&envs))) {
        assert!((yaw - target).abs() < 0.05, "the turn should hold for a step: {yaw} against {target}");
        assert!(env.commands()[2].abs() < 0.03, "facing the target: {:?}", env.commands());
    }
    // 0.2 rad past half a turn to the left of the target: the short way is pi - 0.2 rad to the
    // left, +1.47 rad/s, not pi + 0.2 rad to the right.
    let behind: Vec<f32> = targets.iter().map(|target| wrap(target + PI + 0.2)).collect();
    turn_to(&mut envs, &behind);
    envs.step(&actions, None).unwrap();
    for (env, target) in envs.envs().iter().zip(&targets) {
        let command = env.commands()[2];
        let expected = 0.5 * (PI - 0.2);
        assert!(
            (command - expected).abs() < 0.03,
            "the short way round: {command} against {expected} (target {target})"
        );
    }
}

#[test]
fn without_heading_mode_the_drawn_yaw_rate_is_held_while_the_robot_turns() {
    let mut envs = envs(false);
    let actions = vec![0.0; ENVS * 12];
    let drawn: Vec<f32> = envs.envs().iter().map(|env| env.commands()[2]).collect();
    assert!(drawn.iter().all(|rate| rate.abs() <= 2.0), "{drawn:?}");
    turn_to(&mut envs, &[1.0; ENVS]);
    for _ in 0..5 {
        envs.step(&actions, None).unwrap();
    }
    let held: Vec<f32> = envs.envs().iter().map(|env| env.commands()[2]).collect();
    assert_eq!(held, drawn);
}

#[test]
fn a_heading_share_below_one_mixes_steered_and_held_yaw_commands() {
    const MIXED: usize = 40;
    let actions = vec![0.0; MIXED * 12];
    let mut steered_counts = Vec::new();
    for share in [0.0, 0.5] {
        let mut envs = envs_with(MIXED, 11, true, share);
        let drawn: Vec<f32> = envs.envs().iter().map(|env| env.commands()[2]).collect();
        turn_to(&mut envs, &[0.5; MIXED]);
        envs.step(&actions, None).unwrap();
        let mut steered = 0;
        for ((env, first), yaw) in envs.envs().iter().zip(&drawn).zip(yaws(&envs)) {
            let command = env.commands()[2];
            if command == *first {
                continue;
            }
            // A steered env's target is twice its first command (it faced heading 0, unclipped).
            let expected = 0.5 * wrap(2.0 * first - yaw);
            assert!((command - expected).abs() < 1e-4, "{command} against {expected}");
            steered += 1;
        }
        steered_counts.push(steered);
    }
    assert_eq!(steered_counts[0], 0, "a share of 0 holds every drawn rate");
    assert!((8..=32).contains(&steered_counts[1]), "about half of {MIXED} should steer: {steered_counts:?}");
}

#[test]
fn a_heading_share_outside_zero_to_one_is_refused_by_name() {
    let mut config = EnvConfig::default();
    config.commands.heading_share = 1.5;
    let message = config.validate().unwrap_err().to_string();
    assert!(message.contains("commands.heading_share"), "{message}");
}
