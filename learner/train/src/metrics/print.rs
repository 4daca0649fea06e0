//! The progress line printed after each iteration (the runner has already recorded it in
//! `RUN_DIR/metrics.jsonl` and the Prometheus gauges).

use super::IterationLog;

/// Prints one iteration's line of `stage`, and its thermal figures where the stage has them.
pub fn print_progress(stage: &str, log: &IterationLog) {
    let frac = log.track_lin_frac.map_or("-".to_string(), |value| format!("{value:.3}"));
    println!(
        "{} it {:>6} | {:>9} samples | {:>7.0} s | {:>6.0} samples/s (collect {:.1} s, learn {:.1} s) | reward {:+.4} | episodes {:>4} | track_lin_frac {} | terrain {:.2} | vx {:?} | std {:.2} | lr {:.2e} | kl {:.4} | clip {:.3} | explained var {:.3}",
        stage, log.iteration, log.samples, log.wall_time_s, log.samples_per_s, log.collect_s, log.learn_s,
        log.mean_reward, log.episodes, frac, log.mean_terrain_level, log.lin_vel_x, log.action_std, log.update.learning_rate,
        log.update.kl, log.update.clip_fraction, log.update.explained_variance
    );
    if let Some(thermal) = &log.thermal {
        let rms = |value: Option<f32>| value.map_or("-".to_string(), |value| format!("{value:.3}"));
        let [cold, warm, hot] = thermal.residual_rms_by_hottest;
        println!(
            "    hottest motor {:.1} C mean | over 60 C {:.1} % of samples | residual rms <50 C {} | 50-60 C {} | >60 C {}",
            thermal.mean_hottest_c,
            100.0 * thermal.over_limit_fraction,
            rms(cold),
            rms(warm),
            rms(hot)
        );
    }
}
