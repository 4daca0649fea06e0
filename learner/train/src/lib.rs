//! thermoloco-train: PPO on tch with the asymmetric actor-critic and the HIM estimator, the
//! training loop and the stage orchestration. The algorithm knows nothing of transport: rollouts
//! come through a `thermoloco_core::RolloutSource`, a local worker in process or the actor service's
//! remote source (`thermoloco_service::RemoteSource`), chosen by the pipeline.

pub mod adam;
pub mod bench;
pub mod error;
pub mod him;
pub mod losses;
pub mod metrics;
pub mod networks;
pub mod pipeline;
pub mod ppo;
pub mod returns;
pub mod runner;
pub mod weights;
pub mod widen;

pub use error::{LearnerError, Result};
pub use metrics::IterationLog;
pub use runner::Runner;
pub use thermoloco_core::TrainConfig;
