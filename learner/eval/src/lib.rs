//! thermoloco-eval: evaluations of a trained policy of any stage (a nominal or MTP policy, or a
//! residual on its frozen nominal, acting with their means), on the actor crate's pure-Rust forward
//! pass; no libtorch in its dependency tree, so an evaluator builds and runs without it.
//!
//! The scenarios (`scenario`): the walking check (`walk`, with its sweep over a run's checkpoints
//! and the policy-driven thermal calibration), the paper's long-horizon walk (`long_horizon`), step
//! commands (`step_commands`), terrain trials (`terrain_trials`, judged by `outcome`) and the long
//! course (`long_course`); their tables and CSVs (`tables`, `course_output`) and PNG plots
//! (`plots`, with a bundled font). The Evaluator gRPC service over them (`service`, policies from
//! `catalog`) and its client (`client`); the binary `thermoloco-evaluator` serves it.

pub mod catalog;
pub mod client;
pub mod course_output;
pub mod error;
pub mod long_course;
pub mod long_horizon;
pub mod outcome;
pub mod plots;
#[cfg(feature = "replay")]
pub mod replay;
pub mod scenario;
pub mod service;
pub mod step_commands;
pub mod tables;
pub mod terrain_trials;
pub mod walk;

pub use error::{EvalError, Result};
pub use thermoloco_core::{load_trained, trained_of};
pub use walk::{
    act, calibrate, calibrate_with_progress, standing_spawn_height, sweep, walk, PolicyDriver, SweepRow, WalkCheck,
    WalkReport,
};
