//! The error type of the evaluation crate.

/// What can go wrong in an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// An evaluation parameter is out of range; names it.
    #[error("invalid evaluation parameter `{field}`: {reason}")]
    InvalidParameter {
        /// The parameter.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// An unknown scenario, policy or evaluation id.
    #[error("unknown {what} `{name}`")]
    NotFound {
        /// What kind of thing.
        what: String,
        /// The name asked for.
        name: String,
    },
    /// The evaluation was cancelled (asked to, or its client went away).
    #[error("evaluation cancelled")]
    Cancelled,
    /// The evaluator runs its limit of evaluations already.
    #[error("the evaluator runs {0} evaluations already; try again later")]
    Busy(usize),
    /// A checkpoint or config could not be used.
    #[error(transparent)]
    Core(#[from] thermoloco_core::CoreError),
    /// The policy or its rollout failed.
    #[error(transparent)]
    Actor(#[from] thermoloco_actor::ActorError),
    /// The envs failed.
    #[error(transparent)]
    Env(#[from] thermoloco_envs::EnvError),
    /// A replay was asked of an evaluator built without the `replay` feature.
    #[error(
        "this evaluator was built without replays (cargo feature `replay`); `parameters.replay_robots` must be unset"
    )]
    ReplayUnavailable,
    /// The replay recording failed.
    #[error("replay: {0}")]
    Replay(String),
}

/// Shorthand result type of the evaluation crate.
pub type Result<T> = std::result::Result<T, EvalError>;

/// Builds an [`EvalError::InvalidParameter`].
pub fn invalid(field: &str, reason: impl Into<String>) -> EvalError {
    EvalError::InvalidParameter { field: field.to_string(), reason: reason.into() }
}
