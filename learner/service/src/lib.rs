//! thermoloco-service: the learner's side of the actor protocol, with no libtorch. The learner
//! publishes each policy version and gathers the actors' rollouts over gRPC (`server`, the thin
//! tonic shell), checking every chunk (`chunk`) before it is kept (`hub`) and merged into one
//! rollout (`assemble`) that the PPO update takes exactly as an in-process one. `source` is the
//! training loop's view of it: a `RolloutSource` whose rollouts come from the hub.

pub mod assemble;
pub mod bench;
pub mod chunk;
pub mod hub;
pub mod server;
pub mod source;

pub use hub::{Hub, HubMetrics, Published};
pub use source::RemoteSource;
pub use thermoloco_core::config::RemoteConfig;

use std::sync::{Arc, RwLock};

/// The hub of the stage being trained; the service answers from whichever is installed (actors of
/// a finished stage find their sessions gone and register with the next).
#[derive(Default)]
pub struct HubSlot(RwLock<Option<Arc<Hub>>>);

impl HubSlot {
    /// The current hub.
    pub fn current(&self) -> Result<Arc<Hub>> {
        let guard = self.0.read().unwrap_or_else(|poisoned| poisoned.into_inner());
        guard.clone().ok_or(RemoteError::NotReady)
    }

    /// Makes `hub` the current one.
    pub fn install(&self, hub: Arc<Hub>) {
        *self.0.write().unwrap_or_else(|poisoned| poisoned.into_inner()) = Some(hub);
    }
}

/// What the protocol can refuse; mapped to a gRPC status in one place (`service::status`).
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The actor's build differs from the learner's.
    #[error("actor build {actor} differs from the learner's {learner}")]
    Version {
        /// Actor's version.
        actor: String,
        /// Learner's version.
        learner: String,
    },
    /// A request field is unusable.
    #[error("request field `{field}`: {reason}")]
    InvalidRequest {
        /// The field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A rollout chunk is malformed; names the field.
    #[error("rollout chunk field `{field}`: {reason}")]
    InvalidChunk {
        /// The field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The session is unknown (expired, or the learner restarted): register again.
    #[error("unknown session {0}: register again")]
    UnknownSession(u64),
    /// The chunk was made with a policy version too old to use.
    #[error("stale chunk of policy version {chunk} (current {current})")]
    Stale {
        /// The chunk's version.
        chunk: u64,
        /// The learner's.
        current: u64,
    },
    /// A cap is reached (actors, envs, buffered bytes).
    #[error("learner full: {0}")]
    Full(String),
    /// No stage is training yet.
    #[error("the learner is not training a stage yet")]
    NotReady,
    /// Networking failed (bind, connect, an RPC).
    #[error("transport: {0}")]
    Transport(String),
}

/// Shorthand result type of the service crate.
pub type Result<T> = std::result::Result<T, RemoteError>;
