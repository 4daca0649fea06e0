//! legged_gym's flat layout in a real env: the frame starts with the base velocity (x 2, base frame),
//! and without the privileged tail the critic is the noise-free frame.

use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

#[test]
fn observed_velocity_heads_the_frame_and_the_critic_is_the_frame() {
    let mut config = EnvConfig { num_envs: 4, seed: 3, terrain: TerrainConfig::flat(), ..EnvConfig::default() };
    config.randomization = RandomizationConfig { base_velocity: 0.5, ..RandomizationConfig::none() };
    config.observations.noise = false;
    config.observations.base_lin_vel = true;
    config.observations.privileged_critic = false;
    config.observations.estimator = false;
    let mut envs = VecEnv::new(config, 1).unwrap();
    let layout = envs.layout().clone();
    assert_eq!((layout.frame_size, layout.actor_size, layout.critic_size), (48, 48, 48));
    for _ in 0..3 {
        envs.step(&[0.0; 4 * 12], None).unwrap();
    }
    let buffers = envs.buffers();
    for (index, env) in envs.envs().iter().enumerate() {
        let base = env.world().base_state();
        let velocity = base.rotation.inverse() * base.linear_velocity;
        let frame = &buffers.frames[index * 48..(index + 1) * 48];
        for (axis, expected) in [velocity.x, velocity.y, velocity.z].into_iter().enumerate() {
            assert!(
                (frame[axis] - 2.0 * expected).abs() < 1e-5,
                "env {index} axis {axis}: {} vs {}",
                frame[axis],
                expected
            );
        }
        assert_eq!(frame, &buffers.critic[index * 48..(index + 1) * 48]);
    }
}
