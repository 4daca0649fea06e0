//! The rollout worker: steps a `VecEnv` with the pure-Rust policy and records what PPO needs.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::{EpisodeReport, VecEnv};

use crate::error::Result;
use crate::policy::{gaussian_log_prob, NominalPolicy, ResidualPolicy};

/// One rollout of `steps` policy steps of `envs` envs, time-major ([T, N, ...]) flat buffers.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    /// Policy steps.
    pub steps: usize,
    /// Envs.
    pub envs: usize,
    /// Actor inputs before each step, shape [T, N, input]: encoder histories in the nominal and MTP
    /// stages, residual observations (latent filled) in stage 2.
    pub histories: Vec<f32>,
    /// Critic observations before each step (latent filled in stage 2), shape [T, N, critic].
    pub critic: Vec<f32>,
    /// Critic observations after each step (the terminal one where the episode ended), shape [T, N, critic].
    pub next_critic: Vec<f32>,
    /// Sampled raw actions (residual actions in stage 2), shape [T, N, 12].
    pub actions: Vec<f32>,
    /// Action means, shape [T, N, 12].
    pub means: Vec<f32>,
    /// Log-probabilities of the actions, shape [T, N].
    pub log_probs: Vec<f32>,
    /// Rewards, shape [T, N].
    pub rewards: Vec<f32>,
    /// 1 where the episode ended at the step, shape [T, N].
    pub dones: Vec<u8>,
    /// 1 where it ended by time-out, shape [T, N].
    pub time_outs: Vec<u8>,
    /// Critic observations after the last step (bootstrap), shape [N, critic].
    pub last_critic: Vec<f32>,
    /// Action std used, shape [12].
    pub std: Vec<f32>,
    /// Episodes that ended during the rollout.
    pub reports: Vec<EpisodeReport>,
}

/// Steps envs with a policy; owns the action-noise stream.
pub struct RolloutWorker {
    /// The envs.
    pub envs: VecEnv,
    rng: ChaCha8Rng,
}

impl RolloutWorker {
    /// A worker over `envs` with action noise seeded by `seed`.
    pub fn new(envs: VecEnv, seed: u64) -> Self {
        Self { envs, rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ac70) }
    }

    /// Actions around `means` [N, 12] with `std` (the means themselves when `deterministic`); pushes
    /// each env's log-probability.
    fn sample(&mut self, means: &[f32], std: &[f32], deterministic: bool, log_probs: &mut Vec<f32>) -> Vec<f32> {
        let mut actions = means.to_vec();
        if !deterministic {
            for (index, action) in actions.iter_mut().enumerate() {
                let noise: f32 = StandardNormal.sample(&mut self.rng);
                *action += std[index % NUM_JOINTS] * noise;
            }
        }
        for (action, mean) in actions.chunks_exact(NUM_JOINTS).zip(means.chunks_exact(NUM_JOINTS)) {
            log_probs.push(gaussian_log_prob(action, mean, std));
        }
        actions
    }

    /// Restarts the action-noise stream from `seed` (the learner reseeds per iteration, so that a
    /// resumed run draws the same noise as a straight one).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ac70);
    }

    /// Collects `steps` policy steps; `deterministic` acts with the means (evaluation).
    pub fn collect(&mut self, policy: &NominalPolicy, steps: usize, deterministic: bool) -> Result<Rollout> {
        self.collect_streaming(policy, steps, deterministic, &mut |_, _| {})
    }

    /// [`Self::collect`], calling `after_step(rollout, steps_done)` after each step, so that the
    /// steps so far can be sent while the next ones are simulated.
    pub fn collect_streaming(
        &mut self,
        policy: &NominalPolicy,
        steps: usize,
        deterministic: bool,
        after_step: &mut dyn FnMut(&Rollout, usize),
    ) -> Result<Rollout> {
        let count = self.envs.num_envs();
        let layout = self.envs.layout().clone();
        let mut rollout = Rollout { steps, envs: count, std: policy.std.clone(), ..Rollout::default() };
        rollout.histories.reserve(steps * count * layout.history_size);
        rollout.critic.reserve(steps * count * layout.critic_size);
        for step in 0..steps {
            let buffers = self.envs.buffers();
            rollout.histories.extend_from_slice(&buffers.histories);
            rollout.critic.extend_from_slice(&buffers.critic);
            let output = policy.forward(&buffers.histories, count);
            let actions = self.sample(&output.mean, &policy.std, deterministic, &mut rollout.log_probs);
            let buffers = self.envs.step(&actions, None)?;
            rollout.rewards.extend_from_slice(&buffers.rewards);
            rollout.dones.extend_from_slice(&buffers.dones);
            rollout.time_outs.extend_from_slice(&buffers.time_outs);
            let critic_size = layout.critic_size;
            for env in 0..count {
                let source = if buffers.dones[env] == 1 { &buffers.terminal_critic } else { &buffers.critic };
                rollout.next_critic.extend_from_slice(&source[env * critic_size..(env + 1) * critic_size]);
            }
            rollout.actions.extend_from_slice(&actions);
            rollout.means.extend_from_slice(&output.mean);
            rollout.reports.extend(self.envs.drain_reports());
            after_step(&rollout, step + 1);
        }
        rollout.last_critic = self.envs.buffers().critic.clone();
        Ok(rollout)
    }
}

impl RolloutWorker {
    /// Stage 2: the frozen nominal acts with its mean, the residual policy samples its correction.
    pub fn collect_residual(&mut self, policy: &ResidualPolicy, steps: usize, deterministic: bool) -> Result<Rollout> {
        self.collect_residual_streaming(policy, steps, deterministic, &mut |_, _| {})
    }

    /// [`Self::collect_residual`] with an `after_step(rollout, steps_done)` call after each step.
    pub fn collect_residual_streaming(
        &mut self,
        policy: &ResidualPolicy,
        steps: usize,
        deterministic: bool,
        after_step: &mut dyn FnMut(&Rollout, usize),
    ) -> Result<Rollout> {
        let count = self.envs.num_envs();
        let layout = self.envs.layout().clone();
        let (critic_latent, _) = layout.critic_block("latent").expect("the residual critic has a latent block");
        let mut rollout = Rollout { steps, envs: count, std: policy.std.clone(), ..Rollout::default() };
        let critic_size = layout.critic_size;
        let fill_critic = |critic: &[f32], latent: &[f32]| -> Vec<f32> {
            let mut filled = critic.to_vec();
            for (row, z) in filled.chunks_exact_mut(critic_size).zip(latent.chunks_exact(16)) {
                row[critic_latent..critic_latent + 16].copy_from_slice(z);
            }
            filled
        };
        for step in 0..steps {
            let buffers = self.envs.buffers();
            let output = policy.forward(&buffers.histories, &buffers.residual, count);
            rollout.histories.extend_from_slice(&output.inputs);
            rollout.critic.extend(fill_critic(&buffers.critic, &output.latent));
            let actions = self.sample(&output.mean, &policy.std, deterministic, &mut rollout.log_probs);
            let buffers = self.envs.step(&output.nominal, Some(&actions))?;
            rollout.rewards.extend_from_slice(&buffers.rewards);
            rollout.dones.extend_from_slice(&buffers.dones);
            rollout.time_outs.extend_from_slice(&buffers.time_outs);
            // Next critic inputs get the latent of the next histories; where the episode ended, the
            // terminal critic input gets the latent of the history it ended with (the new episode's
            // history only starts the next step).
            let history_size = layout.history_size;
            let mut next = Vec::with_capacity(count * critic_size);
            let mut next_histories = Vec::with_capacity(count * history_size);
            for env in 0..count {
                let ended = buffers.dones[env] == 1;
                let critic = if ended { &buffers.terminal_critic } else { &buffers.critic };
                next.extend_from_slice(&critic[env * critic_size..(env + 1) * critic_size]);
                let history = if ended { &buffers.terminal_histories } else { &buffers.histories };
                next_histories.extend_from_slice(&history[env * history_size..(env + 1) * history_size]);
            }
            let next_latent = policy.nominal.encode(&next_histories, count).1;
            rollout.next_critic.extend(fill_critic(&next, &next_latent));
            rollout.actions.extend_from_slice(&actions);
            rollout.means.extend_from_slice(&output.mean);
            rollout.reports.extend(self.envs.drain_reports());
            after_step(&rollout, step + 1);
        }
        let buffers = self.envs.buffers();
        let latent = policy.nominal.encode(&buffers.histories, count).1;
        rollout.last_critic = fill_critic(&buffers.critic, &latent);
        Ok(rollout)
    }
}
