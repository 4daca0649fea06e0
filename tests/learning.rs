//! PPO learns (issue: learner): on the A1 standing task (flat ground, zero commands, no
//! randomisation) robots that start from a random policy (std 1) fall within a second; within 30
//! iterations of 256 envs x 24 steps the mean length of the episodes that end must at least double.
//! (The per-step reward is no test signal this early: it is dominated by the action-noise
//! penalties of the still-wide policy.)

use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_train::{Runner, TrainConfig};

#[test]
fn ppo_improves_the_standing_task() {
    let mut config = TrainConfig::laptop();
    config.run_dir = std::env::temp_dir().join(format!("thermoloco-learning-{}", std::process::id()));
    config.threads = 2;
    config.checkpoint_every = 1000;
    config.env.num_envs = 256;
    config.ppo.steps_per_env = 24;
    config.env.terrain = TerrainConfig::flat();
    config.env.randomization = RandomizationConfig::none();
    config.env.commands.lin_vel_x = [0.0, 0.0];
    config.env.commands.lin_vel_y = [0.0, 0.0];
    config.env.commands.ang_vel_yaw = [0.0, 0.0];
    config.curriculum.terrain = false;
    config.curriculum.commands = false;
    let mut runner = Runner::new(config, None).unwrap();
    let mut rewards = Vec::new();
    let mut lengths = Vec::new();
    runner
        .learn(ITERATIONS, |log| {
            rewards.push(log.mean_reward);
            lengths.push(log.mean_episode_length.unwrap_or(f32::NAN));
        })
        .unwrap();
    println!("episode lengths {lengths:?}");
    let finite: Vec<f32> = lengths.iter().copied().filter(|value| value.is_finite()).collect();
    let first = finite[..5].iter().sum::<f32>() / 5.0;
    let last = finite[finite.len() - 5..].iter().sum::<f32>() / 5.0;
    println!("mean reward per step {rewards:?}");
    println!("episode length: first five iterations {first:.1} steps, last five {last:.1} steps");
    assert!(last >= GROWTH * first, "episodes grew from {first} to {last} steps only");
    let _ = std::fs::remove_dir_all(&runner.config.run_dir);
}

const ITERATIONS: usize = 30;
const GROWTH: f32 = 2.0;
