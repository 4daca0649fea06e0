//! PPO's hand-worked checks: the step-KL rule and the normalised value targets.

use super::*;

/// Runs one update of `minibatches` x 1 epoch on a random nominal batch and returns the final rate.
fn update_with_step_kl(desired_kl: f64) -> (f64, UpdateStats) {
    use rand::SeedableRng;
    let config = thermoloco_core::TrainConfig::default();
    let sizes = crate::bench::sizes(&config);
    let networks = NominalNetworks::new(sizes.clone(), 1.0, Device::Cpu);
    let ppo_config =
        PpoConfig { epochs: 1, minibatches: 3, desired_kl, kl_measure: KlMeasure::Step, ..PpoConfig::default() };
    let mut ppo = Ppo::new(ppo_config, config.him.clone(), &networks, false);
    let batch = crate::bench::synthetic_batch(96, &sizes);
    let columns = EstimatorColumns { privileged_frame: (3, sizes.policy.frame_size as i64), velocity: 45 };
    let stats = ppo.update(&networks, &batch, columns, &mut ChaCha8Rng::seed_from_u64(0));
    (ppo.learning_rate, stats)
}

#[test]
fn the_step_kl_sets_the_rate_after_each_minibatch() {
    // Every real step moves the policy (KL > 2e-12): three minibatches divide 1e-3 by 1.5 three times.
    let (rate, stats) = update_with_step_kl(1e-12);
    assert!((rate - 1e-3 / 1.5f64.powi(3)).abs() < 1e-12, "{rate}");
    let step_kl = stats.step_kl.expect("measured");
    assert!(step_kl > 0.0 && step_kl.is_finite(), "{step_kl}");
    // No step moves it by a KL of 500: the rate grows 1.5x per minibatch.
    let (rate, _) = update_with_step_kl(1e3);
    assert!((rate - 1e-3 * 1.5f64.powi(3)).abs() < 1e-12, "{rate}");
}

/// A nominal critic that outputs `constant` for every input (last layer zero, bias `constant`).
fn constant_critic_networks(constant: f64) -> (NominalNetworks, crate::networks::NetworkSizes) {
    let config = thermoloco_core::TrainConfig::default();
    let sizes = crate::bench::sizes(&config);
    let networks = NominalNetworks::new(sizes.clone(), 1.0, Device::Cpu);
    let last_layer = sizes.critic_hidden.len();
    tch::no_grad(|| {
        let variables = networks.variables();
        let _ = variables[&format!("critic.{last_layer}.weight")].shallow_clone().fill_(0.0);
        let _ = variables[&format!("critic.{last_layer}.bias")].shallow_clone().fill_(constant);
    });
    (networks, sizes)
}

/// Two steps of one env, rewards 1 then 3, no episode end; every observation zero.
fn two_step_rollout(sizes: &crate::networks::NetworkSizes) -> Rollout {
    let (critic, history) = (sizes.critic_input, sizes.policy.history_size);
    Rollout {
        steps: 2,
        envs: 1,
        histories: vec![0.0; 2 * history],
        critic: vec![0.0; 2 * critic],
        next_critic: vec![0.0; 2 * critic],
        actions: vec![0.0; 2 * NUM_JOINTS],
        means: vec![0.0; 2 * NUM_JOINTS],
        log_probs: vec![0.0; 2],
        rewards: vec![1.0, 3.0],
        dones: vec![0, 0],
        time_outs: vec![0, 0],
        last_critic: vec![0.0; critic],
        std: vec![1.0; NUM_JOINTS],
        reports: Vec::new(),
    }
}

/// GAE returns of [`two_step_rollout`] when every value (in reward units) is `value`, by hand:
/// delta_t = r_t + gamma v - v, A_1 = delta_1, A_0 = delta_0 + gamma lambda A_1, R = A + v.
fn hand_returns(value: f64) -> [f64; 2] {
    let (gamma, lambda) = (0.99f32 as f64, 0.95f32 as f64);
    let advantage_1 = 3.0 + gamma * value - value;
    let advantage_0 = 1.0 + gamma * value - value + gamma * lambda * advantage_1;
    [advantage_0 + value, advantage_1 + value]
}

fn batch_of(ppo: &mut Ppo, networks: &NominalNetworks, rollout: &Rollout) -> (Vec<f32>, Vec<f32>) {
    let batch = ppo.batch(networks, rollout);
    (Vec::try_from(&batch.returns).unwrap(), Vec::try_from(&batch.values).unwrap())
}

#[test]
fn raw_targets_are_the_hand_worked_returns() {
    let (networks, sizes) = constant_critic_networks(0.5);
    let mut ppo = Ppo::new(PpoConfig::default(), HimConfig::default(), &networks, false);
    let (returns, values) = batch_of(&mut ppo, &networks, &two_step_rollout(&sizes));
    let expected = hand_returns(0.5);
    for (got, want) in returns.iter().zip(expected) {
        assert!((*got as f64 - want).abs() < 1e-5, "{returns:?} against {expected:?}");
    }
    assert_eq!(values, vec![0.5, 0.5]);
    assert_eq!(ppo.value_targets, None);
}

#[test]
fn normalised_targets_denormalise_the_critic_then_scale_the_returns() {
    let (networks, sizes) = constant_critic_networks(0.5);
    let mut ppo = Ppo::new(PpoConfig::default(), HimConfig::default(), &networks, true);
    let rollout = two_step_rollout(&sizes);
    // Fresh statistics (mean 0, variance 1, count 1e-4): the critic's 0.5 is 0.5 reward units, so
    // the returns are the raw ones. Merged with that prior, their moments are (baselines' update)
    // mean = 2 m / 2.0001 and variance = (1e-4 + 2 v + m^2 x 1e-4 x 2 / 2.0001) / 2.0001, with m and
    // v the two returns' own; the two targets are then close to +1 and -1.
    let (targets, values) = batch_of(&mut ppo, &networks, &rollout);
    let first = hand_returns(0.5);
    let (own_mean, own_variance) = ((first[0] + first[1]) / 2.0, ((first[0] - first[1]) / 2.0).powi(2));
    let total = 2.0001;
    let mean = 2.0 * own_mean / total;
    let variance = (1e-4 + 2.0 * own_variance + own_mean * own_mean * 1e-4 * 2.0 / total) / total;
    let statistics = ppo.value_targets.expect("kept");
    assert!((statistics.mean - mean).abs() < 1e-5 && (statistics.variance - variance).abs() < 1e-5, "{statistics:?}");
    for (got, raw) in targets.iter().zip(first) {
        assert!((*got as f64 - (raw - mean) / (variance + 1e-8).sqrt()).abs() < 1e-4, "{targets:?}");
    }
    assert!((targets[0] - 1.0).abs() < 5e-3 && (targets[1] + 1.0).abs() < 5e-3, "{targets:?}");
    assert_eq!(values, vec![0.5, 0.5], "the clipped value loss anchors on the critic's own outputs");
    // Second batch: the critic's 0.5 now means mean + 0.5 std in reward units.
    let in_reward_units = statistics.mean + 0.5 * statistics.scale();
    let second = hand_returns(in_reward_units);
    let (targets, _) = batch_of(&mut ppo, &networks, &rollout);
    let statistics = ppo.value_targets.expect("kept");
    for (got, raw) in targets.iter().zip(second) {
        let want = (raw - statistics.mean) / statistics.scale();
        assert!((*got as f64 - want).abs() < 1e-4, "{targets:?}: {raw} normalises to {want}");
    }
    // All four returns seen so far: their mean.
    let union_mean = (first[0] + first[1] + second[0] + second[1]) / 4.0;
    assert!((statistics.mean - union_mean).abs() < 1e-3, "{statistics:?} against {union_mean}");
}
