//! Where rollouts come from, as the training loop sees it: a [`RolloutSource`] takes the weights of
//! one policy version and the curricula, and gives back one rollout. [`LocalSource`] steps envs in
//! this process (tests, benchmarks); the actor service's `RemoteSource` gathers them from actors
//! over gRPC. The runner knows only this trait.

use thermoloco_actor::{ActingPolicy, NamedTensors, PolicyShape, Rollout, RolloutWorker};
use thermoloco_envs::{EnvConfig, VecEnv};

use crate::curriculum::CurriculumState;
use crate::error::Result;

/// The weights of one policy version, as actors run it (plain tensors, unprefixed names).
#[derive(Debug, Clone)]
pub struct PolicyWeights {
    /// Policy version (the iteration that publishes it).
    pub version: u64,
    /// The trained actor's tensors: the nominal's `encoder.*`, `actor.*`, `std`, or the residual's
    /// `residual.*`, `residual_std`.
    pub tensors: NamedTensors,
    /// Stage 2: the frozen nominal's acting tensors (empty in the other stages).
    pub frozen: NamedTensors,
    /// The trained actor's sampling std, shape [12].
    pub std: Vec<f32>,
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

/// A source of rollouts for the training loop.
pub trait RolloutSource: Send {
    /// One rollout of `steps` steps per env with the policy `weights`, under `curriculum`.
    fn collect(
        &mut self,
        weights: &PolicyWeights,
        steps: usize,
        curriculum: &CurriculumState,
    ) -> Result<(Rollout, GatherStats)>;

    /// Restarts the action noise of local envs (remote actors draw their own).
    fn reseed(&mut self, seed: u64);

    /// Applies the curriculum to local envs (`reset`: and resets them, as at a resume); remote
    /// actors get it with the next policy update.
    fn apply_curriculum(&mut self, curriculum: &CurriculumState, reset: bool) -> Result<()>;

    /// Rebuilds local envs from `env` (as a resume does); remote actors keep theirs.
    fn rebuild_envs(&mut self, env: EnvConfig, threads: usize) -> Result<()>;

    /// Terrain levels the envs start on, when the source's envs drew them (local envs); `None`
    /// when the learner assigns them (remote actors).
    fn initial_terrain_levels(&self) -> Option<Vec<usize>>;
}

/// Envs stepped in this process by a [`RolloutWorker`] with the pure-Rust policy.
pub struct LocalSource {
    /// The worker and its envs.
    pub worker: RolloutWorker,
    /// Shape of the nominal policy (nominal and MTP stages).
    shape: PolicyShape,
    /// Hidden sizes of the residual actor (stage 2).
    residual_hidden: Vec<usize>,
    /// Shape of the frozen nominal of stage 2 (always with the HIM encoder).
    frozen_shape: PolicyShape,
}

impl LocalSource {
    /// A source over `worker`, acting with policies of `shape` (stage 2: residuals of
    /// `residual_hidden` on a frozen nominal of `frozen_shape`).
    pub fn new(
        worker: RolloutWorker,
        shape: PolicyShape,
        residual_hidden: Vec<usize>,
        frozen_shape: PolicyShape,
    ) -> Self {
        Self { worker, shape, residual_hidden, frozen_shape }
    }

    /// The acting policy of `weights` for these envs.
    pub fn acting_policy(&self, weights: &PolicyWeights) -> Result<ActingPolicy> {
        let layout = self.worker.envs.layout();
        let frozen = match weights.frozen.is_empty() {
            true => None,
            false => Some(thermoloco_actor::NominalPolicy::from_tensors(self.frozen_shape.clone(), &weights.frozen)?),
        };
        Ok(ActingPolicy::build(self.shape.clone(), layout, &self.residual_hidden, &weights.tensors, frozen)?)
    }
}

impl RolloutSource for LocalSource {
    fn collect(
        &mut self,
        weights: &PolicyWeights,
        steps: usize,
        _curriculum: &CurriculumState,
    ) -> Result<(Rollout, GatherStats)> {
        let policy = self.acting_policy(weights)?;
        let rollout = self.worker.collect(&policy, steps, false, &mut |_, _| {})?;
        Ok((rollout, GatherStats::default()))
    }

    fn reseed(&mut self, seed: u64) {
        self.worker.reseed(seed);
    }

    fn apply_curriculum(&mut self, curriculum: &CurriculumState, reset: bool) -> Result<()> {
        let envs = &mut self.worker.envs;
        envs.set_terrain_levels(&curriculum.terrain_levels)?;
        envs.set_command_ranges(curriculum.lin_vel_x, curriculum.lin_vel_y, curriculum.ang_vel_yaw)?;
        if reset {
            envs.reset_all();
        }
        Ok(())
    }

    fn rebuild_envs(&mut self, env: EnvConfig, threads: usize) -> Result<()> {
        self.worker.envs = VecEnv::new(env, threads)?;
        Ok(())
    }

    fn initial_terrain_levels(&self) -> Option<Vec<usize>> {
        Some(self.worker.envs.terrain_levels())
    }
}
