//! The reference of `thermoloco bench ppo --compare-rsl-rl`: rsl_rl's PPO update (PyPI
//! `rsl-rl-lib`, CPU torch) on the same networks and batch sizes, timed by a Python script shipped
//! in the binary and run with the torch wheel `make setup` installed.

use std::path::PathBuf;

use crate::error::{io_error, LearnerError, Result};

/// The Python side: builds rsl_rl's actor-critic of the same sizes and times its update.
const SCRIPT: &str = include_str!("../../bench/rsl_rl_ppo.py");

fn failed(reason: impl Into<String>) -> LearnerError {
    LearnerError::Reference(reason.into())
}

/// The torch wheel's site folder: `THERMOLOCO_TORCH_SITE`, or the folder above `.libtorch` found
/// from the working directory upwards.
fn torch_site() -> Option<PathBuf> {
    std::env::var_os("THERMOLOCO_TORCH_SITE").map(PathBuf::from).or_else(|| {
        let start = std::env::current_dir().ok()?;
        start
            .ancestors()
            .map(|dir| dir.join(".libtorch"))
            .find(|link| link.exists())
            .and_then(|link| link.canonicalize().ok())
            .map(|torch| torch.join(".."))
    })
}

/// Times rsl_rl's update for `envs` envs x `steps_per_env` steps on `threads` threads with
/// `python`; returns its samples/s.
pub fn samples_per_s(python: &str, envs: usize, steps_per_env: usize, threads: i32) -> Result<f64> {
    let script = std::env::temp_dir().join(format!("thermoloco-rsl-rl-{}.py", std::process::id()));
    std::fs::write(&script, SCRIPT).map_err(io_error(&script))?;
    let site = torch_site()
        .ok_or_else(|| failed("cannot find the torch wheel: run `make setup` or set THERMOLOCO_TORCH_SITE"))?;
    let output = std::process::Command::new(python)
        .arg(&script)
        .args(["--envs", &envs.to_string(), "--steps", &steps_per_env.to_string(), "--threads", &threads.to_string()])
        .env("PYTHONPATH", site)
        .output()
        .map_err(|error| failed(format!("cannot start `{python}` for the rsl_rl side: {error}")))?;
    if !output.status.success() {
        return Err(failed(format!("rsl_rl benchmark failed: {}", String::from_utf8_lossy(&output.stderr))));
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let line = text.lines().last().unwrap_or_default();
    let value: serde_json::Value =
        serde_json::from_str(line).map_err(|_| failed("rsl_rl benchmark printed no JSON"))?;
    value["samples_per_s"].as_f64().ok_or_else(|| failed("no samples_per_s from rsl_rl"))
}
