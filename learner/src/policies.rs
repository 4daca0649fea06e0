//! The policies shipped in the repository (`learner/policies/`), embedded in the binary so that evaluations,
//! clients and demos work on a fresh clone without training first. `PROVENANCE.md` next to each says
//! how it was made.

use std::path::Path;

use crate::checkpoint::{self, Checkpoint};
use crate::error::Result;

/// The name that stands for the shipped default nominal policy wherever a checkpoint path is taken.
pub const DEFAULT: &str = "default";

/// The default policy (the paper's recipe on flat ground; see learner/policies/default/PROVENANCE.md).
const DEFAULT_META: &[u8] = include_bytes!("../policies/default/meta.json");
const DEFAULT_WEIGHTS: &[u8] = include_bytes!("../policies/default/weights.safetensors");

/// Loads `path`, or the embedded default policy when `path` is `default`.
pub fn load(path: &Path) -> Result<Checkpoint> {
    if path == Path::new(DEFAULT) {
        return checkpoint::from_parts(Path::new("learner/policies/default"), DEFAULT_META, DEFAULT_WEIGHTS);
    }
    checkpoint::load(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_policy_loads_and_verifies() {
        let policy = load(Path::new(DEFAULT)).unwrap();
        assert!(policy.tensors.contains_key("net.std"));
        assert!(policy.tensors.keys().all(|name| !name.starts_with("net.critic.")));
    }
}
