//! The acting policy of a checkpoint of any stage: what evaluations, exports and the residual
//! stage's frozen nominal read from a checkpoint, with no libtorch.

use std::path::Path;

use thermoloco_actor::acting::{self, ActingPolicy, FROZEN_PREFIX, NET_PREFIX};
use thermoloco_actor::{NominalPolicy, PolicyShape};
use thermoloco_envs::{ObservationLayout, Stage};

use crate::checkpoint::Checkpoint;
use crate::config::TrainConfig;
use crate::error::Result;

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

/// The frozen nominal of stage 2 from its unprefixed acting tensors: it always has the HIM encoder
/// (eq. 5 needs its latent).
pub fn frozen_nominal(config: &TrainConfig, tensors: &thermoloco_actor::NamedTensors) -> Result<NominalPolicy> {
    let layout = config.env.layout();
    Ok(NominalPolicy::from_tensors(policy_shape(config, &layout, true), tensors)?)
}

/// Loads any trained checkpoint (nominal, MTP or residual) or shipped policy by path or name; a
/// residual checkpoint carries its frozen nominal (`frozen.` tensors).
pub fn load_trained(path: &Path) -> Result<(ActingPolicy, TrainConfig)> {
    trained_of(&crate::policies::load(path)?)
}

/// The acting policy of a loaded checkpoint of any stage and the config it was trained with.
pub fn trained_of(found: &Checkpoint) -> Result<(ActingPolicy, TrainConfig)> {
    let config = found.meta.config.clone();
    let layout = config.env.layout();
    let frozen = match config.env.stage {
        Stage::Residual => Some(frozen_nominal(&config, &acting::with_prefix(&found.tensors, FROZEN_PREFIX))?),
        Stage::Nominal | Stage::Mtp => None,
    };
    let shape = policy_shape(&config, &layout, layout.actor_block("v_hat").is_some());
    let tensors = acting::with_prefix(&found.tensors, NET_PREFIX);
    let policy = ActingPolicy::build(shape, &layout, &config.residual.actor_hidden, &tensors, frozen)?;
    Ok((policy, config))
}
