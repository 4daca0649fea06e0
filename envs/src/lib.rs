//! thermoloco-envs: a Unitree A1 on rapier with the paper's terrains, randomisation, observations,
//! rewards and motor thermal model, stepped in parallel with rayon.

pub mod checks;
pub mod config;
pub mod error;
pub mod layout;
pub mod robot;
pub mod sim;
pub mod terrain;
pub mod thermal;

pub use config::EnvConfig;
pub use error::{EnvError, Result};
pub use layout::{ObservationLayout, Stage};
pub use robot::RobotDescription;
pub mod env;
pub mod observations;
pub mod rewards;
pub mod vec_env;

pub use env::{EndReason, EpisodeReport};
pub use vec_env::{StepBuffers, StepObserver, VecEnv};
pub mod calibration;
pub mod gait;
