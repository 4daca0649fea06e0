//! thermoloco-core: what the training crate, the actor service and the evaluations share, with no
//! libtorch in its dependency tree: the typed training config and its presets, the checkpoint
//! format and its checks, the shipped policies, the curricula, the acting policy of a checkpoint,
//! and the rollout-source interface the training loop collects through.

pub mod checkpoint;
pub mod config;
pub mod curriculum;
pub mod error;
pub mod policies;
pub mod source;
pub mod trained;
pub mod value_targets;

pub use config::TrainConfig;
pub use error::{invalid, CoreError, Result};
pub use source::{GatherStats, LocalSource, PolicyWeights, RolloutSource};
pub use trained::{load_trained, policy_shape, trained_of};
