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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint;

    /// A residual checkpoint the repository keeps (RESULTS.md, section 4's capped run B).
    const RESIDUAL: &str = "../checkpoints/residual-per-robot-lr1e-3/iter_0000300";

    /// `count` rows of `width` deterministic inputs of order 1.
    fn inputs(count: usize, width: usize, phase: f32) -> Vec<f32> {
        (0..count * width).map(|index| (index as f32 * 0.37 + phase).sin()).collect()
    }

    #[test]
    fn an_exported_residual_acts_as_its_checkpoint_without_critic_or_moments() {
        let source = checkpoint::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(RESIDUAL)).unwrap();
        let folder = tempfile::tempdir().unwrap();
        let exported = checkpoint::load(&checkpoint::export_policy(&source, folder.path()).unwrap()).unwrap();
        let kept: Vec<&String> = exported.tensors.keys().collect();
        assert!(kept.iter().any(|name| name.starts_with("frozen.encoder.")), "{kept:?}");
        assert!(kept.iter().any(|name| name.starts_with("net.residual.")), "{kept:?}");
        assert!(kept.contains(&&"net.residual_std".to_string()) && kept.contains(&&"frozen.std".to_string()));
        let dropped = |name: &&String| name.starts_with("net.residual_critic.") || name.starts_with("adam.");
        assert!(!kept.iter().any(dropped), "{kept:?}");
        assert!(source.tensors.keys().any(|name| dropped(&name)), "the source has what the export drops");
        let (original, config) = trained_of(&source).unwrap();
        let (shipped, _) = trained_of(&exported).unwrap();
        let layout = config.env.layout();
        let (histories, observations) = (inputs(4, layout.history_size, 0.1), inputs(4, layout.actor_size, 0.7));
        let before = original.act(&histories, &observations, 4);
        let after = shipped.act(&histories, &observations, 4);
        assert_eq!(before.mean, after.mean);
        assert_eq!(before.nominal, after.nominal);
        assert!(before.mean.iter().any(|value| value.abs() > 1e-3), "the residual acts: {:?}", before.mean);
    }

    #[test]
    fn a_checkpoint_with_no_actor_of_its_stage_is_not_exported() {
        let mut source = checkpoint::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(RESIDUAL)).unwrap();
        source.tensors.retain(|name, _| !name.starts_with("net.residual."));
        let folder = tempfile::tempdir().unwrap();
        let error = checkpoint::export_policy(&source, folder.path()).unwrap_err().to_string();
        assert!(error.contains("net.residual.") && error.contains("residual checkpoint"), "{error}");
    }
}
