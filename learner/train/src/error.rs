//! The error type of the training crate.

use std::path::PathBuf;

/// What can go wrong while training.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A config, a checkpoint or a rollout source failed (names the field or path at fault).
    #[error(transparent)]
    Core(#[from] thermoloco_core::CoreError),
    /// A setting of the training run itself is unusable; names it.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted field path.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint's tensors do not fit the networks; names the tensor.
    #[error("bad checkpoint {path}: {reason}")]
    Checkpoint {
        /// The checkpoint path or tensor name.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// File I/O failed.
    #[error("cannot access {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// The envs failed.
    #[error(transparent)]
    Env(#[from] thermoloco_envs::EnvError),
    /// The rollout worker failed.
    #[error(transparent)]
    Actor(#[from] thermoloco_actor::ActorError),
    /// The actor protocol refused something.
    #[error(transparent)]
    Remote(#[from] thermoloco_service::RemoteError),
    /// A reference implementation a benchmark compares with (rsl_rl) failed.
    #[error("reference: {0}")]
    Reference(String),
    /// The metrics recorder or its endpoint failed.
    #[error("metrics: {0}")]
    Metrics(String),
}

/// Shorthand result type of the training crate.
pub type Result<T> = std::result::Result<T, LearnerError>;

/// Builds an [`LearnerError::InvalidConfig`].
pub fn invalid(field: &str, reason: impl Into<String>) -> LearnerError {
    LearnerError::InvalidConfig { field: field.to_string(), reason: reason.into() }
}
