//! The sections of a training config, one typed struct each with a doc line per field.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use thermoloco_envs::checks::{at_least_one, fraction, layers, non_negative, positive, within};

use crate::error::{invalid, Result};

/// Network sizes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    /// Actor hidden sizes ([512, 256, 128]).
    pub actor_hidden: Vec<usize>,
    /// Critic hidden sizes ([512, 256, 128]).
    pub critic_hidden: Vec<usize>,
    /// Encoder hidden sizes ([128, 64], HIMLoco).
    pub encoder_hidden: Vec<usize>,
}

impl NetworkConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        layers("networks.actor_hidden", &self.actor_hidden)?;
        layers("networks.critic_hidden", &self.critic_hidden)?;
        if self.encoder_hidden.contains(&0) {
            return Err(invalid("networks.encoder_hidden", "no layer may have size 0"));
        }
        Ok(())
    }
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self { actor_hidden: vec![512, 256, 128], critic_hidden: vec![512, 256, 128], encoder_hidden: vec![128, 64] }
    }
}

/// Curricula owned by the learner (legged_gym / HIMLoco rules: promotion past half a tile, demotion
/// below half the commanded distance, vx widened when tracking reaches 80 % of its maximum).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CurriculumConfig {
    /// Move envs between terrain levels by distance walked.
    pub terrain: bool,
    /// Widen the vx command range when tracking is good.
    pub commands: bool,
    /// Tracking fraction (sum of tracking_lin_vel / its maximum) that widens the range (0.8).
    pub command_threshold: f32,
    /// Widening step of each end of the vx range, m/s (0.5 legged_gym; HIMLoco 0.2).
    pub command_step: f32,
    /// Largest |vx| the curriculum reaches, m/s (2.0, paper).
    pub max_lin_vel_x: f32,
}

impl CurriculumConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        fraction("curriculum.command_threshold", self.command_threshold)?;
        positive("curriculum.command_step", self.command_step)?;
        positive("curriculum.max_lin_vel_x", self.max_lin_vel_x)?;
        Ok(())
    }
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        Self { terrain: true, commands: true, command_threshold: 0.8, command_step: 0.5, max_lin_vel_x: 2.0 }
    }
}

/// PPO hyper-parameters (rsl_rl / legged_gym defaults; each field's doc gives its value).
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
    /// Which KL the adaptive schedule reads (`collection`, rsl_rl's).
    pub kl_measure: KlMeasure,
    /// Discount (0.99).
    pub gamma: f32,
    /// GAE lambda (0.95).
    pub lambda: f32,
    /// Surrogate clip (0.2).
    pub clip: f64,
    /// Value loss coefficient (1.0).
    pub value_coefficient: f64,
    /// Entropy coefficient of the nominal and MTP stages (0.01; the residual stage's is
    /// `residual.entropy_coefficient`).
    pub entropy_coefficient: f64,
    /// Global grad-norm clip of the policy (1.0).
    pub max_grad_norm: f64,
    /// Initial action std (1.0).
    pub initial_std: f64,
    /// Clip the value loss like the surrogate.
    pub clipped_value_loss: bool,
    /// Which stages' critics learn returns normalised by their running mean and std (rl_games'
    /// `normalize_value`, Sample Factory's `normalize_returns`) rather than raw returns (rsl_rl):
    /// `thermal_reward` (those whose reward has R_th: the residual and the MTP fine-tuning),
    /// `always` or `never`.
    pub value_normalisation: ValueNormalisation,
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
            kl_measure: KlMeasure::Collection,
            gamma: 0.99,
            lambda: 0.95,
            clip: 0.2,
            value_coefficient: 1.0,
            entropy_coefficient: 0.01,
            max_grad_norm: 1.0,
            initial_std: 1.0,
            clipped_value_loss: true,
            value_normalisation: ValueNormalisation::ThermalReward,
        }
    }
}

/// Where the critic learns normalised value targets.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ValueNormalisation {
    /// Raw returns in every stage (rsl_rl).
    Never,
    /// Normalised in the stages whose reward has R_th (returns in the hundreds; RESULTS.md,
    /// section 11), raw in the others.
    #[default]
    ThermalReward,
    /// Normalised in every stage.
    Always,
}

/// The KL the adaptive learning rate is set from, per minibatch.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum KlMeasure {
    /// rsl_rl's: the current policy against the collecting one, before the minibatch's step.
    #[default]
    Collection,
    /// The policy before against after the minibatch's PPO and estimator steps, on that minibatch;
    /// the rate it sets applies from the next step.
    Step,
}

/// HIM estimator hyper-parameters (HIMLoco's; each field's doc gives its value).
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
    /// The estimator's own fixed learning rate; unset (HIMLoco): PPO's current adaptive rate.
    pub learning_rate: Option<f64>,
}

impl PpoConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        at_least_one("ppo.steps_per_env", self.steps_per_env)?;
        at_least_one("ppo.epochs", self.epochs)?;
        at_least_one("ppo.minibatches", self.minibatches)?;
        positive("ppo.learning_rate", self.learning_rate)?;
        positive("ppo.desired_kl", self.desired_kl)?;
        let [floor, ceiling] = self.learning_rate_bounds;
        if !(floor.is_finite() && ceiling.is_finite() && floor > 0.0 && floor <= ceiling) {
            return Err(invalid(
                "ppo.learning_rate_bounds",
                format!("must be 0 < floor <= ceiling, got [{floor}, {ceiling}]"),
            ));
        }
        within("ppo.gamma", self.gamma, 0.0, 1.0)?;
        within("ppo.lambda", self.lambda, 0.0, 1.0)?;
        positive("ppo.clip", self.clip)?;
        non_negative("ppo.value_coefficient", self.value_coefficient)?;
        non_negative("ppo.entropy_coefficient", self.entropy_coefficient)?;
        positive("ppo.max_grad_norm", self.max_grad_norm)?;
        positive("ppo.initial_std", self.initial_std)?;
        Ok(())
    }
}

impl HimConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        at_least_one("him.prototypes", self.prototypes)?;
        positive("him.temperature", self.temperature)?;
        positive("him.sinkhorn_epsilon", self.sinkhorn_epsilon)?;
        at_least_one("him.sinkhorn_iterations", self.sinkhorn_iterations)?;
        positive("him.max_grad_norm", self.max_grad_norm)?;
        if let Some(learning_rate) = self.learning_rate {
            positive("him.learning_rate", learning_rate)?;
        }
        Ok(())
    }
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
            learning_rate: None,
        }
    }
}

/// Settings of the actor protocol on the learner's side.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RemoteConfig {
    /// Fraction of the live actors' envs whose rollouts end the wait (1.0: every live actor).
    pub min_fraction: f64,
    /// Seconds after which the learner goes on with the rollouts that are complete (30).
    pub deadline_s: f64,
    /// Heartbeat interval actors are asked to keep, ms (500).
    pub heartbeat_interval_ms: u32,
    /// An actor silent this long is dropped and its envs freed, s (3).
    pub heartbeat_timeout_s: f64,
    /// Most actors registered at once (64).
    pub max_actors: usize,
    /// Largest gRPC message either side accepts, bytes (4 MiB); chunks stay below it.
    pub max_message_bytes: usize,
    /// Most policy versions a rollout may lag and still be used (0: synchronous PPO).
    pub max_policy_lag: u64,
    /// Most bytes of one actor's chunks held before its rollout completes (256 MiB).
    pub max_buffered_bytes: usize,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self {
            min_fraction: 1.0,
            deadline_s: 30.0,
            heartbeat_interval_ms: 500,
            heartbeat_timeout_s: 3.0,
            max_actors: 64,
            max_message_bytes: 4 * 1024 * 1024,
            max_policy_lag: 0,
            max_buffered_bytes: 256 * 1024 * 1024,
        }
    }
}

impl RemoteConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        fraction("remote.min_fraction", self.min_fraction)?;
        positive("remote.deadline_s", self.deadline_s)?;
        positive("remote.heartbeat_timeout_s", self.heartbeat_timeout_s)?;
        if self.heartbeat_interval_ms == 0 || f64::from(self.heartbeat_interval_ms) / 1000.0 >= self.heartbeat_timeout_s
        {
            return Err(invalid(
                "remote.heartbeat_interval_ms",
                "must be positive and shorter than the heartbeat timeout",
            ));
        }
        at_least_one("remote.max_actors", self.max_actors)?;
        if self.max_message_bytes < 64 * 1024 {
            return Err(invalid(
                "remote.max_message_bytes",
                format!("must be at least 64 KiB, got {}", self.max_message_bytes),
            ));
        }
        if self.max_buffered_bytes < self.max_message_bytes {
            return Err(invalid("remote.max_buffered_bytes", "must be at least remote.max_message_bytes"));
        }
        Ok(())
    }
}

/// The residual stage (paper III-C): residual policy on the frozen nominal.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ResidualConfig {
    /// Checkpoint folder of the trained nominal policy (frozen; acts with its mean).
    pub nominal_checkpoint: Option<PathBuf>,
    /// Initial residual std (0.15: small, so that training starts from the nominal behaviour; with
    /// action scale 0.25 it perturbs joint targets by about 0.04 rad).
    pub initial_std: f64,
    /// Residual actor hidden sizes ([512, 256, 128]).
    pub actor_hidden: Vec<usize>,
    /// Envs in the residual stage, if different from `env.num_envs` (paper: 16384).
    pub num_envs: Option<usize>,
    /// Entropy coefficient of the residual stage, in place of `ppo.entropy_coefficient` (0: under
    /// rsl_rl's 0.01 the residual's std grew until the robot stood still; RESULTS.md, section 13).
    pub entropy_coefficient: f64,
}

impl Default for ResidualConfig {
    fn default() -> Self {
        Self {
            nominal_checkpoint: None,
            initial_std: 0.15,
            actor_hidden: vec![512, 256, 128],
            num_envs: None,
            entropy_coefficient: 0.0,
        }
    }
}

/// Sample budgets of the stages; iterations follow from envs x steps per env.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// Nominal stage samples (paper: 6000 iterations x 4096 envs x 24 steps).
    pub nominal_samples: u64,
    /// Residual stage samples.
    pub residual_samples: u64,
    /// MTP stage samples (paper: 6000 iterations on the terrain curriculum).
    pub mtp_samples: u64,
    /// MTP fine-tuning samples (R_th on nearly flat terrain).
    pub mtp_finetune_samples: u64,
}

impl Default for BudgetConfig {
    fn default() -> Self {
        Self {
            nominal_samples: 50_000_000,
            residual_samples: 20_000_000,
            mtp_samples: 50_000_000,
            mtp_finetune_samples: 10_000_000,
        }
    }
}
