//! Everything an iteration reports, in one place, like rsl_rl's logger: the [`IterationLog`], its
//! line in `RUN_DIR/metrics.jsonl` (`jsonl`), the Prometheus gauges (`prometheus`), the
//! TensorBoard event file (`tensorboard`), the thermal figures (`thermal`) and the printed progress
//! line (`print`).
//!
//! [`MetricsRecorder::record`] sets the Prometheus gauges before it appends the metrics line, so
//! that whoever reads an iteration in the log finds the endpoint at that iteration or later.

pub mod jsonl;
pub mod print;
pub mod prometheus;
pub mod tensorboard;
pub mod terrain_kinds;
pub mod thermal;

use std::sync::Arc;

use serde::Serialize;
use thermoloco_core::GatherStats;
use thermoloco_service::Hub;

use crate::error::Result;
use crate::ppo::UpdateStats;
use jsonl::MetricsLog;
use tensorboard::EventWriter;
use thermal::ThermalStats;

/// What one iteration reports.
#[derive(Debug, Clone, Serialize)]
pub struct IterationLog {
    /// Iterations completed.
    pub iteration: usize,
    /// Samples so far.
    pub samples: u64,
    /// Wall time so far, s.
    pub wall_time_s: f64,
    /// Samples per second of this iteration.
    pub samples_per_s: f64,
    /// Seconds collecting.
    pub collect_s: f64,
    /// Seconds updating.
    pub learn_s: f64,
    /// Mean reward per step.
    pub mean_reward: f32,
    /// Episodes that ended.
    pub episodes: usize,
    /// Mean return of the ended episodes.
    pub mean_episode_return: Option<f32>,
    /// Mean episode length of the ended episodes, steps.
    pub mean_episode_length: Option<f32>,
    /// legged_gym's command-curriculum metric over the ended episodes.
    pub track_lin_frac: Option<f32>,
    /// Each reward term's episode sum over the episode's full length, s, mean over the ended
    /// episodes (legged_gym's `Episode/rew_*`); empty when none ended.
    pub reward_terms: std::collections::BTreeMap<String, f32>,
    /// Mean terrain level.
    pub mean_terrain_level: f32,
    /// Per tile kind, the whole episodes that ended: count, mean level, fall share, distance.
    pub terrain_kinds: std::collections::BTreeMap<String, terrain_kinds::KindStats>,
    /// vx command range.
    pub lin_vel_x: [f32; 2],
    /// Mean action std.
    pub action_std: f32,
    /// Losses.
    pub update: UpdateStats,
    /// How the rollouts were gathered from remote actors (zeros in process).
    pub gather: GatherStats,
    /// Temperatures and the residual's intervention (stages whose critic observes temperatures).
    pub thermal: Option<ThermalStats>,
}

/// Each of the envs' reward terms summed over an episode and divided by `episode_length_s` (the full
/// episode, as legged_gym divides), mean over `reports`.
pub fn episode_reward_terms(
    reports: &[thermoloco_envs::EpisodeReport],
    episode_length_s: f32,
) -> std::collections::BTreeMap<String, f32> {
    if reports.is_empty() {
        return Default::default();
    }
    let scale = 1.0 / (reports.len() as f32 * episode_length_s);
    thermoloco_envs::rewards::REWARD_TERMS
        .iter()
        .enumerate()
        .map(|(index, name)| {
            (name.to_string(), reports.iter().map(|report| report.reward_terms[index]).sum::<f32>() * scale)
        })
        .collect()
}

/// Where each iteration's figures go: the Prometheus gauges (a no-op without an installed
/// recorder), then the run's `metrics.jsonl`, then its TensorBoard event file.
pub struct MetricsRecorder {
    /// The run's `metrics.jsonl`.
    log: MetricsLog,
    /// This process's TensorBoard event file in the run folder.
    events: EventWriter,
    /// The hub whose counters are exported with each iteration (remote rollouts).
    hub: Option<Arc<Hub>>,
}

impl MetricsRecorder {
    /// Records into `log` and `events`, with `hub`'s counters when the rollouts come from remote actors.
    pub fn new(log: MetricsLog, events: EventWriter, hub: Option<Arc<Hub>>) -> Self {
        Self { log, events, hub }
    }

    /// Records one iteration of `stage`: gauges first, then the metrics line, then the events.
    pub fn record(&mut self, stage: &'static str, iteration: &IterationLog) -> Result<()> {
        prometheus::record_iteration(stage, iteration, self.hub.as_ref().map(|hub| &hub.metrics));
        self.log.append(iteration)?;
        self.events.record(stage, iteration)
    }
}
