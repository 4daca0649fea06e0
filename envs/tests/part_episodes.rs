//! With random initial episode steps, each env's first episode runs a part of its length, and its
//! report says so (`steps_run` below `length_steps`) so the curricula can leave it out; every later
//! episode runs whole.

use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

#[test]
fn only_the_first_episode_after_a_random_start_is_a_part_episode() {
    let mut config = EnvConfig { num_envs: 8, seed: 2, terrain: TerrainConfig::flat(), ..EnvConfig::default() };
    config.randomization.random_initial_episode_step = true;
    // 10 policy steps per episode, so every env times out a few times.
    config.sim.episode_length_s = 0.2;
    let max_steps = config.max_episode_steps();
    assert_eq!(max_steps, 10);
    let mut envs = VecEnv::new(config, 1).unwrap();
    let actions = vec![0.0; 8 * 12];
    let mut seen = [0u32; 8];
    let mut part_episodes = 0;
    for _ in 0..35 {
        envs.step(&actions, None).unwrap();
        for report in envs.drain_reports() {
            assert!(report.steps_run >= 1 && report.steps_run <= report.length_steps, "{report:?}");
            if seen[report.env_id] == 0 {
                part_episodes += usize::from(report.started_mid_episode());
            } else {
                assert!(!report.started_mid_episode(), "env {}: a later episode ran a part: {report:?}", report.env_id);
                assert_eq!(report.steps_run, report.length_steps);
            }
            seen[report.env_id] += 1;
        }
    }
    assert!(seen.iter().all(|count| *count >= 3), "every env should end 3 episodes in 35 steps: {seen:?}");
    assert!(part_episodes >= 4, "the random start should cut most first episodes short: {part_episodes} of 8");
}
