//! Prometheus metrics of a training run (`--metrics-listen ADDR`): each iteration's figures as
//! gauges and the service's chunk counters, labelled by stage. The same figures go to the run's
//! `metrics.jsonl`; this is the live view for dashboards and alerts on a cluster.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;

use metrics::{counter, gauge};
use metrics_exporter_prometheus::PrometheusBuilder;

use crate::error::{LearnerError, Result};
use crate::metrics::IterationLog;
use thermoloco_service::HubMetrics;

/// Installs the process-wide Prometheus recorder and returns the future that serves its scrape
/// endpoint on `address` (any path answers); spawn it on a tokio runtime. Must be called from
/// inside that runtime.
pub fn serve(address: SocketAddr) -> Result<impl std::future::Future<Output = ()> + Send + 'static> {
    let (recorder, exporter) = PrometheusBuilder::new()
        .with_http_listener(address)
        .build()
        .map_err(|error| LearnerError::Metrics(format!("metrics endpoint on {address}: {error}")))?;
    metrics::set_global_recorder(recorder)
        .map_err(|error| LearnerError::Metrics(format!("metrics recorder: {error}")))?;
    describe();
    Ok(async move {
        if let Err(error) = exporter.await {
            tracing::warn!(?error, "the metrics endpoint stopped");
        }
    })
}

/// One-line help of every metric, as Prometheus shows it.
fn describe() {
    use metrics::{describe_counter, describe_gauge};
    describe_gauge!("thermoloco_iteration", "iterations completed");
    describe_counter!("thermoloco_samples_total", "env steps trained on");
    describe_gauge!("thermoloco_samples_per_second", "samples per second of the last iteration");
    describe_gauge!("thermoloco_collect_seconds", "seconds the last iteration spent collecting rollouts");
    describe_gauge!("thermoloco_learn_seconds", "seconds the last iteration spent in the PPO update");
    describe_gauge!("thermoloco_gather_wait_seconds", "seconds the learner waited for actors' rollouts");
    describe_gauge!("thermoloco_policy_lag_max", "largest policy lag among the rollouts used, versions");
    describe_gauge!("thermoloco_actors_used", "actors whose rollouts the last iteration used");
    describe_gauge!("thermoloco_track_lin_frac", "legged_gym's command-curriculum tracking metric");
    describe_gauge!("thermoloco_mean_terrain_level", "mean terrain level of the envs");
    describe_gauge!("thermoloco_command_vx_max", "upper end of the vx command range, m/s");
    describe_gauge!("thermoloco_learning_rate", "learning rate after the adaptive-KL schedule");
    describe_gauge!("thermoloco_action_std", "mean action standard deviation");
    describe_gauge!("thermoloco_kl", "mean KL of the update to the collecting policy");
    describe_gauge!("thermoloco_clip_fraction", "fraction of samples whose PPO ratio was clipped");
    describe_gauge!("thermoloco_explained_variance", "explained variance of the returns by the values");
    describe_gauge!("thermoloco_mean_reward", "mean reward per step");
    describe_counter!("thermoloco_chunks_accepted_total", "rollout chunks accepted");
    describe_counter!("thermoloco_chunks_stale_total", "rollout chunks rejected for an old policy version");
    describe_counter!("thermoloco_chunks_rejected_total", "rollout chunks refused as invalid");
    describe_counter!("thermoloco_bytes_accepted_total", "bytes of accepted rollout chunks");
    describe_counter!("thermoloco_sessions_dropped_total", "actor sessions dropped for missing heartbeats");
}

/// Records one iteration of `stage` (and the service's counters when rollouts come over gRPC).
/// Without an installed recorder this does nothing.
pub fn record_iteration(stage: &'static str, log: &IterationLog, hub: Option<&HubMetrics>) {
    let labels = [("stage", stage)];
    gauge!("thermoloco_iteration", &labels).set(log.iteration as f64);
    counter!("thermoloco_samples_total", &labels).absolute(log.samples);
    gauge!("thermoloco_samples_per_second", &labels).set(log.samples_per_s);
    gauge!("thermoloco_collect_seconds", &labels).set(log.collect_s);
    gauge!("thermoloco_learn_seconds", &labels).set(log.learn_s);
    gauge!("thermoloco_gather_wait_seconds", &labels).set(log.gather.wait_s);
    gauge!("thermoloco_policy_lag_max", &labels).set(log.gather.max_policy_lag as f64);
    gauge!("thermoloco_actors_used", &labels).set(log.gather.actors as f64);
    if let Some(frac) = log.track_lin_frac {
        gauge!("thermoloco_track_lin_frac", &labels).set(f64::from(frac));
    }
    gauge!("thermoloco_mean_terrain_level", &labels).set(f64::from(log.mean_terrain_level));
    gauge!("thermoloco_command_vx_max", &labels).set(f64::from(log.lin_vel_x[1]));
    gauge!("thermoloco_learning_rate", &labels).set(log.update.learning_rate);
    gauge!("thermoloco_action_std", &labels).set(f64::from(log.action_std));
    gauge!("thermoloco_kl", &labels).set(log.update.kl);
    gauge!("thermoloco_clip_fraction", &labels).set(log.update.clip_fraction);
    gauge!("thermoloco_explained_variance", &labels).set(log.update.explained_variance);
    gauge!("thermoloco_mean_reward", &labels).set(f64::from(log.mean_reward));
    if let Some(thermal) = &log.thermal {
        gauge!("thermoloco_mean_hottest_motor_c", &labels).set(f64::from(thermal.mean_hottest_c));
        gauge!("thermoloco_over_limit_fraction", &labels).set(f64::from(thermal.over_limit_fraction));
        for (bin, value) in ["below_50c", "50c_to_60c", "above_60c"].into_iter().zip(thermal.residual_rms_by_hottest) {
            if let Some(value) = value {
                gauge!("thermoloco_residual_rms", "stage" => stage, "hottest" => bin).set(f64::from(value));
            }
        }
    }
    let Some(hub) = hub else {
        return;
    };
    let load = |value: &std::sync::atomic::AtomicU64| value.load(Ordering::Relaxed);
    counter!("thermoloco_chunks_accepted_total", &labels).absolute(load(&hub.chunks_accepted));
    counter!("thermoloco_chunks_stale_total", &labels).absolute(load(&hub.chunks_stale));
    counter!("thermoloco_chunks_rejected_total", &labels).absolute(load(&hub.chunks_rejected));
    counter!("thermoloco_bytes_accepted_total", &labels).absolute(load(&hub.bytes_accepted));
    counter!("thermoloco_sessions_dropped_total", &labels).absolute(load(&hub.sessions_dropped));
}
