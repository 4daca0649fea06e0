//! Physics fidelity of the rapier A1 (issue: envs). Each test simulates seconds to minutes of robot time.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use thermoloco_envs::config::{RandomizationConfig, SimConfig};
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

fn standing_config(num_envs: usize) -> EnvConfig {
    EnvConfig {
        num_envs,
        terrain: TerrainConfig::flat(),
        randomization: RandomizationConfig::none(),
        sim: SimConfig { episode_length_s: 30.0, ..SimConfig::default() },
        ..EnvConfig::default()
    }
}

/// `config` with the robot file's joint losses (damping motors, armature, friction) on.
fn with_joint_losses(mut config: EnvConfig) -> EnvConfig {
    config.sim.joint_losses = true;
    config
}

fn rough_grid() -> TerrainConfig {
    TerrainConfig { num_levels: 10, num_columns: 10, border_m: 5.0, max_initial_level: 9, ..TerrainConfig::default() }
}

#[test]
fn standing_keeps_height_and_carries_the_weight() {
    stands_and_carries_the_weight(standing_config(1));
}

#[test]
fn with_joint_losses_standing_keeps_height_and_carries_the_weight() {
    stands_and_carries_the_weight(with_joint_losses(standing_config(1)));
}

fn stands_and_carries_the_weight(config: EnvConfig) {
    let mut envs = VecEnv::new(config, 1).unwrap();
    let zeros = vec![0.0; 12];
    let mut heights = Vec::new();
    let mut force_sums = Vec::new();
    // 1 s to settle from the 0.42 m spawn, then 10 s standing.
    for step in 0..550 {
        envs.step(&zeros, None).unwrap();
        if step >= 50 {
            let world = envs.envs()[0].world();
            heights.push(world.base_state().position.z);
            force_sums.push(world.foot_contact_forces(0.005).iter().sum::<f32>());
        }
    }
    assert!(envs.drain_reports().is_empty(), "the standing robot ended an episode");
    let steady = heights[heights.len() - 50..].iter().sum::<f32>() / 50.0;
    let worst = heights.iter().map(|height| (height - steady).abs()).fold(0.0f32, f32::max);
    assert!(worst < 0.01, "base height strays {worst} m from its steady {steady} m");
    let weight = envs.envs()[0].world().total_mass() * 9.81;
    let mean_force = force_sums.iter().sum::<f32>() / force_sums.len() as f32;
    assert!((mean_force - weight).abs() / weight < 0.02, "feet carry {mean_force} N of {weight} N");
    let last = *force_sums.last().unwrap();
    assert!((last - weight).abs() / weight < 0.02, "final foot force {last} N of {weight} N");
}

#[test]
fn five_kilograms_on_the_base_separate_no_joint() {
    let config = EnvConfig {
        randomization: RandomizationConfig { added_mass_kg: [5.0, 5.0], ..RandomizationConfig::none() },
        ..standing_config(1)
    };
    let mut envs = VecEnv::new(config, 1).unwrap();
    let zeros = vec![0.0; 12];
    let mut worst = 0.0f32;
    for _ in 0..500 {
        envs.step(&zeros, None).unwrap();
        let separations = envs.envs()[0].world().joint_separations();
        worst = separations.into_iter().fold(worst, f32::max);
    }
    let mass = envs.envs()[0].world().total_mass();
    assert!((mass - 17.453).abs() < 0.01, "payload not applied: {mass} kg");
    assert!(worst < 0.001, "a joint separated by {worst} m");
}

#[test]
fn a_drop_from_half_a_metre_settles() {
    let mut envs = VecEnv::new(standing_config(1), 1).unwrap();
    {
        let env = &mut envs.envs_mut()[0];
        let world = env.world_mut();
        let q0 = thermoloco_envs::RobotDescription::a1().default_joint_positions();
        let position = rapier3d_vector(0.0, 0.0, 0.42 + 0.5);
        world.set_state(
            position,
            Default::default(),
            &q0,
            rapier3d_vector(0.0, 0.0, 0.0),
            rapier3d_vector(0.0, 0.0, 0.0),
        );
    }
    let zeros = vec![0.0; 12];
    for _ in 0..200 {
        let buffers = envs.step(&zeros, None).unwrap();
        assert!(buffers.critic.iter().all(|value| value.is_finite()));
    }
    let base = envs.envs()[0].world().base_state();
    assert!(base.position.z.is_finite() && base.position.z > 0.2, "base at {}", base.position.z);
    assert!(base.linear_velocity.length() < 0.05, "still moving at {}", base.linear_velocity.length());
    assert_eq!(envs.blow_ups(), 0);
}

fn rapier3d_vector(x: f32, y: f32, z: f32) -> thermoloco_envs::sim::Vector {
    thermoloco_envs::sim::Vector::new(x, y, z)
}

#[test]
fn random_actions_on_the_rough_grid_never_yield_nan() {
    // With the joint losses on (their damping motors are the one implicit part of the joints).
    let config = with_joint_losses(EnvConfig { num_envs: 100, terrain: rough_grid(), ..EnvConfig::default() });
    let mut envs = VecEnv::new(config, 2).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let normal = Normal::new(0.0f32, 1.0).unwrap();
    let mut ended = 0;
    // 1000 policy steps x 100 envs = 100,000 env steps.
    for _ in 0..1000 {
        let actions: Vec<f32> = (0..100 * 12).map(|_| normal.sample(&mut rng)).collect();
        let buffers = envs.step(&actions, None).unwrap();
        for buffer in [&buffers.frames, &buffers.histories, &buffers.critic, &buffers.rewards] {
            assert!(buffer.iter().all(|value| value.is_finite()), "non-finite observation");
        }
        ended += envs.drain_reports().len();
    }
    println!("episodes ended: {ended}, blow-ups reset and counted: {}", envs.blow_ups());
}

#[test]
fn one_and_two_threads_give_bit_identical_observations() {
    let run = |threads: usize| {
        let config = EnvConfig {
            num_envs: 8,
            terrain: TerrainConfig {
                num_levels: 2,
                num_columns: 4,
                border_m: 2.0,
                max_initial_level: 1,
                ..TerrainConfig::default()
            },
            ..EnvConfig::default()
        };
        let mut envs = VecEnv::new(config, threads).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let normal = Normal::new(0.0f32, 0.5).unwrap();
        let mut trace = Vec::new();
        for _ in 0..100 {
            let actions: Vec<f32> = (0..8 * 12).map(|_| normal.sample(&mut rng)).collect();
            let buffers = envs.step(&actions, None).unwrap();
            trace.extend(buffers.critic.iter().map(|value| value.to_bits()));
            trace.extend(buffers.histories.iter().map(|value| value.to_bits()));
            trace.extend(buffers.rewards.iter().map(|value| value.to_bits()));
        }
        trace
    };
    assert!(run(1) == run(2), "observations differ between 1 and 2 threads");
}
