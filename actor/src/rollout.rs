//! The rollout worker: steps a `VecEnv` with the pure-Rust policy and records what PPO needs.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::{EpisodeReport, VecEnv};

use crate::acting::{fill_latent, ActingPolicy};
use crate::error::Result;
use crate::policy::gaussian_log_prob;

/// Salt of the action-noise stream's seed.
const ACTION_NOISE_SALT: u64 = 0x5eed_ac70;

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
        Self { envs, rng: ChaCha8Rng::seed_from_u64(seed ^ ACTION_NOISE_SALT) }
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
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ ACTION_NOISE_SALT);
    }

    /// Collects `steps` policy steps with `policy`; `deterministic` acts with the means
    /// (evaluation). `after_step(rollout, steps_done)` is called after each step, so that the steps
    /// so far can be sent while the next ones are simulated (pass `&mut |_, _| {}` otherwise).
    ///
    /// In stage 2 the frozen nominal acts with its mean and the residual samples its correction;
    /// the critic rows get the frozen encoder's latent (`ActingPolicy::critic_latent`), and where an
    /// episode ended, the terminal critic row gets the latent of the history it ended with (the new
    /// episode's history only starts the next step).
    pub fn collect(
        &mut self,
        policy: &ActingPolicy,
        steps: usize,
        deterministic: bool,
        after_step: &mut dyn FnMut(&Rollout, usize),
    ) -> Result<Rollout> {
        let count = self.envs.num_envs();
        let layout = self.envs.layout().clone();
        let critic_size = layout.critic_size;
        let history_size = layout.history_size;
        let critic_latent = layout.critic_block("latent").map(|(offset, _)| offset);
        let mut rollout = Rollout { steps, envs: count, std: policy.std().to_vec(), ..Rollout::default() };
        rollout.histories.reserve(steps * count * layout.actor_size.max(history_size));
        rollout.critic.reserve(steps * count * critic_size);
        for step in 0..steps {
            let buffers = self.envs.buffers();
            let acted = policy.act(&buffers.histories, &buffers.residual, count);
            match &acted.inputs {
                Some(inputs) => rollout.histories.extend_from_slice(inputs),
                None => rollout.histories.extend_from_slice(&buffers.histories),
            }
            let start = rollout.critic.len();
            rollout.critic.extend_from_slice(&buffers.critic);
            if let (Some(latent), Some(offset)) = (&acted.latent, critic_latent) {
                fill_latent(&mut rollout.critic[start..], critic_size, offset, latent);
            }
            let actions = self.sample(&acted.mean, policy.std(), deterministic, &mut rollout.log_probs);
            let buffers = match &acted.nominal {
                Some(nominal) => self.envs.step(nominal, Some(&actions))?,
                None => self.envs.step(&actions, None)?,
            };
            rollout.rewards.extend_from_slice(&buffers.rewards);
            rollout.dones.extend_from_slice(&buffers.dones);
            rollout.time_outs.extend_from_slice(&buffers.time_outs);
            let start = rollout.next_critic.len();
            let mut next_histories = Vec::new();
            for env in 0..count {
                let ended = buffers.dones[env] == 1;
                let critic = if ended { &buffers.terminal_critic } else { &buffers.critic };
                rollout.next_critic.extend_from_slice(&critic[env * critic_size..(env + 1) * critic_size]);
                if critic_latent.is_some() {
                    let history = if ended { &buffers.terminal_histories } else { &buffers.histories };
                    next_histories.extend_from_slice(&history[env * history_size..(env + 1) * history_size]);
                }
            }
            if let (Some(latent), Some(offset)) = (policy.critic_latent(&next_histories, count), critic_latent) {
                fill_latent(&mut rollout.next_critic[start..], critic_size, offset, &latent);
            }
            rollout.actions.extend_from_slice(&actions);
            rollout.means.extend_from_slice(&acted.mean);
            rollout.reports.extend(self.envs.drain_reports());
            after_step(&rollout, step + 1);
        }
        let buffers = self.envs.buffers();
        rollout.last_critic = buffers.critic.clone();
        if let (Some(latent), Some(offset)) = (policy.critic_latent(&buffers.histories, count), critic_latent) {
            fill_latent(&mut rollout.last_critic, critic_size, offset, &latent);
        }
        Ok(rollout)
    }
}
