//! The one acting policy of every stage, as rollouts, evaluations, actors and the learner's local
//! source run it: a nominal (or MTP) policy, or stage 2's residual policy on its frozen nominal.
//!
//! Checkpoint tensor names carry a prefix: `net.` for the trained networks, `frozen.` for the
//! frozen nominal a residual checkpoint carries; [`with_prefix`] is the one place that strips it.

use thermoloco_envs::layout::LATENT_SIZE;
use thermoloco_envs::{ObservationLayout, Stage};

use crate::error::{ActorError, Result};
use crate::mlp::NamedTensors;
use crate::policy::{NominalPolicy, PolicyShape, ResidualPolicy};

/// Prefix of the trained networks' tensors in a checkpoint.
pub const NET_PREFIX: &str = "net.";

/// Prefix of the frozen nominal's tensors in a residual checkpoint.
pub const FROZEN_PREFIX: &str = "frozen.";

/// The tensors named `PREFIX<name>`, renamed `<name>` (`prefix` is [`NET_PREFIX`] or [`FROZEN_PREFIX`]).
pub fn with_prefix(tensors: &NamedTensors, prefix: &str) -> NamedTensors {
    tensors
        .iter()
        .filter_map(|(name, tensor)| name.strip_prefix(prefix).map(|short| (short.to_string(), tensor.clone())))
        .collect()
}

/// Whether a nominal network variable (unprefixed) belongs to the acting policy: actor, encoder and
/// std, not the critic, the HIM target encoder or the prototypes.
pub fn is_acting_variable(name: &str) -> bool {
    name.starts_with("actor.") || name.starts_with("encoder.") || name == "std"
}

/// Whether a residual network variable (unprefixed) belongs to the acting policy: the residual actor
/// and its std, not the residual critic.
pub fn is_residual_acting_variable(name: &str) -> bool {
    name.starts_with("residual.") || name == "residual_std"
}

/// Whether a prefixed checkpoint tensor belongs to the acting policy of a checkpoint of `stage`: the
/// nominal's (or MTP's) actor, encoder and std; in stage 2 the frozen nominal's and the residual's.
pub fn is_acting_tensor(stage: Stage, prefixed: &str) -> bool {
    if let Some(name) = prefixed.strip_prefix(NET_PREFIX) {
        return match stage {
            Stage::Residual => is_residual_acting_variable(name),
            Stage::Nominal | Stage::Mtp => is_acting_variable(name),
        };
    }
    stage == Stage::Residual && prefixed.strip_prefix(FROZEN_PREFIX).is_some_and(is_acting_variable)
}

/// The acting part of a nominal checkpoint's `net.` tensors, unprefixed (what stage 2 freezes).
pub fn acting_tensors(tensors: &NamedTensors) -> NamedTensors {
    with_prefix(tensors, NET_PREFIX).into_iter().filter(|(name, _)| is_acting_variable(name)).collect()
}

/// A trained policy of any stage, acting on a `VecEnv`'s buffers.
#[derive(Debug, Clone)]
pub enum ActingPolicy {
    /// A nominal or MTP policy and the stage whose observations it reads.
    Nominal {
        /// The policy.
        policy: NominalPolicy,
        /// `Stage::Nominal` or `Stage::Mtp` (whose frame carries the temperatures).
        stage: Stage,
    },
    /// The residual policy with the frozen nominal it was trained on.
    Residual(ResidualPolicy),
}

/// What the policy does with one step's observations.
#[derive(Debug, Clone)]
pub struct Acted {
    /// The inputs the trained actor read, shape [N, input]: the histories for a nominal policy, the
    /// residual observations with the latent filled in for stage 2.
    pub inputs: Option<Vec<f32>>,
    /// Means of the trained actor, shape [N, 12].
    pub mean: Vec<f32>,
    /// The frozen nominal's actions in stage 2 (its means), shape [N, 12].
    pub nominal: Option<Vec<f32>>,
    /// The frozen encoder's latent in stage 2, shape [N, 16] (the critic's latent block).
    pub latent: Option<Vec<f32>>,
}

impl ActingPolicy {
    /// The policy for `layout` from unprefixed tensors: a nominal or MTP policy (`frozen` unused), or
    /// a residual of `residual_hidden` layers on `frozen` (required in stage 2).
    pub fn build(
        shape: PolicyShape,
        layout: &ObservationLayout,
        residual_hidden: &[usize],
        tensors: &NamedTensors,
        frozen: Option<NominalPolicy>,
    ) -> Result<Self> {
        if layout.stage != Stage::Residual {
            let policy = NominalPolicy::from_tensors(shape, tensors)?;
            return Ok(ActingPolicy::Nominal { policy, stage: layout.stage });
        }
        let nominal = frozen.ok_or(ActorError::InvalidPolicy {
            field: "frozen",
            reason: "the residual stage needs the frozen nominal policy".into(),
        })?;
        let (latent_offset, _) = layout.actor_block("latent").ok_or(ActorError::InvalidPolicy {
            field: "latent",
            reason: "the residual layout has no latent block".into(),
        })?;
        let residual =
            ResidualPolicy::from_tensors(nominal, layout.actor_size, latent_offset, residual_hidden, tensors)?;
        Ok(ActingPolicy::Residual(residual))
    }

    /// The stage whose observations the policy reads.
    pub fn stage(&self) -> Stage {
        match self {
            ActingPolicy::Nominal { stage, .. } => *stage,
            ActingPolicy::Residual(_) => Stage::Residual,
        }
    }

    /// The sampling std of the trained actor, shape [12].
    pub fn std(&self) -> &[f32] {
        match self {
            ActingPolicy::Nominal { policy, .. } => &policy.std,
            ActingPolicy::Residual(policy) => &policy.std,
        }
    }

    /// The HIM encoder's velocity estimates v_hat of `count` envs' histories [N, history], shape
    /// [N, 3], in the critic's scaled units; `None` without an estimator and for a residual policy
    /// (its rollouts keep the residual observations, not the frozen encoder's histories).
    pub fn velocity_estimates(&self, histories: &[f32], count: usize) -> Option<Vec<f32>> {
        match self {
            ActingPolicy::Nominal { policy, .. } if policy.shape.estimator => Some(policy.encode(histories, count).0),
            _ => None,
        }
    }

    /// One forward pass on `count` envs' histories [N, history] and residual observations [N, 73]
    /// (empty outside stage 2).
    pub fn act(&self, histories: &[f32], residual_observations: &[f32], count: usize) -> Acted {
        match self {
            ActingPolicy::Nominal { policy, .. } => {
                let output = policy.forward(histories, count);
                Acted { inputs: None, mean: output.mean, nominal: None, latent: None }
            }
            ActingPolicy::Residual(policy) => {
                let output = policy.forward(histories, residual_observations, count);
                Acted {
                    inputs: Some(output.inputs),
                    mean: output.mean,
                    nominal: Some(output.nominal),
                    latent: Some(output.latent),
                }
            }
        }
    }

    /// The latent hook of stage 2: the frozen encoder's latent of `histories` [N, history], which
    /// fills the critic's latent block; `None` for a nominal policy, whose critic has none.
    pub fn critic_latent(&self, histories: &[f32], count: usize) -> Option<Vec<f32>> {
        match self {
            ActingPolicy::Nominal { .. } => None,
            ActingPolicy::Residual(policy) => Some(policy.nominal.encode(histories, count).1),
        }
    }
}

/// Writes `latent` [N, 16] into the latent block (at `offset`) of the critic rows `critic` [N, width].
pub fn fill_latent(critic: &mut [f32], width: usize, offset: usize, latent: &[f32]) {
    for (row, z) in critic.chunks_exact_mut(width).zip(latent.chunks_exact(LATENT_SIZE)) {
        row[offset..offset + LATENT_SIZE].copy_from_slice(z);
    }
}
