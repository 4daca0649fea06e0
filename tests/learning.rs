//! PPO learns (issue: learner): on the A1 standing task (flat ground, zero commands, no
//! randomisation) the mean reward per step of the last iterations must beat the first ones by a
//! stated margin within a fixed number of iterations.

use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_learner::{Runner, TrainConfig};

#[test]
fn ppo_improves_the_standing_task() {
    let mut config = TrainConfig::laptop();
    config.run_dir = std::env::temp_dir().join(format!("thermoloco-learning-{}", std::process::id()));
    config.threads = 2;
    config.checkpoint_every = 1000;
    config.env.num_envs = 64;
    config.env.terrain = TerrainConfig::flat();
    config.env.randomization = RandomizationConfig::none();
    config.env.commands.lin_vel_x = [0.0, 0.0];
    config.env.commands.lin_vel_y = [0.0, 0.0];
    config.env.commands.ang_vel_yaw = [0.0, 0.0];
    config.curriculum.terrain = false;
    config.curriculum.commands = false;
    let mut runner = Runner::new(config, None).unwrap();
    let mut rewards = Vec::new();
    runner.learn(ITERATIONS, |log| rewards.push(log.mean_reward)).unwrap();
    let first = (rewards[0] + rewards[1]) / 2.0;
    let last = (rewards[ITERATIONS - 2] + rewards[ITERATIONS - 1]) / 2.0;
    println!("mean reward per step: first {first:.4}, last {last:.4}, all {rewards:?}");
    // Stated margin: the per-step reward rises by at least 0.01 (the standing task's best is about
    // +0.03 per step: both tracking terms at 1 x dt, penalties near zero).
    assert!(last > first + MARGIN, "reward went from {first} to {last}");
    let _ = std::fs::remove_dir_all(&runner.config.run_dir);
}

const ITERATIONS: usize = 40;
const MARGIN: f32 = 0.01;
