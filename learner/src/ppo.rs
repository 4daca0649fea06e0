//! PPO as rsl_rl v1 (clipped surrogate, clipped value loss, entropy bonus, adaptive-KL learning rate,
//! grad-norm clipping) plus one HIM estimator step per minibatch (HIMLoco `him_ppo.py`).

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::Module;
use tch::{Kind, Tensor};

use crate::adam::Adam;
use crate::him;
use crate::networks::{normalise, ActorCritic, NominalNetworks};
use crate::returns::adapt_learning_rate;

/// PPO hyper-parameters (rsl_rl / legged_gym defaults, FACTS.md section 2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Policy steps per env per iteration (24 legged_gym; HIMLoco 100).
    pub steps_per_env: usize,
    /// Learning epochs per iteration (5).
    pub epochs: usize,
    /// Minibatches per epoch (4).
    pub minibatches: usize,
    /// Initial learning rate (1e-3).
    pub learning_rate: f64,
    /// Adapt the learning rate to the KL (rsl_rl `schedule = adaptive`).
    pub adaptive_learning_rate: bool,
    /// Desired KL of the adaptive schedule (0.01).
    pub desired_kl: f64,
    /// Floor and ceiling of the adaptive schedule ([1e-5, 1e-2], rsl_rl's).
    pub learning_rate_bounds: [f64; 2],
    /// Discount (0.99).
    pub gamma: f32,
    /// GAE lambda (0.95).
    pub lambda: f32,
    /// Surrogate clip (0.2).
    pub clip: f64,
    /// Value loss coefficient (1.0).
    pub value_coefficient: f64,
    /// Entropy coefficient (0.01).
    pub entropy_coefficient: f64,
    /// Global grad-norm clip of the policy (1.0).
    pub max_grad_norm: f64,
    /// Initial action std (1.0).
    pub initial_std: f64,
    /// Clip the value loss like the surrogate.
    pub clipped_value_loss: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            steps_per_env: 24,
            epochs: 5,
            minibatches: 4,
            learning_rate: 1e-3,
            adaptive_learning_rate: true,
            desired_kl: 0.01,
            learning_rate_bounds: [1e-5, 1e-2],
            gamma: 0.99,
            lambda: 0.95,
            clip: 0.2,
            value_coefficient: 1.0,
            entropy_coefficient: 0.01,
            max_grad_norm: 1.0,
            initial_std: 1.0,
            clipped_value_loss: true,
        }
    }
}

/// HIM estimator hyper-parameters (FACTS.md section 3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HimConfig {
    /// Number of prototypes (32).
    pub prototypes: usize,
    /// Softmax temperature (3.0).
    pub temperature: f64,
    /// Sinkhorn epsilon (0.05).
    pub sinkhorn_epsilon: f64,
    /// Sinkhorn iterations (3).
    pub sinkhorn_iterations: usize,
    /// Estimator grad-norm clip (10).
    pub max_grad_norm: f64,
    /// Train the estimator (off for ablations).
    pub enabled: bool,
}

impl Default for HimConfig {
    fn default() -> Self {
        Self {
            prototypes: 32,
            temperature: 3.0,
            sinkhorn_epsilon: 0.05,
            sinkhorn_iterations: 3,
            max_grad_norm: 10.0,
            enabled: true,
        }
    }
}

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
    /// Estimator velocity MSE.
    pub estimation_loss: f64,
    /// Estimator swap loss.
    pub swap_loss: f64,
    /// Learning rate after the update.
    pub learning_rate: f64,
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
                self.policy_step(networks, batch, &index, &mut stats);
                if let (true, Some(estimator)) = (self.him.enabled, networks.estimator()) {
                    self.estimator_step(estimator, batch, &index, columns, &mut stats);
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
        ] {
            *value /= count;
        }
        stats.learning_rate = self.learning_rate;
        stats
    }

    fn policy_step(&mut self, networks: &dyn ActorCritic, batch: &Batch, index: &Tensor, stats: &mut UpdateStats) {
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
        let entropy = (std.log() + 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln()).sum_dim_intlist(
            [1i64].as_slice(),
            false,
            Kind::Float,
        );
        if config.adaptive_learning_rate {
            let kl = tch::no_grad(|| {
                let old_std = batch.old_std.unsqueeze(0).expand_as(&means);
                let term = (&std / &old_std + 1e-5).log()
                    + (old_std.pow_tensor_scalar(2) + (&old_means - &means).pow_tensor_scalar(2))
                        / (std.pow_tensor_scalar(2) * 2.0)
                    - 0.5;
                term.sum_dim_intlist([-1i64].as_slice(), false, Kind::Float).mean(Kind::Float).double_value(&[])
            });
            tracing::debug!(kl, learning_rate = self.learning_rate, "minibatch kl before its step");
            self.learning_rate =
                adapt_learning_rate(self.learning_rate, kl, config.desired_kl, config.learning_rate_bounds);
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
        stats.entropy += entropy_mean.double_value(&[]);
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
            let _ = prototypes.copy_(&normalised);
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
        self.estimator_optimiser.step_clipped(self.him.max_grad_norm, self.learning_rate);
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
}
