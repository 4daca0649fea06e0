//! thermoloco-learner: PPO on tch with the asymmetric actor-critic and the HIM estimator, the stage
//! orchestration, curricula and checkpoints. Algorithms here know nothing of transport: rollouts come
//! from a `thermoloco_actor::RolloutWorker` in process or from actors over gRPC (`remote`, a thin
//! shell around the same loop).

pub mod adam;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod curriculum;
pub mod error;
pub mod eval;
pub mod him;
pub mod long_horizon;
pub mod metrics_log;
pub mod networks;
pub mod pipeline;
pub mod policies;
pub mod ppo;
pub mod remote;
pub mod returns;
pub mod runner;
pub mod source;
pub mod telemetry;
pub mod thermal_stats;
pub mod weights;

pub use config::TrainConfig;
pub use error::{LearnerError, Result};
pub use runner::{IterationLog, Runner};
