//! Robots sharing one rapier world (`sim.robots_per_world`): they touch the ground only, stand as
//! a robot alone in its world does, and give the same results on any number of threads.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use thermoloco_envs::config::{RandomizationConfig, SimConfig};
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

fn standing(num_envs: usize, robots_per_world: usize) -> EnvConfig {
    EnvConfig {
        num_envs,
        terrain: TerrainConfig::flat(),
        randomization: RandomizationConfig::none(),
        sim: SimConfig { episode_length_s: 30.0, robots_per_world, ..SimConfig::default() },
        ..EnvConfig::default()
    }
}

/// Trunk heights (m) and summed foot forces (N) of every env after `steps` policy steps of zero
/// actions, and the robot's weight (N).
fn stand(config: EnvConfig, steps: usize) -> (Vec<f32>, Vec<f32>, f32) {
    let count = config.num_envs;
    let mut envs = VecEnv::new(config, 1).unwrap();
    for _ in 0..steps {
        envs.step(&vec![0.0; count * 12], None).unwrap();
    }
    assert!(envs.drain_reports().is_empty(), "a standing robot ended its episode");
    let heights = envs.envs().iter().map(|env| env.world().base_state().position.z).collect();
    let forces = envs.envs().iter().map(|env| env.world().foot_contact_forces(0.005).iter().sum()).collect();
    (heights, forces, envs.envs()[0].world().total_mass() * 9.81)
}

#[test]
fn robots_sharing_a_world_stand_as_a_robot_alone() {
    // 16 robots on flat ground without randomisation spawn on top of each other at the tile
    // origins: robots colliding with each other would not stand at all.
    let (alone, alone_forces, weight) = stand(standing(16, 1), 100);
    let (shared, shared_forces, _) = stand(standing(16, 16), 100);
    for (index, (alone, shared)) in alone.iter().zip(&shared).enumerate() {
        assert!((alone - shared).abs() < 0.001, "env {index}: trunk at {shared} m shared, {alone} m alone");
    }
    for (index, force) in shared_forces.iter().chain(&alone_forces).enumerate() {
        assert!((force - weight).abs() / weight < 0.02, "robot {index}: feet carry {force} N of {weight} N");
    }
}

#[test]
fn worlds_of_several_robots_give_bit_identical_results_on_one_and_two_threads() {
    let run = |threads: usize| {
        let config = EnvConfig {
            num_envs: 16,
            terrain: TerrainConfig {
                num_levels: 2,
                num_columns: 4,
                border_m: 2.0,
                max_initial_level: 1,
                ..TerrainConfig::default()
            },
            sim: SimConfig { robots_per_world: 4, ..SimConfig::default() },
            ..EnvConfig::default()
        };
        let mut envs = VecEnv::new(config, threads).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let normal = Normal::new(0.0f32, 0.5).unwrap();
        let mut trace = Vec::new();
        for _ in 0..60 {
            let actions: Vec<f32> = (0..16 * 12).map(|_| normal.sample(&mut rng)).collect();
            let buffers = envs.step(&actions, None).unwrap();
            trace.extend(buffers.critic.iter().map(|value| value.to_bits()));
            trace.extend(buffers.rewards.iter().map(|value| value.to_bits()));
        }
        trace
    };
    assert!(run(1) == run(2), "observations differ between 1 and 2 threads");
}

#[test]
fn a_partial_last_world_and_a_bad_count_are_handled() {
    // 10 envs in worlds of 4: the last world holds 2 robots.
    let (heights, _, _) = stand(standing(10, 4), 20);
    assert_eq!(heights.len(), 10);
    assert!(heights.iter().all(|height| height.is_finite() && *height > 0.2), "{heights:?}");
    let error = VecEnv::new(standing(4, 0), 1).err().expect("0 robots per world is refused").to_string();
    assert!(error.contains("sim.robots_per_world"), "{error}");
}
