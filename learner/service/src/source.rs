//! Rollouts from remote actors, as the training loop sees them: each collection publishes the
//! policy version and its curricula on the hub, waits under the straggler rule, and assembles the
//! actors' chunks into one rollout.

use std::sync::Arc;

use thermoloco_actor::{NamedTensors, Rollout};
use thermoloco_core::curriculum::CurriculumState;
use thermoloco_core::source::{GatherStats, PolicyWeights, RolloutSource};
use thermoloco_envs::EnvConfig;
use thermoloco_proto::f32_tensor;
use thermoloco_proto::v1::{CommandRanges, Tensor as WireTensor};

use crate::{assemble, Hub, Published};

/// Remote actors behind a hub.
pub struct RemoteSource {
    /// The hub the service answers from for this stage.
    pub hub: Arc<Hub>,
}

fn wire_tensors(named: &NamedTensors) -> Vec<WireTensor> {
    named.iter().map(|(name, tensor)| f32_tensor(name, &tensor.shape, &tensor.values)).collect()
}

/// What actors need for a policy version: the weights they run and the curriculum assignments.
pub fn published(weights: &PolicyWeights, curriculum: &CurriculumState) -> Published {
    Published {
        version: weights.version,
        tensors: wire_tensors(&weights.tensors),
        frozen: wire_tensors(&weights.frozen),
        terrain_levels: curriculum.terrain_levels.iter().map(|level| *level as u32).collect(),
        commands: CommandRanges {
            lin_vel_x_low: curriculum.lin_vel_x[0],
            lin_vel_x_high: curriculum.lin_vel_x[1],
            lin_vel_y_low: curriculum.lin_vel_y[0],
            lin_vel_y_high: curriculum.lin_vel_y[1],
            ang_vel_yaw_low: curriculum.ang_vel_yaw[0],
            ang_vel_yaw_high: curriculum.ang_vel_yaw[1],
        },
        std: weights.std.clone(),
    }
}

impl RolloutSource for RemoteSource {
    fn collect(
        &mut self,
        weights: &PolicyWeights,
        _steps: usize,
        curriculum: &CurriculumState,
    ) -> thermoloco_core::Result<(Rollout, GatherStats)> {
        let version = weights.version;
        self.hub.publish(published(weights, curriculum));
        let gathered = self.hub.gather();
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
        let hub = &self.hub;
        let rollout = hub.with_continuations(|continuations| {
            assemble::assemble(&gathered.parts, &hub.layout, &weights.std, continuations)
        });
        Ok((rollout, stats))
    }

    fn reseed(&mut self, _seed: u64) {}

    fn apply_curriculum(&mut self, _curriculum: &CurriculumState, _reset: bool) -> thermoloco_core::Result<()> {
        Ok(())
    }

    fn rebuild_envs(&mut self, _env: EnvConfig, _threads: usize) -> thermoloco_core::Result<()> {
        Ok(())
    }

    fn initial_terrain_levels(&self) -> Option<Vec<usize>> {
        None
    }
}
