//! Per-iteration thermal figures of the stages whose critic observes the motor temperatures
//! (residual and MTP): how hot the robots ran and, in stage 2, how hard the residual intervened at
//! each temperature (the paper's Fig. 9: RMS of the residual actions by the hottest motor's
//! temperature). Read from the rollout's noise-free critic inputs, so remote rollouts give the same.

use serde::Serialize;
use thermoloco_actor::Rollout;
use thermoloco_envs::config::ObservationConfig;
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::{ObservationLayout, Stage};

/// Lower edges of the temperature bins of [`ThermalStats::residual_rms_by_hottest`], C below the
/// limit: below limit - 10, limit - 10 to the limit, above the limit.
const BIN_BELOW_LIMIT_C: f32 = 10.0;

/// Thermal figures of one rollout.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ThermalStats {
    /// Mean over samples of the hottest motor's temperature, C.
    pub mean_hottest_c: f32,
    /// Fraction of samples with a motor above the limit (60 C).
    pub over_limit_fraction: f32,
    /// Stage 2: RMS of the residual action means over the samples whose hottest motor is below
    /// 50 C, 50-60 C and above 60 C (`None` for an empty bin, and in other stages).
    pub residual_rms_by_hottest: [Option<f32>; 3],
}

/// The thermal figures of `rollout` (`None` when the stage's critic carries no temperatures).
/// `limit_c`: the overheat limit (`ThermalParams::max_temperature_c`).
pub fn thermal_stats(
    rollout: &Rollout,
    layout: &ObservationLayout,
    observations: &ObservationConfig,
    limit_c: f32,
) -> Option<ThermalStats> {
    let (offset, size) = layout.critic_block("motor_temperatures")?;
    let samples = rollout.steps * rollout.envs;
    if samples == 0 {
        return None;
    }
    debug_assert_eq!(rollout.critic.len(), samples * layout.critic_size);
    let residual = layout.stage == Stage::Residual;
    let (mut hottest_sum, mut over_limit) = (0.0f64, 0usize);
    let (mut squares, mut counts) = ([0.0f64; 3], [0usize; 3]);
    for (row, means) in rollout.critic.chunks_exact(layout.critic_size).zip(rollout.means.chunks_exact(NUM_JOINTS)) {
        let hottest = row[offset..offset + size]
            .iter()
            .map(|scaled| scaled * observations.temperature_scale + observations.temperature_offset)
            .fold(f32::NEG_INFINITY, f32::max);
        hottest_sum += f64::from(hottest);
        over_limit += usize::from(hottest > limit_c);
        if residual {
            let bin = if hottest > limit_c {
                2
            } else if hottest >= limit_c - BIN_BELOW_LIMIT_C {
                1
            } else {
                0
            };
            squares[bin] += means.iter().map(|value| f64::from(value * value)).sum::<f64>() / means.len() as f64;
            counts[bin] += 1;
        }
    }
    let rms = |bin: usize| (counts[bin] > 0).then(|| (squares[bin] / counts[bin] as f64).sqrt() as f32);
    Some(ThermalStats {
        mean_hottest_c: (hottest_sum / samples as f64) as f32,
        over_limit_fraction: over_limit as f32 / samples as f32,
        residual_rms_by_hottest: if residual { [rms(0), rms(1), rms(2)] } else { [None; 3] },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout_with(layout: &ObservationLayout, hottest: &[f32], residual_means: &[f32]) -> Rollout {
        let observations = ObservationConfig::default();
        let (offset, _) = layout.critic_block("motor_temperatures").unwrap();
        let mut critic = vec![0.0f32; hottest.len() * layout.critic_size];
        for (row, temperature) in critic.chunks_exact_mut(layout.critic_size).zip(hottest) {
            // Every motor at 30 C except the third, the hottest.
            for value in &mut row[offset..offset + NUM_JOINTS] {
                *value = (30.0 - observations.temperature_offset) / observations.temperature_scale;
            }
            row[offset + 2] = (temperature - observations.temperature_offset) / observations.temperature_scale;
        }
        let means = residual_means.iter().flat_map(|value| [*value; NUM_JOINTS]).collect();
        Rollout { steps: hottest.len(), envs: 1, critic, means, ..Rollout::default() }
    }

    #[test]
    fn residual_rms_is_binned_by_the_hottest_motor() {
        let layout = ObservationLayout::new(Stage::Residual);
        let rollout = rollout_with(&layout, &[40.0, 45.0, 55.0, 65.0], &[0.1, 0.3, 0.2, -0.5]);
        let stats = thermal_stats(&rollout, &layout, &ObservationConfig::default(), 60.0).unwrap();
        assert!((stats.mean_hottest_c - 51.25).abs() < 1e-4, "{stats:?}");
        assert_eq!(stats.over_limit_fraction, 0.25);
        let [cold, warm, hot] = stats.residual_rms_by_hottest;
        // Cold bin: RMS of 0.1 and 0.3 = sqrt(0.05).
        assert!((cold.unwrap() - 0.05f32.sqrt()).abs() < 1e-6);
        assert!((warm.unwrap() - 0.2).abs() < 1e-6 && (hot.unwrap() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn only_stages_that_observe_temperatures_report_them() {
        let nominal = ObservationLayout::new(Stage::Nominal);
        let rollout = Rollout { steps: 1, envs: 1, critic: vec![0.0; nominal.critic_size], ..Rollout::default() };
        assert_eq!(thermal_stats(&rollout, &nominal, &ObservationConfig::default(), 60.0), None);
        let mtp = ObservationLayout::new(Stage::Mtp);
        let stats = thermal_stats(&rollout_with(&mtp, &[62.0], &[0.4]), &mtp, &ObservationConfig::default(), 60.0);
        let stats = stats.unwrap();
        assert_eq!((stats.over_limit_fraction, stats.residual_rms_by_hottest), (1.0, [None; 3]));
    }
}
