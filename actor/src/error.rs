//! The error type of the actor crate.

/// What can go wrong in a rollout worker.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// A weight tensor is missing from a policy update.
    #[error("policy weights lack tensor `{0}`")]
    MissingTensor(String),
    /// A weight tensor has the wrong shape or element count.
    #[error("tensor `{name}` has shape {actual:?}, expected {expected}")]
    BadShape {
        /// Tensor name.
        name: String,
        /// Shape received.
        actual: Vec<usize>,
        /// What was expected.
        expected: String,
    },
    /// A weight is NaN or infinite.
    #[error("tensor `{0}` holds a non-finite value")]
    NonFinite(String),
    /// The env failed.
    #[error(transparent)]
    Env(#[from] thermoloco_envs::EnvError),
    /// A policy update's tensor is malformed.
    #[error(transparent)]
    Tensor(#[from] thermoloco_proto::TensorError),
    /// A policy cannot be built from what it was given (a residual without its frozen nominal, say).
    #[error("policy `{field}`: {reason}")]
    InvalidPolicy {
        /// What is missing or wrong.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The learner's reply cannot be used; says which field.
    #[error("learner reply field `{field}`: {reason}")]
    BadReply {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The transport failed (connect, URL, stream).
    #[error("transport: {0}")]
    Transport(String),
    /// The learner answered an RPC with an error status.
    #[error("learner answered {0}")]
    Status(#[from] tonic::Status),
}

/// Shorthand result type of the actor crate.
pub type Result<T> = std::result::Result<T, ActorError>;
