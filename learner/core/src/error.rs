//! The error type of the core crate.

use std::path::PathBuf;

/// What can go wrong reading configs and checkpoints, or collecting rollouts.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A configuration value is invalid; names the field.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted field path.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A TOML config could not be parsed.
    #[error("cannot parse config {what}: {source}")]
    Toml {
        /// Which document.
        what: String,
        /// Parser error with location.
        #[source]
        source: toml::de::Error,
    },
    /// A config could not be written as TOML.
    #[error("cannot write config as toml: {0}")]
    TomlWrite(#[from] toml::ser::Error),
    /// A checkpoint is missing, truncated or corrupted; names the path.
    #[error("bad checkpoint {path}: {reason}")]
    Checkpoint {
        /// The checkpoint path.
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
    /// The envs failed.
    #[error(transparent)]
    Env(#[from] thermoloco_envs::EnvError),
    /// The rollout worker or a policy's tensors failed.
    #[error(transparent)]
    Actor(#[from] thermoloco_actor::ActorError),
    /// A rollout source failed (remote actors, the transport).
    #[error("rollout source: {0}")]
    Source(String),
}

/// Shorthand result type of the core crate.
pub type Result<T> = std::result::Result<T, CoreError>;

/// Builds a [`CoreError::InvalidConfig`].
pub fn invalid(field: &str, reason: impl Into<String>) -> CoreError {
    CoreError::InvalidConfig { field: field.to_string(), reason: reason.into() }
}
