//! The policies shipped in the repository (`learner/policies/`), embedded in the binary so that evaluations,
//! clients, demos and the residual stage work on a fresh clone without training first. `PROVENANCE.md` next
//! to each says how it was made.

use std::path::Path;

use crate::checkpoint::{self, Checkpoint};
use crate::error::Result;

/// The name that stands for the shipped default nominal policy wherever a checkpoint path is taken.
pub const DEFAULT: &str = "default";

/// The name that stands for the shipped terrain nominal policy (NLP), which `--nominal nlp` freezes for stage 2.
pub const NLP: &str = "nlp";

/// The name that stands for the first terrain nominal, trained on frictionless joints, kept for comparison.
pub const NLP_FRICTIONLESS: &str = "nlp-frictionless";

/// The name that stands for the shipped thermal residual policy (Ours), which carries its frozen nominal.
pub const OURS: &str = "ours";

/// The name that stands for the shipped single thermal policy (the paper's MTP baseline), which observes temperature.
pub const MTP: &str = "mtp";

/// One policy embedded in the binary.
struct ShippedPolicy {
    /// The name that stands for it in place of a checkpoint path.
    name: &'static str,
    /// Its folder in the repository (reported in errors).
    folder: &'static str,
    /// Its `meta.json`.
    meta: &'static [u8],
    /// Its `weights.safetensors`.
    weights: &'static [u8],
    /// Its `PROVENANCE.md`.
    provenance: &'static str,
}

/// The shipped policy of `learner/policies/<folder>/`, embedded under `name`.
macro_rules! shipped {
    ($name:expr, $folder:literal) => {
        ShippedPolicy {
            name: $name,
            folder: concat!("learner/policies/", $folder),
            meta: include_bytes!(concat!("../../policies/", $folder, "/meta.json")),
            weights: include_bytes!(concat!("../../policies/", $folder, "/weights.safetensors")),
            provenance: include_str!(concat!("../../policies/", $folder, "/PROVENANCE.md")),
        }
    };
}

/// Every shipped policy: the flat default (learner/policies/default/PROVENANCE.md), the terrain
/// nominal (learner/policies/nlp/PROVENANCE.md), the residual on the joint-loss nominal
/// (learner/policies/ours/PROVENANCE.md), the MTP baseline (learner/policies/mtp/PROVENANCE.md)
/// and the first terrain nominal (learner/policies/nlp-frictionless/PROVENANCE.md).
const SHIPPED: [ShippedPolicy; 5] = [
    shipped!(DEFAULT, "default"),
    shipped!(NLP, "nlp"),
    shipped!(OURS, "ours"),
    shipped!(MTP, "mtp"),
    shipped!(NLP_FRICTIONLESS, "nlp-frictionless"),
];

/// The names of every shipped policy.
pub fn names() -> impl Iterator<Item = &'static str> {
    SHIPPED.iter().map(|shipped| shipped.name)
}

/// The `PROVENANCE.md` of a shipped policy (`None` for another name).
pub fn provenance(name: &str) -> Option<&'static str> {
    SHIPPED.iter().find(|shipped| shipped.name == name).map(|shipped| shipped.provenance)
}

/// Loads `path`, or the embedded policy when `path` is one of the shipped names ([`names`]).
pub fn load(path: &Path) -> Result<Checkpoint> {
    if let Some(shipped) = SHIPPED.iter().find(|shipped| path == Path::new(shipped.name)) {
        return checkpoint::from_parts(Path::new(shipped.folder), shipped.meta, shipped.weights);
    }
    checkpoint::load(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_policy_loads_and_verifies_without_its_critic() {
        for name in [DEFAULT, NLP, NLP_FRICTIONLESS] {
            let policy = load(Path::new(name)).unwrap();
            assert!(policy.tensors.contains_key("net.std"), "{name}");
            assert!(policy.tensors.contains_key("net.encoder.0.weight"), "{name}");
            assert!(policy.tensors.keys().all(|tensor| !tensor.starts_with("net.critic.")), "{name}");
        }
        let ours = load(Path::new(OURS)).unwrap();
        assert_eq!(ours.meta.config.env.stage, thermoloco_envs::Stage::Residual);
        for kept in ["net.residual_std", "frozen.std", "frozen.encoder.0.weight", "net.residual.0.weight"] {
            assert!(ours.tensors.contains_key(kept), "{kept}");
        }
        assert!(ours.tensors.keys().all(|tensor| !tensor.starts_with("net.residual_critic.")));
        assert!(ours.tensors.keys().all(|tensor| !tensor.starts_with("adam.")));
        let mtp = load(Path::new(MTP)).unwrap();
        assert_eq!(mtp.meta.config.env.stage, thermoloco_envs::Stage::Mtp);
        for kept in ["net.std", "net.encoder.0.weight"] {
            assert!(mtp.tensors.contains_key(kept), "{kept}");
        }
        assert!(mtp.tensors.keys().all(|tensor| !tensor.starts_with("net.critic.") && !tensor.starts_with("adam.")));
    }

    #[test]
    fn a_path_that_is_not_a_shipped_name_is_read_from_disk() {
        let error = load(Path::new("no/such/checkpoint")).unwrap_err().to_string();
        assert!(error.contains("no/such/checkpoint"), "{error}");
    }
}
