//! thermoloco-actor: rollout workers that step envs with a pure-Rust forward pass of the policy
//! (no libtorch), the same code a remote actor or a robot runs.

pub mod acting;
pub mod client;
pub mod error;
pub mod mlp;
pub mod policy;
pub mod rollout;
pub mod wire;

pub use acting::{Acted, ActingPolicy};
pub use error::{ActorError, Result};
pub use mlp::{Mlp, NamedTensors, Tensor};
pub use policy::{NominalPolicy, PolicyShape, ResidualOutput, ResidualPolicy};
pub use rollout::{Rollout, RolloutWorker};
