//! The error type of the envs crate.

use std::path::PathBuf;

/// Everything that can go wrong while loading or running environments.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// A configuration value is out of range or inconsistent; names the field.
    #[error("invalid config field `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted path of the offending field, e.g. `control.kp`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A TOML document could not be parsed (the message carries line and column).
    #[error("cannot parse {what}: {source}")]
    Toml {
        /// Which document failed (`robot file`, `env config`, or a path).
        what: String,
        /// The parser's error, with location.
        #[source]
        source: toml::de::Error,
    },
    /// A file could not be read or written.
    #[error("cannot access {path}: {source}")]
    Io {
        /// The path at fault.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A thermal log is malformed; names the file, line and column.
    #[error("bad thermal log {location}: {reason}")]
    Log {
        /// `path, line N, column NAME` as far as known.
        location: String,
        /// What is wrong.
        reason: String,
    },
    /// The robot description is inconsistent (unknown parent, bad axis, ...).
    #[error("invalid robot description: {0}")]
    InvalidRobot(String),
    /// A buffer passed to `step` has the wrong length.
    #[error("buffer `{name}` has length {actual}, expected {expected}")]
    BufferSize {
        /// Which buffer.
        name: &'static str,
        /// Length that was passed.
        actual: usize,
        /// Length the layout requires.
        expected: usize,
    },
    /// An action value is not finite.
    #[error("action buffer `{name}` holds a non-finite value at index {index}")]
    NonFiniteAction {
        /// Which buffer.
        name: &'static str,
        /// Flat index of the first bad value.
        index: usize,
    },
    /// The requested stage needs a part of the env that this configuration lacks.
    #[error("stage `{stage}` is not available: {reason}")]
    StageUnavailable {
        /// The stage that was requested.
        stage: String,
        /// Why it cannot run.
        reason: String,
    },
}

/// Shorthand result type of the envs crate.
pub type Result<T> = std::result::Result<T, EnvError>;

/// Builds an [`EnvError::InvalidConfig`] for `field`.
pub fn invalid(field: &str, reason: impl Into<String>) -> EnvError {
    EnvError::InvalidConfig { field: field.to_string(), reason: reason.into() }
}
