//! Demo: 64 robots standing on the rough grid, then 64 robots trotting (scripted, 0.6 m/s) on flat ground,
//! printing per-episode stats. `cargo run --release -p thermoloco-envs --example stand`.

use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::gait::TrotController;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

fn main() -> anyhow::Result<()> {
    let threads = std::thread::available_parallelism().map(|count| count.get()).unwrap_or(1);
    let config = EnvConfig {
        num_envs: 64,
        randomization: RandomizationConfig::none(),
        terrain: TerrainConfig {
            num_levels: 4,
            num_columns: 8,
            border_m: 5.0,
            max_initial_level: 3,
            ..TerrainConfig::default()
        },
        ..EnvConfig::default()
    };
    let mut envs = VecEnv::new(config, threads)?;
    let zeros = vec![0.0; envs.num_envs() * 12];
    for _ in 0..250 {
        envs.step(&zeros, None)?;
    }
    let levels = envs.terrain_levels();
    let heights: Vec<f32> = envs.envs().iter().map(|env| env.world().base_state().position.z).collect();
    let upright = envs.envs().iter().filter(|env| env.world().base_state().rotation.w.abs() > 0.97).count();
    println!("rough grid: 64 robots standing for 5 s, {upright} upright, levels {:?}", &levels[..16]);
    println!("base z (first 8): {:?}", &heights[..8]);
    println!("episodes ended while standing: {}", envs.drain_reports().len());

    let config = EnvConfig {
        num_envs: 64,
        terrain: TerrainConfig::flat(),
        randomization: RandomizationConfig::none(),
        sim: thermoloco_envs::config::SimConfig { episode_length_s: 4.0, ..Default::default() },
        ..EnvConfig::default()
    };
    let scale = config.control.action_scale;
    let dt = config.policy_dt();
    let mut envs = VecEnv::new(config, threads)?;
    let mut controllers = vec![TrotController::new(0.6); envs.num_envs()];
    for step in 0..400 {
        let mut actions = Vec::with_capacity(envs.num_envs() * 12);
        for (env, controller) in envs.envs().iter().zip(controllers.iter_mut()) {
            let base = env.world().base_state();
            let rotation = base.rotation;
            let yaw = (2.0 * (rotation.w * rotation.z + rotation.x * rotation.y))
                .atan2(1.0 - 2.0 * (rotation.y * rotation.y + rotation.z * rotation.z));
            let velocity = base.linear_velocity;
            let forward = velocity.x * yaw.cos() + velocity.y * yaw.sin();
            let lateral = -velocity.x * yaw.sin() + velocity.y * yaw.cos();
            actions.extend(controller.actions(step as f32 * dt, scale, yaw, base.angular_velocity.z, forward, lateral));
        }
        envs.step(&actions, None)?;
        for report in envs.drain_reports().iter().filter(|report| report.env_id < 4) {
            println!(
                "env {} episode: {} steps, walked {:.2} m, command {:.2} m/s, tracking {:.3}, return {:.2}, ended by {:?}",
                report.env_id, report.length_steps, report.distance_m, report.mean_command_speed, report.tracking_lin_vel_sum, report.return_sum, report.reason
            );
        }
    }
    Ok(())
}
