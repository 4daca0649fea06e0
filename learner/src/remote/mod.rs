//! Training with remote actors: the learner publishes each policy version and gathers the actors'
//! rollouts over gRPC (`service`), checking every chunk (`chunk`) before it is kept (`hub`) and
//! merged into one rollout (`assemble`) that the PPO update takes exactly as an in-process one.

pub mod assemble;
pub mod bench;
pub mod chunk;
pub mod hub;
pub mod service;

use serde::{Deserialize, Serialize};

pub use hub::{Hub, HubMetrics, Published};

use std::sync::{Arc, RwLock};

/// The hub of the stage being trained; the service answers from whichever is installed (actors of
/// a finished stage find their sessions gone and register with the next).
#[derive(Default)]
pub struct HubSlot(RwLock<Option<Arc<Hub>>>);

impl HubSlot {
    /// The current hub.
    pub fn current(&self) -> Result<Arc<Hub>, RemoteError> {
        let guard = self.0.read().unwrap_or_else(|poisoned| poisoned.into_inner());
        guard.clone().ok_or(RemoteError::NotReady)
    }

    /// Makes `hub` the current one.
    pub fn install(&self, hub: Arc<Hub>) {
        *self.0.write().unwrap_or_else(|poisoned| poisoned.into_inner()) = Some(hub);
    }
}

/// Settings of the actor protocol on the learner's side.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RemoteConfig {
    /// Fraction of the live actors' envs whose rollouts end the wait (1.0: every live actor).
    pub min_fraction: f64,
    /// Seconds after which the learner goes on with the rollouts that are complete (30).
    pub deadline_s: f64,
    /// Heartbeat interval actors are asked to keep, ms (500).
    pub heartbeat_interval_ms: u32,
    /// An actor silent this long is dropped and its envs freed, s (3).
    pub heartbeat_timeout_s: f64,
    /// Most actors registered at once (64).
    pub max_actors: usize,
    /// Largest gRPC message either side accepts, bytes (4 MiB); chunks stay below it.
    pub max_message_bytes: usize,
    /// Most policy versions a rollout may lag and still be used (0: synchronous PPO).
    pub max_policy_lag: u64,
    /// Most bytes of one actor's chunks held before its rollout completes (256 MiB).
    pub max_buffered_bytes: usize,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self {
            min_fraction: 1.0,
            deadline_s: 30.0,
            heartbeat_interval_ms: 500,
            heartbeat_timeout_s: 3.0,
            max_actors: 64,
            max_message_bytes: 4 * 1024 * 1024,
            max_policy_lag: 0,
            max_buffered_bytes: 256 * 1024 * 1024,
        }
    }
}

impl RemoteConfig {
    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::error::invalid;
        if !(self.min_fraction > 0.0 && self.min_fraction <= 1.0) {
            return Err(invalid("remote.min_fraction", "must be in (0, 1]"));
        }
        for (field, value) in
            [("remote.deadline_s", self.deadline_s), ("remote.heartbeat_timeout_s", self.heartbeat_timeout_s)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(field, format!("must be positive, got {value}")));
            }
        }
        if self.heartbeat_interval_ms == 0 || f64::from(self.heartbeat_interval_ms) / 1000.0 >= self.heartbeat_timeout_s
        {
            return Err(invalid(
                "remote.heartbeat_interval_ms",
                "must be positive and shorter than the heartbeat timeout",
            ));
        }
        if self.max_actors == 0
            || self.max_message_bytes < 64 * 1024
            || self.max_buffered_bytes < self.max_message_bytes
        {
            return Err(invalid(
                "remote.max_message_bytes",
                "needs max_actors >= 1, max_message_bytes >= 64 KiB <= max_buffered_bytes",
            ));
        }
        Ok(())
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
}
