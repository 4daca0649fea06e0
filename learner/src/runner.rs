//! The training loop, a short sequence of named steps as in rsl_rl's `OnPolicyRunner.learn`:
//! broadcast weights, collect, compute returns, update, curricula, log, checkpoint.

use std::sync::Arc;
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Device, Tensor};
use thermoloco_actor::{NamedTensors, NominalPolicy, PolicyShape, Rollout, RolloutWorker};
use thermoloco_envs::terrain::Terrain;
use thermoloco_envs::thermal::ThermalParams;
use thermoloco_envs::{EnvConfig, EpisodeReport, ObservationLayout, Stage, VecEnv};

use crate::checkpoint::{self, Checkpoint, CheckpointMeta};
use crate::config::TrainConfig;
use crate::curriculum::{track_lin_frac, CurriculumContext, CurriculumState};
use crate::error::{invalid, Result};
use crate::metrics_log::MetricsLog;
use crate::networks::{ActorCritic, NetworkSizes, NominalNetworks, ResidualNetworks, ResidualSizes};
use crate::ppo::{Batch, EstimatorColumns, Ppo, UpdateStats};
use crate::remote::Hub;
use crate::returns;
use crate::source::{GatherStats, RolloutSource};
use crate::thermal_stats::{thermal_stats, ThermalStats};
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
    /// How the rollouts were gathered from remote actors (zeros in process).
    pub gather: GatherStats,
    /// Temperatures and the residual's intervention (stages whose critic observes temperatures).
    pub thermal: Option<ThermalStats>,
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
    /// Where rollouts come from.
    pub source: RolloutSource,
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
    /// The stage's observation layout.
    layout: ObservationLayout,
    /// Overheat limit of the thermal model, C (60).
    limit_c: f32,
    /// Where each iteration's line goes, before its checkpoint (see `metrics_log`).
    metrics_log: Option<MetricsLog>,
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
        policy: policy_shape(config, layout, layout.actor_block("v_hat").is_some()),
        critic_input: layout.critic_size,
        critic_hidden: config.networks.critic_hidden.clone(),
        // The next frame without its 3 commands, plus the 3 base-velocity values.
        target_input: layout.frame_size,
        prototypes: config.him.prototypes,
    }
}

/// The acting policy's shape for a stage's layout (`estimator`: whether the actor reads the HIM
/// encoder's estimate and latent).
pub fn policy_shape(config: &TrainConfig, layout: &ObservationLayout, estimator: bool) -> PolicyShape {
    PolicyShape {
        frame_size: layout.frame_size,
        history_size: layout.history_size,
        encoder_hidden: config.networks.encoder_hidden.clone(),
        actor_hidden: config.networks.actor_hidden.clone(),
        estimator,
    }
}

/// The stage's networks: fresh (or restored later), and for stage 2 the frozen nominal from the
/// checkpoint being resumed (its `frozen.` tensors) or from `residual.nominal_checkpoint`.
fn build_networks(
    config: &TrainConfig,
    layout: &ObservationLayout,
    device: Device,
    resume: Option<&Checkpoint>,
) -> Result<StageNetworks> {
    if config.env.stage != Stage::Residual {
        return Ok(StageNetworks::Nominal(NominalNetworks::new(
            network_sizes(config, layout),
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
            let nominal = crate::policies::load(path)?;
            nominal
                .tensors
                .iter()
                .filter_map(|(name, tensor)| name.strip_prefix("net.").map(|short| (short.to_string(), tensor.clone())))
                .filter(|(name, _)| name.starts_with("actor.") || name.starts_with("encoder.") || name == "std")
                .collect()
        }
    };
    // The frozen nominal of stage 2 always has the HIM encoder (eq. 5 needs its latent).
    let frozen = NominalPolicy::from_tensors(policy_shape(config, layout, true), &frozen_tensors)?;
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

/// Initial terrain levels of remote envs: U{0..=max_initial_level}, drawn by the learner.
fn initial_levels(config: &TrainConfig, num_levels: usize) -> Vec<usize> {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x1e7e15);
    let max_level = config.env.terrain.max_initial_level.min(num_levels.saturating_sub(1));
    (0..config.env.num_envs).map(|_| rng.random_range(0..=max_level)).collect()
}

impl Runner {
    /// A fresh run, or the resumption of `checkpoint`, with envs stepped in this process.
    pub fn new(config: TrainConfig, checkpoint: Option<Checkpoint>) -> Result<Self> {
        Self::build(config, checkpoint, None)
    }

    /// A fresh or resumed run whose rollouts come from the actors behind `hub`.
    pub fn with_hub(config: TrainConfig, checkpoint: Option<Checkpoint>, hub: Arc<Hub>) -> Result<Self> {
        Self::build(config, checkpoint, Some(hub))
    }

    fn build(config: TrainConfig, checkpoint: Option<Checkpoint>, hub: Option<Arc<Hub>>) -> Result<Self> {
        config.validate()?;
        let threads = config.resolved_threads();
        tch::set_num_threads(threads as i32);
        tch::manual_seed(config.seed as i64);
        let device = device_of(&config.device)?;
        let iteration = checkpoint.as_ref().map_or(0, |checkpoint| checkpoint.meta.iteration);
        let layout = config.env.layout();
        let (source, num_levels, terrain_levels) = match hub {
            None => {
                let env_config = EnvConfig { seed: env_seed(&config, iteration), ..config.env.clone() };
                let envs = VecEnv::new(env_config, threads)?;
                let (levels, count) = (envs.terrain_levels(), envs.terrain().num_levels());
                (RolloutSource::Local(RolloutWorker::new(envs, config.seed)), count, levels)
            }
            Some(hub) => {
                let count = Terrain::build(&config.env.terrain)?.num_levels();
                (RolloutSource::Remote(hub), count, initial_levels(&config, count))
            }
        };
        let columns = EstimatorColumns {
            privileged_frame: (3, layout.frame_size as i64),
            velocity: layout.critic_block("base_lin_vel").map(|(offset, _)| offset as i64).unwrap_or(45),
        };
        let context = CurriculumContext {
            num_levels,
            tile_size_m: config.env.terrain.tile_size_m,
            episode_length_s: config.env.sim.episode_length_s,
            max_episode_steps: config.env.max_episode_steps(),
            tracking_lin_vel_max_per_step: config.env.rewards.tracking_lin_vel * config.env.policy_dt(),
        };
        let commands = &config.env.commands;
        let mut curriculum = CurriculumState {
            terrain_levels,
            lin_vel_x: commands.lin_vel_x,
            lin_vel_y: commands.lin_vel_y,
            ang_vel_yaw: commands.ang_vel_yaw,
            steps_since_command_update: 0,
        };
        let networks = build_networks(&config, &layout, device, checkpoint.as_ref())?;
        let mut ppo = Ppo::new(config.ppo.clone(), config.him.clone(), networks.actor_critic());
        let (mut samples, mut wall_time_s) = (0, 0.0);
        let mut source = source;
        if let Some(checkpoint) = checkpoint {
            weights::restore(networks.actor_critic(), &mut ppo, &checkpoint.tensors)?;
            ppo.learning_rate = checkpoint.meta.learning_rate;
            ppo.policy_optimiser.steps = checkpoint.meta.policy_adam_steps;
            ppo.estimator_optimiser.steps = checkpoint.meta.estimator_adam_steps;
            curriculum = checkpoint.meta.curriculum.clone();
            samples = checkpoint.meta.samples;
            wall_time_s = checkpoint.meta.wall_time_s;
            source.apply_curriculum(&curriculum, true)?;
        }
        let limit_c = config.env.thermal.params.clone().unwrap_or_else(ThermalParams::a1).max_temperature_c as f32;
        Ok(Self {
            config,
            networks,
            ppo,
            source,
            curriculum,
            iteration,
            samples,
            wall_time_s,
            columns,
            context,
            layout,
            limit_c,
            metrics_log: None,
        })
    }

    /// Rebuilds and resets every local env as a resume does (so a straight run can match a resumed
    /// one); remote actors keep their envs.
    pub fn reset_envs(&mut self) -> Result<()> {
        if let RolloutSource::Local(worker) = &mut self.source {
            let env_config = EnvConfig { seed: env_seed(&self.config, self.iteration), ..self.config.env.clone() };
            worker.envs = VecEnv::new(env_config, self.config.resolved_threads())?;
        }
        self.source.apply_curriculum(&self.curriculum, true)
    }

    /// The nominal policy actors run, built from the current weights (nominal and MTP stages).
    pub fn export_policy(&self) -> Result<NominalPolicy> {
        let networks = self
            .networks
            .nominal()
            .ok_or_else(|| invalid("env.stage", "the residual stage has no trainable nominal policy"))?;
        Ok(NominalPolicy::from_tensors(networks.sizes.policy.clone(), &networks.policy_tensors())?)
    }

    /// Runs `iterations` iterations, calling `progress` after each.
    pub fn learn(&mut self, iterations: usize, mut progress: impl FnMut(&IterationLog)) -> Result<()> {
        for _ in 0..iterations {
            let log = self.iterate()?;
            progress(&log);
        }
        Ok(())
    }

    /// Appends every later iteration's line to `metrics_log`, each before its checkpoint.
    pub fn log_metrics_to(&mut self, metrics_log: MetricsLog) {
        self.metrics_log = Some(metrics_log);
    }

    /// One iteration: broadcast, collect, compute returns, update, curricula, log, checkpoint.
    pub fn iterate(&mut self) -> Result<IterationLog> {
        let started = Instant::now();
        let seed = self.config.seed ^ ((self.iteration as u64 + 1) << 24);
        self.source.reseed(seed);
        let steps = self.config.ppo.steps_per_env;
        let (rollout, gather) = self.source.collect(&self.networks, steps, self.iteration as u64, &self.curriculum)?;
        let collect_s = started.elapsed().as_secs_f64();
        let batch = self.compute_returns(&rollout);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xb47c4);
        let update = self.ppo.update(self.networks.actor_critic(), &batch, self.columns, &mut rng);
        self.update_curricula(&rollout.reports, (rollout.steps * rollout.envs) as u64, &mut rng)?;
        self.iteration += 1;
        self.samples += (rollout.steps * rollout.envs) as u64;
        let elapsed = started.elapsed().as_secs_f64();
        self.wall_time_s += elapsed;
        let log = self.summarise(&rollout, update, gather, collect_s, elapsed);
        if let Some(metrics_log) = &mut self.metrics_log {
            metrics_log.append(&log)?;
        }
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
        self.source.apply_curriculum(&self.curriculum, false)
    }

    fn summarise(
        &self,
        rollout: &Rollout,
        update: UpdateStats,
        gather: GatherStats,
        collect_s: f64,
        elapsed: f64,
    ) -> IterationLog {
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
            gather,
            thermal: thermal_stats(rollout, &self.layout, &self.config.env.observations, self.limit_c),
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
