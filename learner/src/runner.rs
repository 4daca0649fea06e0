//! The training loop, a short sequence of named steps as in rsl_rl's `OnPolicyRunner.learn`:
//! broadcast weights, collect, compute returns, update, curricula, log, checkpoint.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Device, Tensor};
use thermoloco_actor::{NamedTensors, NominalPolicy, PolicyShape, ResidualPolicy, Rollout, RolloutWorker};
use thermoloco_envs::{EnvConfig, EpisodeReport, Stage, VecEnv};

use crate::checkpoint::{self, Checkpoint, CheckpointMeta};
use crate::config::TrainConfig;
use crate::curriculum::{track_lin_frac, CurriculumContext, CurriculumState};
use crate::error::{invalid, Result};
use crate::networks::{ActorCritic, NetworkSizes, NominalNetworks, ResidualNetworks, ResidualSizes};
use crate::ppo::{Batch, EstimatorColumns, Ppo, UpdateStats};
use crate::returns;
use crate::weights;

/// What one iteration reports.
#[derive(Debug, Clone, Serialize)]
pub struct IterationLog {
    /// Iterations completed.
    pub iteration: usize,
    /// Samples so far.
    pub samples: u64,
    /// Wall time so far, s.
    pub wall_time_s: f64,
    /// Samples per second of this iteration.
    pub samples_per_s: f64,
    /// Seconds collecting.
    pub collect_s: f64,
    /// Seconds updating.
    pub learn_s: f64,
    /// Mean reward per step.
    pub mean_reward: f32,
    /// Episodes that ended.
    pub episodes: usize,
    /// Mean return of the ended episodes.
    pub mean_episode_return: Option<f32>,
    /// Mean episode length of the ended episodes, steps.
    pub mean_episode_length: Option<f32>,
    /// legged_gym's command-curriculum metric over the ended episodes.
    pub track_lin_frac: Option<f32>,
    /// Mean terrain level.
    pub mean_terrain_level: f32,
    /// vx command range.
    pub lin_vel_x: [f32; 2],
    /// Mean action std.
    pub action_std: f32,
    /// Losses.
    pub update: UpdateStats,
}

/// The trainable networks of a stage.
pub enum StageNetworks {
    /// Nominal or MTP: actor-critic with the HIM estimator.
    Nominal(NominalNetworks),
    /// Residual: the residual actor-critic on top of a frozen nominal policy.
    Residual {
        /// The frozen nominal policy (acts with its mean).
        frozen: NominalPolicy,
        /// Its tensors, saved with every residual checkpoint (`frozen.<name>`).
        frozen_tensors: NamedTensors,
        /// The residual networks.
        networks: ResidualNetworks,
    },
}

impl StageNetworks {
    /// The networks PPO trains.
    pub fn actor_critic(&self) -> &dyn ActorCritic {
        match self {
            StageNetworks::Nominal(networks) => networks,
            StageNetworks::Residual { networks, .. } => networks,
        }
    }

    /// The nominal networks (nominal and MTP stages).
    pub fn nominal(&self) -> Option<&NominalNetworks> {
        match self {
            StageNetworks::Nominal(networks) => Some(networks),
            StageNetworks::Residual { .. } => None,
        }
    }
}

/// Learner state of a run.
pub struct Runner {
    /// Configuration.
    pub config: TrainConfig,
    /// Networks of the stage.
    pub networks: StageNetworks,
    /// PPO state.
    pub ppo: Ppo,
    /// The in-process rollout source.
    pub worker: RolloutWorker,
    /// Curricula.
    pub curriculum: CurriculumState,
    /// Iterations completed.
    pub iteration: usize,
    /// Samples collected.
    pub samples: u64,
    /// Wall time of previous sessions of this run, s.
    pub wall_time_s: f64,
    columns: EstimatorColumns,
    context: CurriculumContext,
}

fn device_of(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        _ if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        _ if cfg!(feature = "cuda") => Err(invalid("device", "cuda requested but libtorch sees no CUDA device")),
        _ => Err(invalid("device", "cuda requested, but this build has no CUDA: build with `--features cuda`")),
    }
}

/// Network sizes of the nominal architecture for a stage's observation layout.
pub fn network_sizes(config: &TrainConfig, layout: &thermoloco_envs::ObservationLayout) -> NetworkSizes {
    NetworkSizes {
        policy: PolicyShape {
            frame_size: layout.frame_size,
            history_size: layout.history_size,
            encoder_hidden: config.networks.encoder_hidden.clone(),
            actor_hidden: config.networks.actor_hidden.clone(),
        },
        critic_input: layout.critic_size,
        critic_hidden: config.networks.critic_hidden.clone(),
        // The next frame without its 3 commands, plus the 3 base-velocity values.
        target_input: layout.frame_size,
        prototypes: config.him.prototypes,
    }
}

/// The stage's networks: fresh (or restored later), and for stage 2 the frozen nominal from the
/// checkpoint being resumed (its `frozen.` tensors) or from `residual.nominal_checkpoint`.
fn build_networks(
    config: &TrainConfig,
    envs: &VecEnv,
    device: Device,
    resume: Option<&Checkpoint>,
) -> Result<StageNetworks> {
    if config.env.stage != Stage::Residual {
        return Ok(StageNetworks::Nominal(NominalNetworks::new(
            network_sizes(config, envs.layout()),
            config.ppo.initial_std,
            device,
        )));
    }
    let frozen_tensors: NamedTensors = match resume {
        Some(checkpoint) => checkpoint
            .tensors
            .iter()
            .filter_map(|(name, tensor)| name.strip_prefix("frozen.").map(|short| (short.to_string(), tensor.clone())))
            .collect(),
        None => {
            let path = config.residual.nominal_checkpoint.as_ref().ok_or_else(|| {
                invalid("residual.nominal_checkpoint", "the residual stage needs a nominal checkpoint")
            })?;
            let nominal = checkpoint::load(path)?;
            nominal
                .tensors
                .iter()
                .filter_map(|(name, tensor)| name.strip_prefix("net.").map(|short| (short.to_string(), tensor.clone())))
                .filter(|(name, _)| name.starts_with("actor.") || name.starts_with("encoder.") || name == "std")
                .collect()
        }
    };
    let layout = envs.layout();
    let shape = PolicyShape {
        frame_size: layout.frame_size,
        history_size: layout.history_size,
        encoder_hidden: config.networks.encoder_hidden.clone(),
        actor_hidden: config.networks.actor_hidden.clone(),
    };
    let frozen = NominalPolicy::from_tensors(shape, &frozen_tensors)?;
    let sizes = ResidualSizes {
        input: layout.actor_size,
        actor_hidden: config.residual.actor_hidden.clone(),
        critic_input: layout.critic_size,
        critic_hidden: config.networks.critic_hidden.clone(),
    };
    let networks = ResidualNetworks::new(sizes, config.residual.initial_std, device);
    Ok(StageNetworks::Residual { frozen, frozen_tensors, networks })
}

/// Seed of the envs built at `iteration` (envs are rebuilt and reset at a resume; see README).
fn env_seed(config: &TrainConfig, iteration: usize) -> u64 {
    config.seed.wrapping_mul(1_000_003).wrapping_add(iteration as u64)
}

impl Runner {
    /// A fresh run, or the resumption of `checkpoint`.
    pub fn new(config: TrainConfig, checkpoint: Option<Checkpoint>) -> Result<Self> {
        config.validate()?;
        let threads = config.resolved_threads();
        tch::set_num_threads(threads as i32);
        tch::manual_seed(config.seed as i64);
        let device = device_of(&config.device)?;
        let iteration = checkpoint.as_ref().map_or(0, |checkpoint| checkpoint.meta.iteration);
        let env_config = EnvConfig { seed: env_seed(&config, iteration), ..config.env.clone() };
        let envs = VecEnv::new(env_config, threads)?;
        let layout = envs.layout().clone();
        let columns = EstimatorColumns {
            privileged_frame: (3, layout.frame_size as i64),
            velocity: layout.critic_block("base_lin_vel").map(|(offset, _)| offset as i64).unwrap_or(45),
        };
        let context = CurriculumContext {
            num_levels: envs.terrain().num_levels(),
            tile_size_m: config.env.terrain.tile_size_m,
            episode_length_s: config.env.sim.episode_length_s,
            max_episode_steps: config.env.max_episode_steps(),
            tracking_lin_vel_max_per_step: config.env.rewards.tracking_lin_vel * config.env.policy_dt(),
        };
        let commands = &config.env.commands;
        let mut curriculum = CurriculumState {
            terrain_levels: envs.terrain_levels(),
            lin_vel_x: commands.lin_vel_x,
            lin_vel_y: commands.lin_vel_y,
            ang_vel_yaw: commands.ang_vel_yaw,
            steps_since_command_update: 0,
        };
        let networks = build_networks(&config, &envs, device, checkpoint.as_ref())?;
        let mut ppo = Ppo::new(config.ppo.clone(), config.him.clone(), networks.actor_critic());
        let (mut samples, mut wall_time_s) = (0, 0.0);
        let mut worker = RolloutWorker::new(envs, config.seed);
        if let Some(checkpoint) = checkpoint {
            weights::restore(networks.actor_critic(), &mut ppo, &checkpoint.tensors)?;
            ppo.learning_rate = checkpoint.meta.learning_rate;
            ppo.policy_optimiser.steps = checkpoint.meta.policy_adam_steps;
            ppo.estimator_optimiser.steps = checkpoint.meta.estimator_adam_steps;
            curriculum = checkpoint.meta.curriculum.clone();
            samples = checkpoint.meta.samples;
            wall_time_s = checkpoint.meta.wall_time_s;
            Self::apply_curriculum(&mut worker.envs, &curriculum)?;
        }
        Ok(Self { config, networks, ppo, worker, curriculum, iteration, samples, wall_time_s, columns, context })
    }

    fn apply_curriculum(envs: &mut VecEnv, curriculum: &CurriculumState) -> Result<()> {
        envs.set_command_ranges(curriculum.lin_vel_x, curriculum.lin_vel_y, curriculum.ang_vel_yaw)?;
        envs.set_terrain_levels(&curriculum.terrain_levels)?;
        envs.reset_all();
        Ok(())
    }

    /// Rebuilds and resets every env as a resume does (so a straight run can match a resumed one).
    pub fn reset_envs(&mut self) -> Result<()> {
        let env_config = EnvConfig { seed: env_seed(&self.config, self.iteration), ..self.config.env.clone() };
        self.worker.envs = VecEnv::new(env_config, self.config.resolved_threads())?;
        Self::apply_curriculum(&mut self.worker.envs, &self.curriculum)
    }

    /// The nominal policy actors run, built from the current weights (nominal and MTP stages).
    pub fn export_policy(&self) -> Result<NominalPolicy> {
        let networks = self
            .networks
            .nominal()
            .ok_or_else(|| invalid("env.stage", "the residual stage has no trainable nominal policy"))?;
        Ok(NominalPolicy::from_tensors(networks.sizes.policy.clone(), &networks.policy_tensors())?)
    }

    fn collect(&mut self) -> Result<Rollout> {
        let steps = self.config.ppo.steps_per_env;
        match &self.networks {
            StageNetworks::Nominal(_) => {
                let policy = self.export_policy()?;
                Ok(self.worker.collect(&policy, steps, false)?)
            }
            StageNetworks::Residual { frozen, networks, .. } => {
                let layout = self.worker.envs.layout();
                let (latent_offset, _) = layout.actor_block("latent").expect("the residual layout has a latent block");
                let policy = ResidualPolicy::from_tensors(
                    frozen.clone(),
                    networks.sizes.input,
                    latent_offset,
                    &networks.sizes.actor_hidden,
                    &networks.policy_tensors(),
                )?;
                Ok(self.worker.collect_residual(&policy, steps, false)?)
            }
        }
    }

    /// Runs `iterations` iterations, calling `progress` after each.
    pub fn learn(&mut self, iterations: usize, mut progress: impl FnMut(&IterationLog)) -> Result<()> {
        for _ in 0..iterations {
            let log = self.iterate()?;
            progress(&log);
        }
        Ok(())
    }

    /// One iteration: broadcast, collect, compute returns, update, curricula, log, checkpoint.
    pub fn iterate(&mut self) -> Result<IterationLog> {
        let started = Instant::now();
        let seed = self.config.seed ^ ((self.iteration as u64 + 1) << 24);
        self.worker.reseed(seed);
        let rollout = self.collect()?;
        let collect_s = started.elapsed().as_secs_f64();
        let batch = self.compute_returns(&rollout);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xb47c4);
        let update = self.ppo.update(self.networks.actor_critic(), &batch, self.columns, &mut rng);
        self.update_curricula(&rollout.reports, (rollout.steps * rollout.envs) as u64, &mut rng)?;
        self.iteration += 1;
        self.samples += (rollout.steps * rollout.envs) as u64;
        let elapsed = started.elapsed().as_secs_f64();
        self.wall_time_s += elapsed;
        let log = self.summarise(&rollout, update, collect_s, elapsed);
        if self.iteration % self.config.checkpoint_every == 0 {
            self.save_checkpoint()?;
        }
        Ok(log)
    }

    fn compute_returns(&self, rollout: &Rollout) -> Batch {
        let networks = self.networks.actor_critic();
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
        let (mut advantages, returns) = returns::gae(
            &rollout.rewards,
            &values,
            &rollout.dones,
            &rollout.time_outs,
            &timeout_values,
            &last_values,
            rollout.steps,
            rollout.envs,
            self.config.ppo.gamma,
            self.config.ppo.lambda,
        );
        returns::normalise(&mut advantages);
        let history_size = (rollout.histories.len() / count as usize) as i64;
        Batch {
            histories: to_tensor(&rollout.histories, history_size),
            critic,
            next_critic,
            actions: to_tensor(&rollout.actions, 12),
            old_log_probs: Tensor::from_slice(&rollout.log_probs).to_device(device),
            old_means: to_tensor(&rollout.means, 12),
            old_std: Tensor::from_slice(&rollout.std).to_device(device),
            advantages: Tensor::from_slice(&advantages).to_device(device),
            returns: Tensor::from_slice(&returns).to_device(device),
            values: Tensor::from_slice(&values).to_device(device),
        }
        .checked(count)
    }

    fn update_curricula(&mut self, reports: &[EpisodeReport], env_steps: u64, rng: &mut ChaCha8Rng) -> Result<()> {
        let grid = self.config.env.terrain.kind == thermoloco_envs::terrain::TerrainKind::Grid;
        let mut rules = self.config.curriculum.clone();
        rules.terrain &= grid;
        self.curriculum.update(&rules, &self.context, reports, env_steps, rng);
        let envs = &mut self.worker.envs;
        envs.set_terrain_levels(&self.curriculum.terrain_levels)?;
        envs.set_command_ranges(self.curriculum.lin_vel_x, self.curriculum.lin_vel_y, self.curriculum.ang_vel_yaw)?;
        Ok(())
    }

    fn summarise(&self, rollout: &Rollout, update: UpdateStats, collect_s: f64, elapsed: f64) -> IterationLog {
        let reports = &rollout.reports;
        let mean = |values: Vec<f32>| (!values.is_empty()).then(|| values.iter().sum::<f32>() / values.len() as f32);
        IterationLog {
            iteration: self.iteration,
            samples: self.samples,
            wall_time_s: self.wall_time_s,
            samples_per_s: (rollout.steps * rollout.envs) as f64 / elapsed,
            collect_s,
            learn_s: elapsed - collect_s,
            mean_reward: rollout.rewards.iter().sum::<f32>() / rollout.rewards.len().max(1) as f32,
            episodes: reports.len(),
            mean_episode_return: mean(reports.iter().map(|report| report.return_sum).collect()),
            mean_episode_length: mean(reports.iter().map(|report| report.length_steps as f32).collect()),
            track_lin_frac: track_lin_frac(reports, &self.context),
            mean_terrain_level: self.curriculum.mean_level(),
            lin_vel_x: self.curriculum.lin_vel_x,
            action_std: rollout.std.iter().sum::<f32>() / rollout.std.len().max(1) as f32,
            update,
        }
    }

    /// Writes a checkpoint of the current state.
    pub fn save_checkpoint(&self) -> Result<std::path::PathBuf> {
        let meta = CheckpointMeta {
            format: 1,
            stage: self.config.env.stage.name().into(),
            iteration: self.iteration,
            samples: self.samples,
            wall_time_s: self.wall_time_s,
            config: self.config.clone(),
            curriculum: self.curriculum.clone(),
            learning_rate: self.ppo.learning_rate,
            policy_adam_steps: self.ppo.policy_optimiser.steps,
            estimator_adam_steps: self.ppo.estimator_optimiser.steps,
            weights_sha256: String::new(),
        };
        let mut tensors = weights::collect(self.networks.actor_critic(), &self.ppo);
        if let StageNetworks::Residual { frozen_tensors, .. } = &self.networks {
            for (name, tensor) in frozen_tensors {
                tensors.insert(format!("frozen.{name}"), tensor.clone());
            }
        }
        checkpoint::save(&self.config.run_dir, meta, &tensors, self.config.keep_checkpoints)
    }
}

impl Batch {
    fn checked(self, count: i64) -> Self {
        debug_assert_eq!(self.actions.size()[0], count);
        debug_assert_eq!(self.histories.size()[0], count);
        self
    }
}
