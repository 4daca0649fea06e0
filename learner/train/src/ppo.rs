//! PPO as rsl_rl v1 (clipped surrogate, clipped value loss, entropy bonus, adaptive-KL learning rate,
//! grad-norm clipping) plus one HIM estimator step per minibatch (HIMLoco `him_ppo.py`).

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::nn::Module;
use tch::{Kind, Tensor};
use thermoloco_core::config::{HimConfig, KlMeasure, PpoConfig};

use tch::Device;
use thermoloco_actor::Rollout;
use thermoloco_envs::layout::NUM_JOINTS;

use crate::adam::Adam;
use crate::him;
use crate::networks::{normalise, ActorCritic, NominalNetworks};
use crate::returns::{self, GaeInputs};

/// One iteration's training data, all on the training device.
pub struct Batch {
    /// Encoder histories [B, H].
    pub histories: Tensor,
    /// Critic observations [B, C].
    pub critic: Tensor,
    /// Next critic observations [B, C] (terminal where done): the HIM targets.
    pub next_critic: Tensor,
    /// Actions [B, 12].
    pub actions: Tensor,
    /// Log-probabilities at collection [B].
    pub old_log_probs: Tensor,
    /// Means at collection [B, 12].
    pub old_means: Tensor,
    /// Std at collection [12].
    pub old_std: Tensor,
    /// Normalised advantages [B].
    pub advantages: Tensor,
    /// Returns [B].
    pub returns: Tensor,
    /// Values at collection [B].
    pub values: Tensor,
    /// Explained variance of the returns by the values at collection (1 - Var(R - V) / Var(R)).
    pub explained_variance: f64,
}

/// Mean losses of an update.
#[derive(Debug, Clone, Default, Serialize)]
pub struct UpdateStats {
    /// Clipped surrogate loss.
    pub surrogate_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// Mean KL to the collecting policy.
    pub kl: f64,
    /// Mean KL across each minibatch's own steps (measured only with `ppo.kl_measure = "step"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_kl: Option<f64>,
    /// Estimator velocity MSE.
    pub estimation_loss: f64,
    /// Estimator swap loss.
    pub swap_loss: f64,
    /// Learning rate after the update.
    pub learning_rate: f64,
    /// Fraction of samples whose probability ratio left [1 - clip, 1 + clip], mean over minibatches.
    pub clip_fraction: f64,
    /// Explained variance of the returns by the collection-time values (1: perfect, 0: a constant).
    pub explained_variance: f64,
}

/// 1 - Var(returns - values) / Var(returns), as Stable-Baselines3 reports it (NaN when the
/// returns do not vary).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    debug_assert_eq!(values.len(), returns.len());
    let variance = |data: &mut dyn Iterator<Item = f64>| {
        let data: Vec<f64> = data.collect();
        let mean = data.iter().sum::<f64>() / data.len().max(1) as f64;
        data.iter().map(|value| (value - mean).powi(2)).sum::<f64>() / data.len().max(1) as f64
    };
    let of_returns = variance(&mut returns.iter().map(|value| f64::from(*value)));
    if of_returns == 0.0 {
        return f64::NAN;
    }
    let of_errors = variance(&mut returns.iter().zip(values).map(|(ret, value)| f64::from(ret - value)));
    1.0 - of_errors / of_returns
}

/// Columns of the critic observation used by the estimator: next privileged frame and velocity target.
#[derive(Debug, Clone, Copy)]
pub struct EstimatorColumns {
    /// Offset and size of the target encoder's input (frame without commands + lin vel).
    pub privileged_frame: (i64, i64),
    /// Offset of the base linear velocity (3 values).
    pub velocity: i64,
}

fn gaussian_log_prob(actions: &Tensor, means: &Tensor, std: &Tensor) -> Tensor {
    let variance = std.pow_tensor_scalar(2);
    let log_std = std.log();
    let per_dim =
        -(actions - means).pow_tensor_scalar(2) / (variance * 2.0) - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
    per_dim.sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

/// Entropy of a diagonal Gaussian per sample, summed over dimensions: sum(log std + 1/2 + ln(2 pi) / 2);
/// `std` [B, D] -> [B].
pub fn gaussian_entropy(std: &Tensor) -> Tensor {
    (std.log() + 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln()).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

/// rsl_rl's KL(old || new) of diagonal Gaussians, summed over dimensions and averaged over the batch:
/// mean(sum(log(std / old_std + 1e-5) + (old_std^2 + (old_mean - mean)^2) / (2 std^2) - 1/2)); all [B, D].
pub fn gaussian_kl(old_means: &Tensor, old_std: &Tensor, means: &Tensor, std: &Tensor) -> f64 {
    let term = (std / old_std + 1e-5).log()
        + (old_std.pow_tensor_scalar(2) + (old_means - means).pow_tensor_scalar(2)) / (std.pow_tensor_scalar(2) * 2.0)
        - 0.5;
    term.sum_dim_intlist([-1i64].as_slice(), false, Kind::Float).mean(Kind::Float).double_value(&[])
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

/// rsl_rl's clipped surrogate: mean(max(-A r, -A clip(r, 1 - c, 1 + c))).
pub fn clipped_surrogate_loss(advantages: &Tensor, ratio: &Tensor, clip: f64) -> Tensor {
    let surrogate = -advantages * ratio;
    let surrogate_clipped = -advantages * ratio.clamp(1.0 - clip, 1.0 + clip);
    surrogate.max_other(&surrogate_clipped).mean(Kind::Float)
}

/// Value loss: mean(max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2)), or plain MSE without a clip.
pub fn value_loss(values: &Tensor, old_values: &Tensor, returns: &Tensor, clip: Option<f64>) -> Tensor {
    let plain = (values - returns).pow_tensor_scalar(2);
    match clip {
        Some(clip) => {
            let clipped = old_values + (values - old_values).clamp(-clip, clip);
            plain.max_other(&(clipped - returns).pow_tensor_scalar(2)).mean(Kind::Float)
        }
        None => plain.mean(Kind::Float),
    }
}

/// The PPO learner state: optimisers, learning rate, minibatch shuffling stream.
pub struct Ppo {
    /// Configuration.
    pub config: PpoConfig,
    /// Estimator configuration.
    pub him: HimConfig,
    /// Adam over actor, critic and std.
    pub policy_optimiser: Adam,
    /// Adam over encoder, target and prototypes.
    pub estimator_optimiser: Adam,
    /// Current learning rate.
    pub learning_rate: f64,
}

/// The algorithm's state besides its tensors, as a checkpoint keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoState {
    /// The adaptive learning rate.
    pub learning_rate: f64,
    /// Steps of the policy's Adam.
    pub policy_adam_steps: i64,
    /// Steps of the estimator's Adam.
    pub estimator_adam_steps: i64,
}

impl Ppo {
    /// Optimisers over the networks' parameters.
    pub fn new(config: PpoConfig, him: HimConfig, networks: &dyn ActorCritic) -> Self {
        let (policy, estimator): (Vec<_>, Vec<_>) =
            networks.variables().into_iter().partition(|(name, _)| networks.is_policy_parameter(name));
        let learning_rate = config.learning_rate;
        Self {
            config,
            him,
            policy_optimiser: Adam::new(policy),
            estimator_optimiser: Adam::new(estimator),
            learning_rate,
        }
    }

    /// What a checkpoint keeps of the algorithm besides the tensors.
    pub fn state(&self) -> PpoState {
        PpoState {
            learning_rate: self.learning_rate,
            policy_adam_steps: self.policy_optimiser.steps,
            estimator_adam_steps: self.estimator_optimiser.steps,
        }
    }

    /// Restores what [`Self::state`] returned (the Adam moments travel with the tensors).
    pub fn restore(&mut self, state: &PpoState) {
        self.learning_rate = state.learning_rate;
        self.policy_optimiser.steps = state.policy_adam_steps;
        self.estimator_optimiser.steps = state.estimator_adam_steps;
    }

    /// The training batch of `rollout` on the networks' device: values from the critic, GAE with
    /// time-out bootstrapping, advantages normalised over the batch.
    pub fn batch(&self, networks: &dyn ActorCritic, rollout: &Rollout) -> Batch {
        let device = networks.std().device();
        let count = (rollout.steps * rollout.envs) as i64;
        let critic_size = (rollout.critic.len() / count as usize) as i64;
        let to_tensor = |values: &[f32], columns: i64| Tensor::from_slice(values).view([-1, columns]).to_device(device);
        let critic = to_tensor(&rollout.critic, critic_size);
        let next_critic = to_tensor(&rollout.next_critic, critic_size);
        let values_of = |observations: &Tensor| -> Vec<f32> {
            tch::no_grad(|| {
                Vec::<f32>::try_from(networks.value(observations).to_device(Device::Cpu)).expect("float values")
            })
        };
        let values = values_of(&critic);
        let last_values = values_of(&to_tensor(&rollout.last_critic, critic_size));
        let timeout_values = values_of(&next_critic);
        let (mut advantages, returns) = returns::gae(&GaeInputs {
            rewards: &rollout.rewards,
            values: &values,
            dones: &rollout.dones,
            time_outs: &rollout.time_outs,
            timeout_values: &timeout_values,
            last_values: &last_values,
            steps: rollout.steps,
            envs: rollout.envs,
            gamma: self.config.gamma,
            lambda: self.config.lambda,
        });
        returns::normalise(&mut advantages);
        let history_size = (rollout.histories.len() / count as usize) as i64;
        let joints = NUM_JOINTS as i64;
        let batch = Batch {
            histories: to_tensor(&rollout.histories, history_size),
            critic,
            next_critic,
            actions: to_tensor(&rollout.actions, joints),
            old_log_probs: Tensor::from_slice(&rollout.log_probs).to_device(device),
            old_means: to_tensor(&rollout.means, joints),
            old_std: Tensor::from_slice(&rollout.std).to_device(device),
            advantages: Tensor::from_slice(&advantages).to_device(device),
            returns: Tensor::from_slice(&returns).to_device(device),
            values: Tensor::from_slice(&values).to_device(device),
            explained_variance: explained_variance(&values, &returns),
        };
        debug_assert_eq!(batch.actions.size()[0], count);
        debug_assert_eq!(batch.histories.size()[0], count);
        batch
    }

    /// Epochs x minibatches of PPO and estimator steps on `batch`.
    pub fn update(
        &mut self,
        networks: &dyn ActorCritic,
        batch: &Batch,
        columns: EstimatorColumns,
        rng: &mut ChaCha8Rng,
    ) -> UpdateStats {
        let size = batch.actions.size()[0] as usize;
        let minibatch = (size / self.config.minibatches).max(1);
        let mut stats = UpdateStats::default();
        let mut count = 0.0;
        for _ in 0..self.config.epochs {
            let mut order: Vec<i64> = (0..size as i64).collect();
            order.shuffle(rng);
            for chunk in order.chunks(minibatch).take(self.config.minibatches) {
                let index = Tensor::from_slice(chunk).to_device(batch.actions.device());
                let before_step = self.policy_step(networks, batch, &index, &mut stats);
                if let (true, Some(estimator)) = (self.him.enabled, networks.estimator()) {
                    self.estimator_step(estimator, batch, &index, columns, &mut stats);
                }
                if self.config.adaptive_learning_rate && self.config.kl_measure == KlMeasure::Step {
                    let step_kl = self.adapt_to_step_kl(networks, batch, &index, &before_step);
                    *stats.step_kl.get_or_insert(0.0) += step_kl;
                }
                count += 1.0;
            }
        }
        for value in [
            &mut stats.surrogate_loss,
            &mut stats.value_loss,
            &mut stats.entropy,
            &mut stats.kl,
            &mut stats.estimation_loss,
            &mut stats.swap_loss,
            &mut stats.clip_fraction,
        ] {
            *value /= count;
        }
        if let Some(step_kl) = stats.step_kl.as_mut() {
            *step_kl /= count;
        }
        stats.learning_rate = self.learning_rate;
        stats.explained_variance = batch.explained_variance;
        stats
    }

    /// The KL from the policy before the minibatch's steps (`before_step`: means [M, 12], std [M, 12])
    /// to the policy after them, on the same minibatch; the learning rate adapts to it.
    fn adapt_to_step_kl(
        &mut self,
        networks: &dyn ActorCritic,
        batch: &Batch,
        index: &Tensor,
        before_step: &(Tensor, Tensor),
    ) -> f64 {
        let kl = tch::no_grad(|| {
            let means = networks.action_mean(&batch.histories.index_select(0, index));
            let std = networks.std().shallow_clone().unsqueeze(0).expand_as(&means);
            gaussian_kl(&before_step.0, &before_step.1, &means, &std)
        });
        let config = &self.config;
        tracing::debug!(kl, learning_rate = self.learning_rate, "minibatch kl across its step");
        self.learning_rate =
            adapt_learning_rate(self.learning_rate, kl, config.desired_kl, config.learning_rate_bounds);
        kl
    }

    /// One PPO step on the minibatch `index`; returns the policy before it (means and std, detached).
    fn policy_step(
        &mut self,
        networks: &dyn ActorCritic,
        batch: &Batch,
        index: &Tensor,
        stats: &mut UpdateStats,
    ) -> (Tensor, Tensor) {
        let config = &self.config;
        let histories = batch.histories.index_select(0, index);
        let actions = batch.actions.index_select(0, index);
        let old_log_probs = batch.old_log_probs.index_select(0, index);
        let old_means = batch.old_means.index_select(0, index);
        let advantages = batch.advantages.index_select(0, index);
        let returns = batch.returns.index_select(0, index);
        let old_values = batch.values.index_select(0, index);
        let means = networks.action_mean(&histories);
        let std = networks.std().shallow_clone().unsqueeze(0).expand_as(&means);
        let log_probs = gaussian_log_prob(&actions, &means, &std);
        let values = networks.value(&batch.critic.index_select(0, index));
        let entropy = gaussian_entropy(&std);
        if config.adaptive_learning_rate {
            let kl = tch::no_grad(|| {
                let old_std = batch.old_std.unsqueeze(0).expand_as(&means);
                gaussian_kl(&old_means, &old_std, &means, &std)
            });
            tracing::debug!(kl, learning_rate = self.learning_rate, "minibatch kl before its step");
            if config.kl_measure == KlMeasure::Collection {
                self.learning_rate =
                    adapt_learning_rate(self.learning_rate, kl, config.desired_kl, config.learning_rate_bounds);
            }
            stats.kl += kl;
        }
        let ratio = (&log_probs - &old_log_probs).exp();
        let surrogate_loss = clipped_surrogate_loss(&advantages, &ratio, config.clip);
        let value_loss = value_loss(&values, &old_values, &returns, config.clipped_value_loss.then_some(config.clip));
        let entropy_mean = entropy.mean(Kind::Float);
        let loss =
            &surrogate_loss + &value_loss * config.value_coefficient - &entropy_mean * config.entropy_coefficient;
        self.policy_optimiser.zero_grad();
        loss.backward();
        self.policy_optimiser.step_clipped(config.max_grad_norm, self.learning_rate);
        stats.surrogate_loss += surrogate_loss.double_value(&[]);
        stats.value_loss += value_loss.double_value(&[]);
        let clipped = tch::no_grad(|| (&ratio - 1.0).abs().gt(config.clip).to_kind(Kind::Float).mean(Kind::Float));
        stats.clip_fraction += clipped.double_value(&[]);
        stats.entropy += entropy_mean.double_value(&[]);
        (means.detach(), std.detach().copy())
    }

    fn estimator_step(
        &mut self,
        networks: &NominalNetworks,
        batch: &Batch,
        index: &Tensor,
        columns: EstimatorColumns,
        stats: &mut UpdateStats,
    ) {
        let histories = batch.histories.index_select(0, index);
        let next = batch.next_critic.index_select(0, index);
        let (offset, size) = columns.privileged_frame;
        let target_input = next.narrow(1, offset, size);
        let velocity_target = next.narrow(1, columns.velocity, 3);
        tch::no_grad(|| {
            let normalised = normalise(&networks.prototypes);
            let mut prototypes = networks.prototypes.shallow_clone();
            prototypes.copy_(&normalised);
        });
        let (velocity, latent) = networks.encode(&histories);
        let target_latent = normalise(&networks.target.forward(&target_input));
        let estimation = (&velocity - &velocity_target).pow_tensor_scalar(2).mean(Kind::Float);
        let swap = him::swap_loss(
            &latent,
            &target_latent,
            &networks.prototypes,
            self.him.temperature,
            self.him.sinkhorn_epsilon,
            self.him.sinkhorn_iterations,
        );
        let loss = &estimation + &swap;
        self.estimator_optimiser.zero_grad();
        loss.backward();
        let learning_rate = self.him.learning_rate.unwrap_or(self.learning_rate);
        self.estimator_optimiser.step_clipped(self.him.max_grad_norm, learning_rate);
        stats.estimation_loss += estimation.double_value(&[]);
        stats.swap_loss += swap.double_value(&[]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(values: &[f32]) -> Tensor {
        Tensor::from_slice(values)
    }

    #[test]
    fn clipped_surrogate_by_hand() {
        // A = [1, -1, 2], r = [1.5, 0.5, 1.1], clip 0.2:
        // sample 1: max(-1.5, -1.2) = -1.2; sample 2: max(0.5, 0.8) = 0.8; sample 3: max(-2.2, -2.2) = -2.2
        let loss = clipped_surrogate_loss(&tensor(&[1.0, -1.0, 2.0]), &tensor(&[1.5, 0.5, 1.1]), 0.2).double_value(&[]);
        assert!((loss - (-1.2 + 0.8 - 2.2) / 3.0).abs() < 1e-6, "{loss}");
    }

    #[test]
    fn explained_variance_by_hand() {
        // Returns 1, 2, 3 (variance 2/3); values 1, 2, 2 leave errors 0, 0, 1 (variance 2/9): 1 - 1/3.
        let explained = explained_variance(&[1.0, 2.0, 2.0], &[1.0, 2.0, 3.0]);
        assert!((explained - 2.0 / 3.0).abs() < 1e-12, "{explained}");
        assert_eq!(explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        // A constant value explains nothing; constant returns have no variance to explain.
        assert!(explained_variance(&[2.0; 3], &[1.0, 2.0, 3.0]).abs() < 1e-12);
        assert!(explained_variance(&[0.0; 2], &[1.0, 1.0]).is_nan());
    }

    #[test]
    fn clipped_value_loss_by_hand() {
        // V = [1.0, 3.0], V_old = [0.5, 2.0], R = [2.0, 2.0], clip 0.2:
        // sample 1: (1 - 2)^2 = 1, clipped 0.7 -> (0.7 - 2)^2 = 1.69 -> 1.69
        // sample 2: (3 - 2)^2 = 1, clipped 2.2 -> 0.04 -> 1
        let (values, old, returns) = (tensor(&[1.0, 3.0]), tensor(&[0.5, 2.0]), tensor(&[2.0, 2.0]));
        let clipped = value_loss(&values, &old, &returns, Some(0.2)).double_value(&[]);
        assert!((clipped - (1.69 + 1.0) / 2.0).abs() < 1e-6, "{clipped}");
        let plain = value_loss(&values, &old, &returns, None).double_value(&[]);
        assert!((plain - 1.0).abs() < 1e-6);
    }

    const RSL_RL: [f64; 2] = [1e-5, 1e-2];

    /// Runs one update of `minibatches` x 1 epoch on a random nominal batch and returns the final rate.
    fn update_with_step_kl(desired_kl: f64) -> (f64, UpdateStats) {
        use rand::SeedableRng;
        let config = thermoloco_core::TrainConfig::default();
        let sizes = crate::bench::sizes(&config);
        let networks = NominalNetworks::new(sizes.clone(), 1.0, Device::Cpu);
        let ppo_config =
            PpoConfig { epochs: 1, minibatches: 3, desired_kl, kl_measure: KlMeasure::Step, ..PpoConfig::default() };
        let mut ppo = Ppo::new(ppo_config, config.him.clone(), &networks);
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

    #[test]
    fn gaussian_entropy_by_hand() {
        // std 1 and 2 in two dimensions: (0 + ln 2) + 2 * (1/2 + ln(2 pi) / 2) = 0.693147 + 2.837877.
        let entropy = gaussian_entropy(&tensor(&[1.0, 2.0]).view([1, 2])).double_value(&[0]);
        assert!((entropy - 3.531024).abs() < 1e-5, "{entropy}");
    }

    #[test]
    fn gaussian_kl_by_hand() {
        // Dimension 1: same mean, std 1 -> 2: ln(2 + 1e-5) + 1 / 8 - 1/2 = 0.318152.
        // Dimension 2: mean 0 -> 1, std 1 -> 1: ln(1 + 1e-5) + (1 + 1) / 2 - 1/2 = 0.500010.
        let old_means = tensor(&[0.0, 0.0]).view([1, 2]);
        let old_std = tensor(&[1.0, 1.0]).view([1, 2]);
        let means = tensor(&[0.0, 1.0]).view([1, 2]);
        let std = tensor(&[2.0, 1.0]).view([1, 2]);
        let kl = gaussian_kl(&old_means, &old_std, &means, &std);
        assert!((kl - (0.318152 + 0.500010)).abs() < 1e-5, "{kl}");
        // Identical policies: only the 1e-5 guard, 2 x ln(1 + 1e-5).
        let same = gaussian_kl(&old_means, &old_std, &old_means, &old_std);
        assert!((same - 2.0 * 1e-5).abs() < 1e-7, "{same}");
    }
}
