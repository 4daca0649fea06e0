//! Running statistics of the value targets, for critics that learn normalised returns.
//!
//! The critic of a thermal stage has to fit returns in the hundreds (R_th is -1000 dt per degree
//! over the limit), while Adam moves each weight by about the learning rate per step, whatever the
//! loss's scale. Normalising the value targets by a running mean and variance (rl_games'
//! `normalize_value`, Sample Factory's `normalize_returns`) gives the critic targets of unit scale:
//! it then predicts normalised values, which are de-normalised for GAE and bootstrapping. The
//! statistics follow OpenAI baselines' `RunningMeanStd` (Chan et al.'s parallel update, a count
//! that starts at 1e-4), in f64, and travel in the checkpoint so a resumed run matches bit for bit.

use serde::{Deserialize, Serialize};

/// The count a fresh normaliser starts from (baselines' epsilon: the first batch sets the moments).
const INITIAL_COUNT: f64 = 1e-4;

/// Added to the variance before its square root (baselines' `VecNormalize` epsilon).
const VARIANCE_EPSILON: f64 = 1e-8;

/// Running mean and variance of every value target seen so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValueTargetStatistics {
    /// Mean of the returns, reward units.
    pub mean: f64,
    /// Variance of the returns, reward units squared.
    pub variance: f64,
    /// Returns seen (plus the starting 1e-4).
    pub count: f64,
}

impl Default for ValueTargetStatistics {
    fn default() -> Self {
        Self { mean: 0.0, variance: 1.0, count: INITIAL_COUNT }
    }
}

impl ValueTargetStatistics {
    /// Merges a batch of returns into the running moments (no-op for an empty batch).
    pub fn update(&mut self, returns: &[f32]) {
        if returns.is_empty() {
            return;
        }
        let batch_count = returns.len() as f64;
        let batch_mean = returns.iter().map(|value| *value as f64).sum::<f64>() / batch_count;
        let batch_variance =
            returns.iter().map(|value| (*value as f64 - batch_mean).powi(2)).sum::<f64>() / batch_count;
        let total = self.count + batch_count;
        let delta = batch_mean - self.mean;
        let second_moment = self.variance * self.count
            + batch_variance * batch_count
            + delta * delta * self.count * batch_count / total;
        self.mean += delta * batch_count / total;
        self.variance = second_moment / total;
        self.count = total;
        debug_assert!(self.variance >= 0.0, "variance {} below zero", self.variance);
    }

    /// Standard deviation used to scale, reward units.
    pub fn scale(&self) -> f64 {
        (self.variance + VARIANCE_EPSILON).sqrt()
    }

    /// Returns in reward units to normalised targets, in place.
    pub fn normalise(&self, values: &mut [f32]) {
        let (mean, scale) = (self.mean, self.scale());
        for value in values {
            *value = ((*value as f64 - mean) / scale) as f32;
        }
    }

    /// Normalised critic outputs to reward units, in place.
    pub fn denormalise(&self, values: &mut [f32]) {
        let (mean, scale) = (self.mean, self.scale());
        for value in values {
            *value = (*value as f64 * scale + mean) as f32;
        }
    }

    /// Checks a loaded state: finite moments, a non-negative variance, a positive count.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.mean.is_finite() && self.variance.is_finite() && self.count.is_finite()) {
            return Err(format!("value target statistics must be finite, got {self:?}"));
        }
        if self.variance < 0.0 || self.count <= 0.0 {
            return Err(format!("value target statistics need variance >= 0 and count > 0, got {self:?}"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_batch_sets_the_moments_to_its_own() {
        let mut statistics = ValueTargetStatistics::default();
        statistics.update(&[100.0, 300.0]);
        // The batch: mean 200, population variance 10,000, count 2. Merged with the prior (mean 0,
        // variance 1, count 1e-4): mean 200 x 2 / 2.0001; second moment 1e-4 x 1 + 2 x 10,000 +
        // 200^2 x 1e-4 x 2 / 2.0001, over 2.0001. Both within 2e-4 of the batch's own.
        let total = 2.0001;
        let expected_variance = (1e-4 + 20_000.0 + 40_000.0 * 1e-4 * 2.0 / total) / total;
        assert!((statistics.mean - 400.0 / total).abs() < 1e-9, "{statistics:?}");
        assert!((statistics.variance - expected_variance).abs() < 1e-9, "{statistics:?}");
        assert!((statistics.variance / 10_000.0 - 1.0).abs() < 2e-4, "{statistics:?}");
        assert_eq!(statistics.count, total);
    }

    #[test]
    fn two_batches_merge_to_the_moments_of_their_union() {
        let mut statistics = ValueTargetStatistics { mean: 0.0, variance: 1.0, count: 0.0 };
        statistics.update(&[1.0, 2.0, 3.0]);
        statistics.update(&[10.0]);
        // union {1, 2, 3, 10}: mean 4, variance (9 + 4 + 1 + 36) / 4 = 12.5.
        assert!((statistics.mean - 4.0).abs() < 1e-12, "{statistics:?}");
        assert!((statistics.variance - 12.5).abs() < 1e-12, "{statistics:?}");
        assert_eq!(statistics.count, 4.0);
    }

    #[test]
    fn normalising_then_denormalising_gives_the_returns_back() {
        let statistics = ValueTargetStatistics { mean: -250.0, variance: 400.0, count: 10.0 };
        let mut values = vec![-290.0, -250.0, -230.0];
        statistics.normalise(&mut values);
        // (x + 250) / 20: -2, 0, 1.
        for (value, expected) in values.iter().zip([-2.0, 0.0, 1.0]) {
            assert!((value - expected).abs() < 1e-6, "{values:?}");
        }
        statistics.denormalise(&mut values);
        for (value, expected) in values.iter().zip([-290.0, -250.0, -230.0]) {
            assert!((value - expected).abs() < 1e-3, "{values:?}");
        }
    }

    #[test]
    fn an_empty_batch_changes_nothing_and_bad_states_are_refused() {
        let mut statistics = ValueTargetStatistics::default();
        statistics.update(&[]);
        assert_eq!(statistics, ValueTargetStatistics::default());
        assert!(ValueTargetStatistics { mean: f64::NAN, ..statistics }.validate().is_err());
        assert!(ValueTargetStatistics { variance: -1.0, ..statistics }.validate().is_err());
        assert!(ValueTargetStatistics { count: 0.0, ..statistics }.validate().is_err());
        assert!(statistics.validate().is_ok());
    }
}
