//! Generalised advantage estimation with time-out bootstrapping (rsl_rl v1), in plain Rust.

/// What GAE reads of a time-major rollout ([T, N] flat).
#[derive(Debug, Clone, Copy)]
pub struct GaeInputs<'a> {
    /// Rewards, shape [T, N].
    pub rewards: &'a [f32],
    /// V(s_t), shape [T, N].
    pub values: &'a [f32],
    /// 1 where the episode ended at the step, shape [T, N].
    pub dones: &'a [u8],
    /// 1 where it ended by time-out, shape [T, N].
    pub time_outs: &'a [u8],
    /// V(terminal state) where the step timed out (read only there), shape [T, N].
    pub timeout_values: &'a [f32],
    /// V(s_T) after the last step, shape [N].
    pub last_values: &'a [f32],
    /// Steps T.
    pub steps: usize,
    /// Envs N.
    pub envs: usize,
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub lambda: f32,
}

/// Advantages and returns of a time-major rollout ([T, N] flat).
///
/// Rewards of time-outs get `gamma * V(terminal)` added, and every done cuts the bootstrap
/// (`not_done`), as rsl_rl does.
pub fn gae(inputs: &GaeInputs) -> (Vec<f32>, Vec<f32>) {
    let GaeInputs { rewards, values, dones, time_outs, timeout_values, last_values, steps, envs, gamma, lambda } =
        *inputs;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_by_hand() {
        // One env, three steps, gamma 0.9, lambda 0.8; the episode times out at step 1.
        let rewards = [1.0, 2.0, 3.0];
        let values = [0.5, 1.0, 1.5];
        let dones = [0, 1, 0];
        let time_outs = [0, 1, 0];
        let timeout_values = [0.0, 4.0, 0.0];
        let inputs = GaeInputs {
            rewards: &rewards,
            values: &values,
            dones: &dones,
            time_outs: &time_outs,
            timeout_values: &timeout_values,
            last_values: &[2.0],
            steps: 3,
            envs: 1,
            gamma: 0.9,
            lambda: 0.8,
        };
        let (advantages, returns) = gae(&inputs);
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
}
