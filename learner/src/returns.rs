//! Generalised advantage estimation with time-out bootstrapping (rsl_rl v1), in plain Rust.

/// Advantages and returns of a time-major rollout ([T, N] flat).
///
/// `values` [T, N] are V(s_t); `last_values` [N] is V(s_T); `timeout_values` [T, N] is V(terminal
/// state) where the step timed out (0 elsewhere): rewards of time-outs get `gamma * V(terminal)`
/// added, and every done cuts the bootstrap (`not_done`), as rsl_rl does.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[u8],
    time_outs: &[u8],
    timeout_values: &[f32],
    last_values: &[f32],
    steps: usize,
    envs: usize,
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    debug_assert_eq!(rewards.len(), steps * envs);
    let mut advantages = vec![0.0f32; steps * envs];
    let mut returns = vec![0.0f32; steps * envs];
    for env in 0..envs {
        let mut running = 0.0f32;
        for step in (0..steps).rev() {
            let index = step * envs + env;
            let next_value = if step + 1 == steps { last_values[env] } else { values[index + envs] };
            let not_done = if dones[index] == 1 { 0.0 } else { 1.0 };
            let reward = rewards[index] + if time_outs[index] == 1 { gamma * timeout_values[index] } else { 0.0 };
            let delta = reward + not_done * gamma * next_value - values[index];
            running = delta + not_done * gamma * lambda * running;
            advantages[index] = running;
            returns[index] = running + values[index];
        }
    }
    (advantages, returns)
}

/// Normalises advantages over the whole batch: (a - mean) / (std + 1e-8), std unbiased as torch's.
pub fn normalise(advantages: &mut [f32]) {
    let count = advantages.len() as f64;
    let mean = advantages.iter().map(|value| *value as f64).sum::<f64>() / count;
    let variance = advantages.iter().map(|value| (*value as f64 - mean).powi(2)).sum::<f64>() / (count - 1.0).max(1.0);
    let std = variance.sqrt();
    for value in advantages {
        *value = ((*value as f64 - mean) / (std + 1e-8)) as f32;
    }
}

/// rsl_rl's adaptive learning rate from the mean KL of a minibatch, kept within `[floor, ceiling]`
/// (rsl_rl's: [1e-5, 1e-2]).
pub fn adapt_learning_rate(learning_rate: f64, kl: f64, desired_kl: f64, [floor, ceiling]: [f64; 2]) -> f64 {
    debug_assert!(floor <= ceiling, "learning-rate bounds out of order");
    let adapted = if kl > desired_kl * 2.0 {
        learning_rate / 1.5
    } else if kl < desired_kl / 2.0 && kl > 0.0 {
        learning_rate * 1.5
    } else {
        learning_rate
    };
    // Also brings a rate from outside the bounds (a run resumed under a lower ceiling) inside them.
    adapted.clamp(floor, ceiling)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RSL_RL: [f64; 2] = [1e-5, 1e-2];

    #[test]
    fn gae_by_hand() {
        // One env, three steps, gamma 0.9, lambda 0.8; the episode times out at step 1.
        let rewards = [1.0, 2.0, 3.0];
        let values = [0.5, 1.0, 1.5];
        let dones = [0, 1, 0];
        let time_outs = [0, 1, 0];
        let timeout_values = [0.0, 4.0, 0.0];
        let (advantages, returns) = gae(&rewards, &values, &dones, &time_outs, &timeout_values, &[2.0], 3, 1, 0.9, 0.8);
        // step 2: delta = 3 + 0.9 * 2 - 1.5 = 3.3; A2 = 3.3
        // step 1: reward 2 + 0.9 * 4 = 5.6; done: delta = 5.6 - 1.0 = 4.6; A1 = 4.6
        // step 0: delta = 1 + 0.9 * 1.0 - 0.5 = 1.4; A0 = 1.4 + 0.72 * 4.6 = 4.712
        let expected = [4.712, 4.6, 3.3];
        for (actual, expected) in advantages.iter().zip(expected) {
            assert!((actual - expected).abs() < 1e-5, "{advantages:?}");
        }
        assert!((returns[0] - 5.212).abs() < 1e-5 && (returns[2] - 4.8).abs() < 1e-5);
    }

    #[test]
    fn normalised_advantages_have_zero_mean_and_unit_std() {
        let mut values = vec![1.0, 2.0, 3.0, 4.0];
        normalise(&mut values);
        // mean 2.5, unbiased std sqrt(5/3) = 1.29099
        assert!((values[0] + 1.161895).abs() < 1e-5, "{values:?}");
        assert!(values.iter().sum::<f32>().abs() < 1e-6);
    }

    #[test]
    fn adaptive_learning_rate_by_hand() {
        assert!((adapt_learning_rate(1e-3, 0.05, 0.01, RSL_RL) - 1e-3 / 1.5).abs() < 1e-12);
        assert!((adapt_learning_rate(1e-3, 0.001, 0.01, RSL_RL) - 1.5e-3).abs() < 1e-12);
        assert_eq!(adapt_learning_rate(1e-3, 0.01, 0.01, RSL_RL), 1e-3);
        assert_eq!(adapt_learning_rate(1e-3, 0.0, 0.01, RSL_RL), 1e-3);
        assert_eq!(adapt_learning_rate(1.2e-5, 1.0, 0.01, RSL_RL), 1e-5);
        assert_eq!(adapt_learning_rate(9e-3, 0.0001, 0.01, RSL_RL), 1e-2);
        // A lower ceiling caps the growth, a higher floor the decay.
        assert_eq!(adapt_learning_rate(9e-4, 0.0001, 0.01, [1e-5, 1e-3]), 1e-3);
        assert_eq!(adapt_learning_rate(1.2e-4, 1.0, 0.01, [1e-4, 1e-3]), 1e-4);
        // A run resumed under a lower ceiling comes down to it even with the KL on target.
        assert_eq!(adapt_learning_rate(1e-2, 0.01, 0.01, [1e-5, 1e-3]), 1e-3);
    }
}
