//! Where rollouts come from: envs stepped in this process (tests, benchmarks, evaluations), or
//! actors over gRPC (training, in single-machine mode on loopback or on a cluster). The training
//! loop is the same for both.

use std::sync::Arc;

use thermoloco_actor::{NamedTensors, ResidualPolicy, Rollout, RolloutWorker};
use thermoloco_proto::f32_tensor;
use thermoloco_proto::v1::{CommandRanges, Tensor as WireTensor};

use crate::curriculum::CurriculumState;
use crate::error::Result;
use crate::networks::to_plain;
use crate::remote::{assemble, Hub, Published};
use crate::runner::StageNetworks;

/// A rollout source.
pub enum RolloutSource {
    /// Envs stepped in this process.
    Local(RolloutWorker),
    /// Remote actors behind the hub.
    Remote(Arc<Hub>),
}

/// How the last remote gathering went.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct GatherStats {
    /// Seconds the learner waited for rollouts.
    pub wait_s: f64,
    /// Actors whose rollouts were used.
    pub actors: usize,
    /// Envs of the live actors when the wait ended.
    pub expected_envs: usize,
    /// Largest policy lag among the used rollouts, versions.
    pub max_policy_lag: u64,
}

fn wire_tensors(named: &NamedTensors) -> Vec<WireTensor> {
    named.iter().map(|(name, tensor)| f32_tensor(name, &tensor.shape, &tensor.values)).collect()
}

/// What actors need for `version`: the weights they run and the curriculum assignments.
pub fn published(networks: &StageNetworks, version: u64, curriculum: &CurriculumState) -> Published {
    let (tensors, frozen) = match networks {
        StageNetworks::Nominal(networks) => (networks.policy_tensors(), NamedTensors::new()),
        StageNetworks::Residual { networks, frozen_tensors, .. } => (networks.policy_tensors(), frozen_tensors.clone()),
    };
    let std = to_plain(networks.actor_critic().std()).values;
    Published {
        version,
        tensors: wire_tensors(&tensors),
        frozen: wire_tensors(&frozen),
        terrain_levels: curriculum.terrain_levels.iter().map(|level| *level as u32).collect(),
        commands: CommandRanges {
            lin_vel_x_low: curriculum.lin_vel_x[0],
            lin_vel_x_high: curriculum.lin_vel_x[1],
            lin_vel_y_low: curriculum.lin_vel_y[0],
            lin_vel_y_high: curriculum.lin_vel_y[1],
            ang_vel_yaw_low: curriculum.ang_vel_yaw[0],
            ang_vel_yaw_high: curriculum.ang_vel_yaw[1],
        },
        std,
    }
}

impl RolloutSource {
    /// Restarts the action noise of local envs (remote actors draw their own).
    pub fn reseed(&mut self, seed: u64) {
        if let RolloutSource::Local(worker) = self {
            worker.reseed(seed);
        }
    }

    /// Applies the curriculum to local envs (`reset`: and resets them, as at a resume); remote
    /// actors get it with the next policy update.
    pub fn apply_curriculum(&mut self, curriculum: &CurriculumState, reset: bool) -> Result<()> {
        let RolloutSource::Local(worker) = self else {
            return Ok(());
        };
        let envs = &mut worker.envs;
        envs.set_terrain_levels(&curriculum.terrain_levels)?;
        envs.set_command_ranges(curriculum.lin_vel_x, curriculum.lin_vel_y, curriculum.ang_vel_yaw)?;
        if reset {
            envs.reset_all();
        }
        Ok(())
    }

    /// One rollout of `steps` steps per env with the networks' current policy (version `version`).
    pub fn collect(
        &mut self,
        networks: &StageNetworks,
        steps: usize,
        version: u64,
        curriculum: &CurriculumState,
    ) -> Result<(Rollout, GatherStats)> {
        match self {
            RolloutSource::Local(worker) => Ok((collect_local(worker, networks, steps)?, GatherStats::default())),
            RolloutSource::Remote(hub) => {
                let published = published(networks, version, curriculum);
                let std = published.std.clone();
                hub.publish(published);
                let gathered = hub.gather();
                let max_policy_lag = gathered
                    .parts
                    .iter()
                    .filter_map(|part| part.chunks.first().map(|chunk| version.saturating_sub(chunk.policy_version)))
                    .max()
                    .unwrap_or(0);
                let stats = GatherStats {
                    wait_s: gathered.waited_s,
                    actors: gathered.parts.len(),
                    expected_envs: gathered.expected_envs,
                    max_policy_lag,
                };
                let rollout = hub.with_continuations(|continuations| {
                    assemble::assemble(&gathered.parts, &hub.layout, &std, continuations)
                });
                Ok((rollout, stats))
            }
        }
    }
}

fn collect_local(worker: &mut RolloutWorker, networks: &StageNetworks, steps: usize) -> Result<Rollout> {
    match networks {
        StageNetworks::Nominal(networks) => {
            let policy = thermoloco_actor::NominalPolicy::from_tensors(
                networks.sizes.policy.clone(),
                &networks.policy_tensors(),
            )?;
            Ok(worker.collect(&policy, steps, false)?)
        }
        StageNetworks::Residual { frozen, networks, .. } => {
            let layout = worker.envs.layout();
            let (latent_offset, _) = layout.actor_block("latent").expect("the residual layout has a latent block");
            let policy = ResidualPolicy::from_tensors(
                frozen.clone(),
                networks.sizes.input,
                latent_offset,
                &networks.sizes.actor_hidden,
                &networks.policy_tensors(),
            )?;
            Ok(worker.collect_residual(&policy, steps, false)?)
        }
    }
}
