//! Each episode's report carries its reward terms' sums (`rewards::REWARD_TERMS`), and in every
//! stage they add up to the episode's return (no clipping at zero by default), the first two being
//! the tracking sums the curricula read.

use rand::{Rng, SeedableRng};
use thermoloco_envs::rewards::{NUM_REWARD_TERMS, REWARD_TERMS};
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, Stage, VecEnv};

#[test]
fn an_episodes_reward_terms_add_up_to_its_return_in_every_stage() {
    assert_eq!(REWARD_TERMS.len(), NUM_REWARD_TERMS);
    for stage in [Stage::Nominal, Stage::Residual, Stage::Mtp] {
        let mut config =
            EnvConfig { num_envs: 4, seed: 5, stage, terrain: TerrainConfig::flat(), ..EnvConfig::default() };
        // Short episodes and a tight tilt limit: time-outs and terminations both end some.
        config.sim.episode_length_s = 1.0;
        config.termination.max_tilt_rad = 0.35;
        config.thermal.reward_in_mtp = true;
        let mut envs = VecEnv::new(config, 1).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut reports = Vec::new();
        for _ in 0..150 {
            let actions: Vec<f32> = (0..4 * 12).map(|_| rng.random_range(-1.5..1.5)).collect();
            let residual =
                (stage == Stage::Residual).then(|| actions.iter().map(|value| value * 0.3).collect::<Vec<_>>());
            envs.step(&actions, residual.as_deref()).unwrap();
            reports.extend(envs.drain_reports());
        }
        assert!(reports.len() >= 8, "{stage:?}: {} episodes", reports.len());
        let terminated = reports.iter().filter(|report| report.reward_terms[13] < 0.0).count();
        assert!(terminated > 0, "{stage:?}: no termination term");
        for report in &reports {
            let sum: f32 = report.reward_terms.iter().sum();
            let tolerance = 1e-4 * report.return_sum.abs().max(1.0);
            assert!((sum - report.return_sum).abs() < tolerance, "{stage:?}: {sum} vs {}", report.return_sum);
            assert_eq!(report.reward_terms[0], report.tracking_lin_vel_sum);
            assert_eq!(report.reward_terms[1], report.tracking_ang_vel_sum);
        }
        // R_th and R_reg appear in the stages that have them only.
        let thermal = reports.iter().any(|report| report.reward_terms[11] != 0.0);
        let regularisation = reports.iter().any(|report| report.reward_terms[12] != 0.0);
        assert_eq!(thermal, stage != Stage::Nominal, "{stage:?}");
        assert_eq!(regularisation, stage == Stage::Residual, "{stage:?}");
    }
}
