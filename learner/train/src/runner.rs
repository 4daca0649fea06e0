//! The training loop, a short sequence of named steps as in rsl_rl's `OnPolicyRunner.learn`:
//! collect (with the current weights), compute returns, update, curricula, log, checkpoint.
//! Rollouts come from a [`RolloutSource`]; the runner knows nothing of where its envs step.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Device;
use thermoloco_actor::acting::{self, FROZEN_PREFIX};
use thermoloco_actor::{NamedTensors, NominalPolicy, Rollout, RolloutWorker};
use thermoloco_core::checkpoint::{self, Checkpoint, CheckpointMeta};
use thermoloco_core::curriculum::{track_lin_frac, CurriculumContext, CurriculumState};
use thermoloco_core::source::{GatherStats, LocalSource, PolicyWeights, RolloutSource};
use thermoloco_core::{policy_shape, TrainConfig};
use thermoloco_envs::terrain::Terrain;
use thermoloco_envs::{EnvConfig, EpisodeReport, ObservationLayout, Stage, VecEnv};

use crate::error::{invalid, Result};
use crate::metrics::thermal::thermal_stats;
use crate::metrics::{IterationLog, MetricsRecorder};
use crate::networks::{to_plain, ActorCritic, NetworkSizes, NominalNetworks, ResidualNetworks, ResidualSizes};
use crate::ppo::{EstimatorColumns, Ppo, PpoState, UpdateStats};
use crate::weights;

/// Multiplier of the iteration in the seed of the envs built at a resume (see [`env_seed`]).
const ENV_SEED_STRIDE: u64 = 1_000_003;

/// Salt of the learner's draw of remote envs' initial terrain levels.
const INITIAL_LEVELS_SALT: u64 = 0x1e7e15;

/// Salt of an iteration's minibatch order and curriculum draws (from the iteration's seed).
const UPDATE_SALT: u64 = 0xb47c4;

/// Bit position of the iteration number in an iteration's seed.
const ITERATION_SEED_SHIFT: u32 = 24;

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

    /// The weights actors run for policy version `version` (plain tensors).
    pub fn policy_weights(&self, version: u64) -> PolicyWeights {
        let (tensors, frozen) = match self {
            StageNetworks::Nominal(networks) => (networks.policy_tensors(), NamedTensors::new()),
            StageNetworks::Residual { networks, frozen_tensors, .. } => {
                (networks.policy_tensors(), frozen_tensors.clone())
            }
        };
        PolicyWeights { version, tensors, frozen, std: to_plain(self.actor_critic().std()).values }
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
    pub source: Box<dyn RolloutSource>,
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
    /// Where each iteration's figures go, before its checkpoint (see `metrics`).
    metrics: Option<MetricsRecorder>,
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
        Some(checkpoint) => acting::with_prefix(&checkpoint.tensors, FROZEN_PREFIX),
        None => {
            let path = config.residual.nominal_checkpoint.as_ref().ok_or_else(|| {
                invalid("residual.nominal_checkpoint", "the residual stage needs a nominal checkpoint")
            })?;
            acting::acting_tensors(&thermoloco_core::policies::load(path)?.tensors)
        }
    };
    let frozen = thermoloco_core::trained::frozen_nominal(config, &frozen_tensors)?;
    let sizes = ResidualSizes {
        input: layout.actor_size,
        actor_hidden: config.residual.actor_hidden.clone(),
        critic_input: layout.critic_size,
        critic_hidden: config.networks.critic_hidden.clone(),
    };
    let networks = ResidualNetworks::new(sizes, config.residual.initial_std, device);
    Ok(StageNetworks::Residual { frozen, frozen_tensors, networks })
}

/// The value target statistics a resumed run continues from: the checkpoint's, which must exist
/// exactly when this stage normalises the targets (its critic predicts in those units).
fn resumed_value_targets(
    config: &TrainConfig,
    checkpoint: &Checkpoint,
) -> Result<Option<thermoloco_core::value_targets::ValueTargetStatistics>> {
    let path = checkpoint.path.display();
    match (config.normalises_value_targets(), checkpoint.meta.value_targets) {
        (true, None) => Err(invalid(
            "ppo.value_normalisation",
            format!(
                "the checkpoint {path} was trained on raw returns (no value target statistics); resume it with `never`"
            ),
        )),
        (false, Some(_)) => Err(invalid(
            "ppo.value_normalisation",
            format!("the checkpoint {path} has a critic of normalised values; resume it with `always`"),
        )),
        (_, statistics) => Ok(statistics),
    }
}

/// Seed of the envs built at `iteration` (envs are rebuilt and reset at a resume; see README).
fn env_seed(config: &TrainConfig, iteration: usize) -> u64 {
    config.seed.wrapping_mul(ENV_SEED_STRIDE).wrapping_add(iteration as u64)
}

/// Initial terrain levels of remote envs: U{0..=max_initial_level}, drawn by the learner.
fn initial_levels(config: &TrainConfig, num_levels: usize) -> Vec<usize> {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ INITIAL_LEVELS_SALT);
    let max_level = config.env.terrain.max_initial_level.min(num_levels.saturating_sub(1));
    (0..config.env.num_envs).map(|_| rng.random_range(0..=max_level)).collect()
}

impl Runner {
    /// A fresh run, or the resumption of `checkpoint`, with envs stepped in this process.
    pub fn new(config: TrainConfig, checkpoint: Option<Checkpoint>) -> Result<Self> {
        config.validate()?;
        let threads = config.resolved_threads();
        let iteration = checkpoint.as_ref().map_or(0, |checkpoint| checkpoint.meta.iteration);
        let env_config = EnvConfig { seed: env_seed(&config, iteration), ..config.env.clone() };
        let envs = VecEnv::new(env_config, threads)?;
        let (levels, count) = (envs.terrain_levels(), envs.terrain().num_levels());
        let layout = config.env.layout();
        let source = LocalSource::new(
            RolloutWorker::new(envs, config.seed),
            policy_shape(&config, &layout, layout.actor_block("v_hat").is_some()),
            config.residual.actor_hidden.clone(),
            policy_shape(&config, &layout, true),
        );
        Self::build(config, checkpoint, Box::new(source), count, levels)
    }

    /// A fresh or resumed run whose rollouts come from `source` (remote actors, say), whose envs'
    /// initial terrain levels the learner draws.
    pub fn with_source(
        config: TrainConfig,
        checkpoint: Option<Checkpoint>,
        source: Box<dyn RolloutSource>,
    ) -> Result<Self> {
        config.validate()?;
        let count = Terrain::build(&config.env.terrain)?.num_levels();
        let levels = source.initial_terrain_levels().unwrap_or_else(|| initial_levels(&config, count));
        Self::build(config, checkpoint, source, count, levels)
    }

    fn build(
        config: TrainConfig,
        checkpoint: Option<Checkpoint>,
        mut source: Box<dyn RolloutSource>,
        num_levels: usize,
        terrain_levels: Vec<usize>,
    ) -> Result<Self> {
        tch::set_num_threads(config.resolved_threads() as i32);
        tch::manual_seed(config.seed as i64);
        let device = device_of(&config.device)?;
        let iteration = checkpoint.as_ref().map_or(0, |checkpoint| checkpoint.meta.iteration);
        let layout = config.env.layout();
        let columns = EstimatorColumns::of(&layout);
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
        let mut ppo = Ppo::new(
            config.stage_ppo(),
            config.him.clone(),
            networks.actor_critic(),
            config.normalises_value_targets(),
        );
        let (mut samples, mut wall_time_s) = (0, 0.0);
        if let Some(checkpoint) = checkpoint {
            weights::restore(networks.actor_critic(), &mut ppo, &checkpoint.tensors)?;
            let meta = &checkpoint.meta;
            ppo.restore(&PpoState {
                learning_rate: meta.learning_rate,
                policy_adam_steps: meta.policy_adam_steps,
                estimator_adam_steps: meta.estimator_adam_steps,
                value_targets: resumed_value_targets(&config, &checkpoint)?,
            });
            curriculum = meta.curriculum.clone();
            samples = meta.samples;
            wall_time_s = meta.wall_time_s;
            source.apply_curriculum(&curriculum, true)?;
        }
        let limit_c = config.env.thermal.resolved_params(config.env.sim.joint_losses).max_temperature_c as f32;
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
            metrics: None,
        })
    }

    /// Rebuilds and resets every local env as a resume does (so a straight run can match a resumed
    /// one); remote actors keep their envs.
    pub fn reset_envs(&mut self) -> Result<()> {
        let env_config = EnvConfig { seed: env_seed(&self.config, self.iteration), ..self.config.env.clone() };
        self.source.rebuild_envs(env_config, self.config.resolved_threads())?;
        Ok(self.source.apply_curriculum(&self.curriculum, true)?)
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

    /// Records every later iteration with `metrics` (gauges, then `metrics.jsonl`), each before
    /// its checkpoint.
    pub fn record_metrics_to(&mut self, metrics: MetricsRecorder) {
        self.metrics = Some(metrics);
    }

    /// One iteration: collect, compute returns, update, curricula, log, checkpoint.
    pub fn iterate(&mut self) -> Result<IterationLog> {
        let started = Instant::now();
        let seed = self.config.seed ^ ((self.iteration as u64 + 1) << ITERATION_SEED_SHIFT);
        let (rollout, gather) = self.collect(seed)?;
        let collect_s = started.elapsed().as_secs_f64();
        let batch = self.ppo.batch(self.networks.actor_critic(), &rollout);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ UPDATE_SALT);
        let update = self.ppo.update(self.networks.actor_critic(), &batch, self.columns, &mut rng);
        let samples = (rollout.steps * rollout.envs) as u64;
        self.update_curricula(&rollout.reports, samples, &mut rng)?;
        self.iteration += 1;
        self.samples += samples;
        let elapsed = started.elapsed().as_secs_f64();
        self.wall_time_s += elapsed;
        let log = self.summarise(&rollout, update, gather, collect_s, elapsed);
        self.log(&log)?;
        if self.iteration % self.config.checkpoint_every == 0 {
            self.save_checkpoint()?;
        }
        Ok(log)
    }

    /// One rollout with the current weights (policy version: the iteration), the action noise
    /// seeded by `seed`.
    fn collect(&mut self, seed: u64) -> Result<(Rollout, GatherStats)> {
        self.source.reseed(seed);
        let weights = self.networks.policy_weights(self.iteration as u64);
        Ok(self.source.collect(&weights, self.config.ppo.steps_per_env, &self.curriculum)?)
    }

    fn log(&mut self, log: &IterationLog) -> Result<()> {
        let stage = self.config.env.stage.name();
        match &mut self.metrics {
            Some(metrics) => metrics.record(stage, log),
            None => Ok(()),
        }
    }

    fn update_curricula(&mut self, reports: &[EpisodeReport], env_steps: u64, rng: &mut ChaCha8Rng) -> Result<()> {
        let grid = self.config.env.terrain.kind == thermoloco_envs::terrain::TerrainKind::Grid;
        let mut rules = self.config.curriculum.clone();
        rules.terrain &= grid;
        self.curriculum.update(&rules, &self.context, reports, env_steps, rng);
        Ok(self.source.apply_curriculum(&self.curriculum, false)?)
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
            reward_terms: crate::metrics::episode_reward_terms(reports, self.config.env.sim.episode_length_s),
            mean_terrain_level: self.curriculum.mean_level(),
            terrain_kinds: crate::metrics::terrain_kinds::terrain_kind_stats(reports, &self.config.env.terrain),
            lin_vel_x: self.curriculum.lin_vel_x,
            action_std: rollout.std.iter().sum::<f32>() / rollout.std.len().max(1) as f32,
            update,
            gather,
            thermal: thermal_stats(rollout, &self.layout, &self.config.env.observations, self.limit_c),
        }
    }

    /// Writes a checkpoint of the current state.
    pub fn save_checkpoint(&self) -> Result<std::path::PathBuf> {
        let state = self.ppo.state();
        let meta = CheckpointMeta {
            format: 1,
            stage: self.config.env.stage.name().into(),
            iteration: self.iteration,
            samples: self.samples,
            wall_time_s: self.wall_time_s,
            config: self.config.clone(),
            curriculum: self.curriculum.clone(),
            learning_rate: state.learning_rate,
            policy_adam_steps: state.policy_adam_steps,
            estimator_adam_steps: state.estimator_adam_steps,
            value_targets: state.value_targets,
            weights_sha256: String::new(),
        };
        let mut tensors = weights::collect(self.networks.actor_critic(), &self.ppo);
        if let StageNetworks::Residual { frozen_tensors, .. } = &self.networks {
            for (name, tensor) in frozen_tensors {
                tensors.insert(format!("{FROZEN_PREFIX}{name}"), tensor.clone());
            }
        }
        Ok(checkpoint::save(&self.config.run_dir, meta, &tensors, self.config.keep_checkpoints)?)
    }
}
