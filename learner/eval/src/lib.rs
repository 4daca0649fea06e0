//! thermoloco-eval: evaluations of a trained policy of any stage (a nominal or MTP policy, or a
//! residual on its frozen nominal, acting with their means), on the actor crate's pure-Rust forward
//! pass; no libtorch in its dependency tree, so an evaluator builds and runs without it. `walk`
//! holds the walking check, its sweep over a run's checkpoints and the policy-driven thermal
//! calibration; `long_horizon` the paper's 800 s walk.

pub mod error;
pub mod long_horizon;
pub mod walk;

pub use error::{EvalError, Result};
pub use thermoloco_core::{load_trained, trained_of};
pub use walk::{act, calibrate, standing_spawn_height, sweep, walk, PolicyDriver, SweepRow, WalkCheck, WalkReport};
