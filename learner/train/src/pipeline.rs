//! Stage orchestration: each stage's configuration, resuming runs, and the whole pipeline
//! (`--stage all`): nominal, then the residual stage on the frozen nominal, then the MTP baseline
//! (terrain curriculum with R_nom, then fine-tuning with R_th on nearly flat ground).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use thermoloco_envs::terrain::TerrainKind;
use thermoloco_envs::Stage;

use thermoloco_core::checkpoint::{self, Checkpoint};
use thermoloco_core::TrainConfig;
use thermoloco_service::{Hub, HubSlot, RemoteSource};

use crate::error::Result;
use crate::metrics::jsonl::MetricsLog;
use crate::metrics::{IterationLog, MetricsRecorder};
use crate::runner::Runner;
use crate::{weights, widen};

/// The stages a pipeline runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// Stage 1.
    Nominal,
    /// Stage 2 (needs a nominal checkpoint).
    Residual,
    /// MTP on the terrain curriculum with R_nom.
    Mtp,
    /// MTP fine-tuning with R_th on nearly flat terrain (initialised from an MTP checkpoint).
    MtpFinetune,
}

impl StageKind {
    /// Folder name of the stage inside a pipeline's run folder.
    pub fn name(self) -> &'static str {
        match self {
            StageKind::Nominal => "nominal",
            StageKind::Residual => "residual",
            StageKind::Mtp => "mtp",
            StageKind::MtpFinetune => "mtp_finetune",
        }
    }
}

/// `base` specialised to `kind`: stage, env count, terrain, rewards, budget.
pub fn stage_config(base: &TrainConfig, kind: StageKind) -> TrainConfig {
    let mut config = base.clone();
    match kind {
        StageKind::Nominal => config.env.stage = Stage::Nominal,
        StageKind::Residual => {
            config.env.stage = Stage::Residual;
            if let Some(envs) = config.residual.num_envs {
                config.env.num_envs = envs;
            }
        }
        StageKind::Mtp => config.env.stage = Stage::Mtp,
        StageKind::MtpFinetune => {
            config.env.stage = Stage::Mtp;
            config.env.thermal.reward_in_mtp = true;
            config.env.terrain.kind = TerrainKind::NearlyFlat;
            config.curriculum.terrain = false;
            config.budget.mtp_samples = config.budget.mtp_finetune_samples;
        }
    }
    config
}

/// Where a pipeline's rollouts come from.
#[derive(Clone)]
pub enum Rollouts {
    /// Envs stepped in the learner's process (tests, benchmarks).
    InProcess,
    /// Actors over gRPC; each stage installs its hub in the slot the service answers from.
    Remote(Arc<HubSlot>),
}

/// The stage's runner and, with remote rollouts, the hub its actors report to.
fn make_runner(
    config: TrainConfig,
    resume: Option<Checkpoint>,
    rollouts: &Rollouts,
) -> Result<(Runner, Option<Arc<Hub>>)> {
    match rollouts {
        Rollouts::InProcess => Ok((Runner::new(config, resume)?, None)),
        Rollouts::Remote(slot) => {
            config.validate()?;
            let hub = Hub::for_stage(&config);
            slot.install(hub.clone());
            let source = Box::new(RemoteSource { hub: hub.clone() });
            Ok((Runner::with_source(config, resume, source)?, Some(hub)))
        }
    }
}

/// Trains one stage in process; see [`run_stage_with`].
pub fn run_stage(
    config: TrainConfig,
    init_from: Option<&Path>,
    iterations: Option<usize>,
    fresh: bool,
    progress: impl FnMut(&Runner, &IterationLog),
) -> Result<PathBuf> {
    run_stage_with(config, init_from, iterations, fresh, &Rollouts::InProcess, progress)
}

/// Trains one stage in `config.run_dir` (resuming from its newest good checkpoint unless `fresh`;
/// a fresh run starts from `init_from`'s weights when given) and returns its final checkpoint.
pub fn run_stage_with(
    config: TrainConfig,
    init_from: Option<&Path>,
    iterations: Option<usize>,
    fresh: bool,
    rollouts: &Rollouts,
    mut progress: impl FnMut(&Runner, &IterationLog),
) -> Result<PathBuf> {
    config.validate()?;
    let resume = if fresh { None } else { checkpoint::latest(&config.run_dir) };
    if let Some(found) = &resume {
        tracing::info!(path = %found.path.display(), iteration = found.meta.iteration, "resuming");
    }
    let total = iterations.unwrap_or_else(|| config.stage_iterations());
    let resuming = resume.is_some();
    let (mut runner, hub) = make_runner(config, resume, rollouts)?;
    if let (Some(path), false) = (init_from, resuming) {
        let source = thermoloco_core::policies::load(path)?;
        // A nominal policy starts an MTP run: its first layers gain zero-weight temperature inputs.
        let tensors = widen::to_layout(&source.tensors, &source.meta.config.env.layout(), &runner.config.env.layout())?;
        let fresh = weights::initialise_networks(runner.networks.actor_critic(), &tensors)?;
        // A trained policy is fine-tuned from the learning rate it ended with: Adam's first steps
        // with fresh moments move every parameter by about the learning rate, which at the initial
        // 1e-3 undoes a trained actor in one minibatch (measured: track_lin_frac 0.5 -> 0.01).
        if source.meta.learning_rate.is_finite() && source.meta.learning_rate > 0.0 {
            runner.ppo.learning_rate = runner.ppo.learning_rate.min(source.meta.learning_rate);
        }
        tracing::info!(
            path = %path.display(),
            fresh_variables = fresh,
            learning_rate = runner.ppo.learning_rate,
            "initialised the networks"
        );
    }
    std::fs::create_dir_all(&runner.config.run_dir).map_err(crate::error::io_error(&runner.config.run_dir))?;
    let log = MetricsLog::open(&runner.config.run_dir, runner.iteration)?;
    let events = crate::metrics::tensorboard::EventWriter::create(&runner.config.run_dir)?;
    runner.record_metrics_to(MetricsRecorder::new(log, events, hub));
    let remaining = total.saturating_sub(runner.iteration);
    for _ in 0..remaining {
        let log = runner.iterate()?;
        progress(&runner, &log);
    }
    runner.save_checkpoint()
}

/// The whole pipeline in process; see [`run_all_with`].
pub fn run_all(base: &TrainConfig, progress: impl FnMut(&Runner, &IterationLog)) -> Result<()> {
    run_all_with(base, &Rollouts::InProcess, progress)
}

/// The whole pipeline in `base.run_dir/<stage>/`; each stage resumes where it stopped.
pub fn run_all_with(
    base: &TrainConfig,
    rollouts: &Rollouts,
    mut progress: impl FnMut(&Runner, &IterationLog),
) -> Result<()> {
    let folder = |kind: StageKind| base.run_dir.join(kind.name());
    let mut nominal = stage_config(base, StageKind::Nominal);
    nominal.run_dir = folder(StageKind::Nominal);
    let nominal_final = run_stage_with(nominal, None, None, false, rollouts, &mut progress)?;
    let mut residual = stage_config(base, StageKind::Residual);
    residual.run_dir = folder(StageKind::Residual);
    residual.residual.nominal_checkpoint = Some(nominal_final);
    run_stage_with(residual, None, None, false, rollouts, &mut progress)?;
    let mut mtp = stage_config(base, StageKind::Mtp);
    mtp.run_dir = folder(StageKind::Mtp);
    let mtp_final = run_stage_with(mtp, None, None, false, rollouts, &mut progress)?;
    let mut finetune = stage_config(base, StageKind::MtpFinetune);
    finetune.run_dir = folder(StageKind::MtpFinetune);
    run_stage_with(finetune, Some(&mtp_final), None, false, rollouts, &mut progress)?;
    Ok(())
}
