//! PPO as rsl_rl v1 (clipped surrogate, clipped value loss, entropy bonus, adaptive-KL learning rate,
//! grad-norm clipping) plus one HIM estimator step per minibatch (HIMLoco `him_ppo.py`).

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::nn::Module;
use tch::{Kind, Tensor};
use thermoloco_core::config::{HimConfig, KlMeasure, PpoConfig};
use thermoloco_core::value_targets::ValueTargetStatistics;

use tch::Device;
use thermoloco_actor::Rollout;
use thermoloco_envs::layout::NUM_JOINTS;

use crate::adam::Adam;
use crate::him;
pub use crate::losses::{
    adapt_learning_rate, clipped_surrogate_loss, explained_variance, gaussian_entropy, gaussian_kl, gaussian_log_prob,
    value_loss,
};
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
    /// Value targets [B]: the returns, normalised where the critic learns normalised values.
    pub returns: Tensor,
    /// Critic outputs at collection [B] (normalised where the targets are).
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

/// Columns of the critic observation used by the estimator: next privileged frame and velocity target.
#[derive(Debug, Clone, Copy)]
pub struct EstimatorColumns {
    /// Offset and size of the target encoder's input (frame without commands + lin vel).
    pub privileged_frame: (i64, i64),
    /// Offset of the base linear velocity (3 values).
    pub velocity: i64,
}

impl EstimatorColumns {
    /// The columns in `layout`'s critic input: the frame after its 3 commands (the base velocity
    /// follows it), and the base velocity (offset 45 where the critic has no privileged tail).
    pub fn of(layout: &thermoloco_envs::ObservationLayout) -> Self {
        Self {
            privileged_frame: (3, layout.frame_size as i64),
            velocity: layout.critic_block("base_lin_vel").map(|(offset, _)| offset as i64).unwrap_or(45),
        }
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
    /// Running statistics of the value targets (`Some` where the critic learns normalised ones).
    pub value_targets: Option<ValueTargetStatistics>,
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
    /// Running statistics of the value targets, where the critic learns normalised ones.
    pub value_targets: Option<ValueTargetStatistics>,
}

impl Ppo {
    /// Optimisers over the networks' parameters; fresh value target statistics where the critic
    /// learns normalised targets (`normalise_value_targets`, `TrainConfig::normalises_value_targets`).
    pub fn new(config: PpoConfig, him: HimConfig, networks: &dyn ActorCritic, normalise_value_targets: bool) -> Self {
        let (policy, estimator): (Vec<_>, Vec<_>) =
            networks.variables().into_iter().partition(|(name, _)| networks.is_policy_parameter(name));
        let learning_rate = config.learning_rate;
        let value_targets = normalise_value_targets.then(ValueTargetStatistics::default);
        Self {
            config,
            him,
            policy_optimiser: Adam::new(policy),
            estimator_optimiser: Adam::new(estimator),
            learning_rate,
            value_targets,
        }
    }

    /// What a checkpoint keeps of the algorithm besides the tensors.
    pub fn state(&self) -> PpoState {
        PpoState {
            learning_rate: self.learning_rate,
            policy_adam_steps: self.policy_optimiser.steps,
            estimator_adam_steps: self.estimator_optimiser.steps,
            value_targets: self.value_targets,
        }
    }

    /// Restores what [`Self::state`] returned (the Adam moments travel with the tensors).
    pub fn restore(&mut self, state: &PpoState) {
        self.learning_rate = state.learning_rate;
        self.policy_optimiser.steps = state.policy_adam_steps;
        self.estimator_optimiser.steps = state.estimator_adam_steps;
        self.value_targets = state.value_targets;
    }

    /// The training batch of `rollout` on the networks' device: values from the critic, GAE with
    /// time-out bootstrapping, advantages normalised over the batch. Where the critic learns
    /// normalised values, its outputs are de-normalised for GAE, then the statistics take in the
    /// returns and the targets are normalised by them (Sample Factory's order).
    pub fn batch(&mut self, networks: &dyn ActorCritic, rollout: &Rollout) -> Batch {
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
        let in_reward_units = |mut outputs: Vec<f32>| {
            if let Some(statistics) = &self.value_targets {
                statistics.denormalise(&mut outputs);
            }
            outputs
        };
        let outputs = values_of(&critic);
        let values = in_reward_units(outputs.clone());
        let last_values = in_reward_units(values_of(&to_tensor(&rollout.last_critic, critic_size)));
        let timeout_values = in_reward_units(values_of(&next_critic));
        let (mut advantages, mut returns) = returns::gae(&GaeInputs {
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
        let explained_variance = explained_variance(&values, &returns);
        if let Some(statistics) = self.value_targets.as_mut() {
            statistics.update(&returns);
            statistics.normalise(&mut returns);
        }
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
            values: Tensor::from_slice(&outputs).to_device(device),
            explained_variance,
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
mod tests;
