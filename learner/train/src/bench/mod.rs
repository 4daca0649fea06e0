//! `thermoloco bench ppo`: samples/s of one full PPO update (epochs x minibatches) on synthetic data
//! of the nominal layout, without and with the HIM estimator, and the fraction of this machine's
//! measured sgemm peak the update reaches; `rsl_rl` times rsl_rl's update on the same networks and
//! batch as the reference.

pub mod rsl_rl;

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Device, Kind, Tensor};
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::{ObservationLayout, Stage};

use crate::networks::{NetworkSizes, NominalNetworks};
use crate::ppo::{Batch, EstimatorColumns, Ppo};
use thermoloco_core::TrainConfig;

/// One measured batch size.
#[derive(Debug, Clone, Serialize)]
pub struct PpoBenchRow {
    /// Envs x steps per env.
    pub batch: usize,
    /// Samples/s of the PPO update without the estimator.
    pub samples_per_s: f64,
    /// Seconds of the estimator's own steps in one update.
    pub estimator_seconds: f64,
    /// Seconds of the PPO update without the estimator.
    pub update_seconds: f64,
    /// Achieved GFLOP/s of the update (forward + backward of actor and critic) over the sgemm peak.
    pub fraction_of_sgemm_peak: f64,
}

/// The nominal networks' sizes under `config`.
pub(crate) fn sizes(config: &TrainConfig) -> NetworkSizes {
    crate::runner::network_sizes(config, &ObservationLayout::new(Stage::Nominal))
}

/// A random batch of `size` samples in the nominal layout.
pub(crate) fn synthetic_batch(size: i64, sizes: &NetworkSizes) -> Batch {
    let options = (Kind::Float, Device::Cpu);
    let history = sizes.policy.history_size as i64;
    let critic = sizes.critic_input as i64;
    Batch {
        histories: Tensor::randn([size, history], options),
        critic: Tensor::randn([size, critic], options),
        next_critic: Tensor::randn([size, critic], options),
        actions: Tensor::randn([size, NUM_JOINTS as i64], options),
        old_log_probs: Tensor::randn([size], options) - 15.0,
        old_means: Tensor::randn([size, NUM_JOINTS as i64], options) * 0.1,
        old_std: Tensor::ones([NUM_JOINTS as i64], options),
        advantages: Tensor::randn([size], options),
        returns: Tensor::randn([size], options),
        values: Tensor::randn([size], options),
        explained_variance: 0.0,
    }
}

/// Multiply-accumulates of one forward pass of an MLP with these layer sizes.
fn macs(sizes: &[usize]) -> f64 {
    sizes.windows(2).map(|pair| (pair[0] * pair[1]) as f64).sum()
}

/// GFLOP/s of a 1024^3 float matmul with libtorch (this machine's sgemm peak, measured).
pub fn sgemm_peak_gflops() -> f64 {
    let options = (Kind::Float, Device::Cpu);
    let (a, b) = (Tensor::randn([1024, 1024], options), Tensor::randn([1024, 1024], options));
    let _ = a.matmul(&b);
    let repeats = 10;
    let started = Instant::now();
    for _ in 0..repeats {
        let _ = a.matmul(&b).sum(Kind::Float).double_value(&[]);
    }
    2.0 * 1024f64.powi(3) * repeats as f64 / started.elapsed().as_secs_f64() / 1e9
}

fn time_update(config: &TrainConfig, batch: &Batch, sizes: &NetworkSizes, estimator: bool) -> f64 {
    let networks = NominalNetworks::new(sizes.clone(), 1.0, Device::Cpu);
    let mut him = config.him.clone();
    him.enabled = estimator;
    let mut ppo_config = config.ppo.clone();
    ppo_config.adaptive_learning_rate = false;
    let mut ppo = Ppo::new(ppo_config, him, &networks, false);
    let columns = EstimatorColumns { privileged_frame: (3, sizes.policy.frame_size as i64), velocity: 45 };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let started = Instant::now();
    let _ = ppo.update(&networks, batch, columns, &mut rng);
    started.elapsed().as_secs_f64()
}

/// Measures each batch size (envs x steps per env) with the config's networks and PPO settings.
pub fn run(config: &TrainConfig, env_counts: &[usize]) -> (Vec<PpoBenchRow>, f64) {
    let sizes = sizes(config);
    let peak = sgemm_peak_gflops();
    let mut critic_sizes = vec![sizes.critic_input];
    critic_sizes.extend(&sizes.critic_hidden);
    critic_sizes.push(1);
    let per_sample_flops = 6.0 * (macs(&sizes.policy.actor_sizes()) + macs(&critic_sizes)) * config.ppo.epochs as f64;
    let rows = env_counts
        .iter()
        .map(|envs| {
            let size = envs * config.ppo.steps_per_env;
            let batch = synthetic_batch(size as i64, &sizes);
            let _warm = time_update(config, &batch, &sizes, false);
            let plain = time_update(config, &batch, &sizes, false);
            let with_estimator = time_update(config, &batch, &sizes, true);
            PpoBenchRow {
                batch: size,
                samples_per_s: size as f64 / plain,
                estimator_seconds: (with_estimator - plain).max(0.0),
                update_seconds: plain,
                fraction_of_sgemm_peak: per_sample_flops * size as f64 / plain / 1e9 / peak,
            }
        })
        .collect();
    (rows, peak)
}
