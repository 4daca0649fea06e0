//! The error type of the training crate.

use std::path::{Path, PathBuf};

use thermoloco_core::CoreError;

/// What can go wrong while training.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A config, a checkpoint or a rollout source failed (names the field or path at fault).
    #[error(transparent)]
    Core(#[from] thermoloco_core::CoreError),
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

/// A config field at fault (`thermoloco_core::CoreError::InvalidConfig`).
pub fn invalid(field: &str, reason: impl Into<String>) -> LearnerError {
    LearnerError::Core(thermoloco_core::invalid(field, reason))
}

/// The error of a failed file operation on `path`, for `map_err`.
pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> LearnerError + '_ {
    move |source| LearnerError::Core(CoreError::Io { path: path.to_path_buf(), source })
}

/// A checkpoint tensor that does not fit the networks (`name` is the tensor).
pub fn bad_tensor(name: &str, reason: impl Into<String>) -> LearnerError {
    LearnerError::Core(CoreError::Checkpoint { path: PathBuf::from(name), reason: reason.into() })
}
