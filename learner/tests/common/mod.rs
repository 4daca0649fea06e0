//! Helpers shared by the learner's integration tests.

use thermoloco_train::TrainConfig;

/// The smoke preset on one thread, in a fresh scratch run folder named after `name`.
pub fn smoke(name: &str) -> TrainConfig {
    let mut config = TrainConfig::smoke();
    config.run_dir = std::env::temp_dir().join(format!("thermoloco-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&config.run_dir);
    config.threads = 1;
    config
}
