//! PPO's losses and rules as rsl_rl v1 computes them (clipped surrogate, clipped value loss,
//! diagonal-Gaussian log-probability, entropy and KL, the adaptive learning rate), and the explained
//! variance of the returns, each with a hand-worked test.

use tch::{Kind, Tensor};

/// 1 - Var(returns - values) / Var(returns), as Stable-Baselines3 reports it (NaN when the
/// returns do not vary).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    debug_assert_eq!(values.len(), returns.len());
    let variance = |data: &mut dyn Iterator<Item = f64>| {
        let data: Vec<f64> = data.collect();
        let mean = data.iter().sum::<f64>() / data.len().max(1) as f64;
        data.iter().map(|value| (value - mean).powi(2)).sum::<f64>() / data.len().max(1) as f64
    };
    let of_returns = variance(&mut returns.iter().map(|value| f64::from(*value)));
    if of_returns == 0.0 {
        return f64::NAN;
    }
    let of_errors = variance(&mut returns.iter().zip(values).map(|(ret, value)| f64::from(ret - value)));
    1.0 - of_errors / of_returns
}

/// Log-density of `actions` under diagonal Gaussians, summed over dimensions; all [B, D] -> [B].
pub fn gaussian_log_prob(actions: &Tensor, means: &Tensor, std: &Tensor) -> Tensor {
    let variance = std.pow_tensor_scalar(2);
    let log_std = std.log();
    let per_dim =
        -(actions - means).pow_tensor_scalar(2) / (variance * 2.0) - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
    per_dim.sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

/// Entropy of a diagonal Gaussian per sample, summed over dimensions: sum(log std + 1/2 + ln(2 pi) / 2);
/// `std` [B, D] -> [B].
pub fn gaussian_entropy(std: &Tensor) -> Tensor {
    (std.log() + 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln()).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

/// rsl_rl's KL(old || new) of diagonal Gaussians, summed over dimensions and averaged over the batch:
/// mean(sum(log(std / old_std + 1e-5) + (old_std^2 + (old_mean - mean)^2) / (2 std^2) - 1/2)); all [B, D].
pub fn gaussian_kl(old_means: &Tensor, old_std: &Tensor, means: &Tensor, std: &Tensor) -> f64 {
    let term = (std / old_std + 1e-5).log()
        + (old_std.pow_tensor_scalar(2) + (old_means - means).pow_tensor_scalar(2)) / (std.pow_tensor_scalar(2) * 2.0)
        - 0.5;
    term.sum_dim_intlist([-1i64].as_slice(), false, Kind::Float).mean(Kind::Float).double_value(&[])
}

/// rsl_rl's adaptive learning rate from the mean KL of a minibatch, kept within `[floor, ceiling]`
/// (rsl_rl's: [1e-5, 1e-2]).
pub fn adapt_learning_rate(learning_rate: f64, kl: f64, desired_kl: f64, [floor, ceiling]: [f64; 2]) -> f64 {
    debug_assert!(floor <= ceiling, "learning-rate bounds out of order");
    let adapted = if kl > desired_kl * 2.0 {
        learning_rate / 1.5
    } else if kl < desired_kl / 2.0 && kl > 0.0 {
        learning_rate * 1.5
    } else {
        learning_rate
    };
    // Also brings a rate from outside the bounds (a run resumed under a lower ceiling) inside them.
    adapted.clamp(floor, ceiling)
}

/// rsl_rl's clipped surrogate: mean(max(-A r, -A clip(r, 1 - c, 1 + c))).
pub fn clipped_surrogate_loss(advantages: &Tensor, ratio: &Tensor, clip: f64) -> Tensor {
    let surrogate = -advantages * ratio;
    let surrogate_clipped = -advantages * ratio.clamp(1.0 - clip, 1.0 + clip);
    surrogate.max_other(&surrogate_clipped).mean(Kind::Float)
}

/// Value loss: mean(max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2)), or plain MSE without a clip.
pub fn value_loss(values: &Tensor, old_values: &Tensor, returns: &Tensor, clip: Option<f64>) -> Tensor {
    let plain = (values - returns).pow_tensor_scalar(2);
    match clip {
        Some(clip) => {
            let clipped = old_values + (values - old_values).clamp(-clip, clip);
            plain.max_other(&(clipped - returns).pow_tensor_scalar(2)).mean(Kind::Float)
        }
        None => plain.mean(Kind::Float),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(values: &[f32]) -> Tensor {
        Tensor::from_slice(values)
    }

    #[test]
    fn clipped_surrogate_by_hand() {
        // A = [1, -1, 2], r = [1.5, 0.5, 1.1], clip 0.2:
        // sample 1: max(-1.5, -1.2) = -1.2; sample 2: max(0.5, 0.8) = 0.8; sample 3: max(-2.2, -2.2) = -2.2
        let loss = clipped_surrogate_loss(&tensor(&[1.0, -1.0, 2.0]), &tensor(&[1.5, 0.5, 1.1]), 0.2).double_value(&[]);
        assert!((loss - (-1.2 + 0.8 - 2.2) / 3.0).abs() < 1e-6, "{loss}");
    }

    #[test]
    fn explained_variance_by_hand() {
        // Returns 1, 2, 3 (variance 2/3); values 1, 2, 2 leave errors 0, 0, 1 (variance 2/9): 1 - 1/3.
        let explained = explained_variance(&[1.0, 2.0, 2.0], &[1.0, 2.0, 3.0]);
        assert!((explained - 2.0 / 3.0).abs() < 1e-12, "{explained}");
        assert_eq!(explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        // A constant value explains nothing; constant returns have no variance to explain.
        assert!(explained_variance(&[2.0; 3], &[1.0, 2.0, 3.0]).abs() < 1e-12);
        assert!(explained_variance(&[0.0; 2], &[1.0, 1.0]).is_nan());
    }

    #[test]
    fn clipped_value_loss_by_hand() {
        // V = [1.0, 3.0], V_old = [0.5, 2.0], R = [2.0, 2.0], clip 0.2:
        // sample 1: (1 - 2)^2 = 1, clipped 0.7 -> (0.7 - 2)^2 = 1.69 -> 1.69
        // sample 2: (3 - 2)^2 = 1, clipped 2.2 -> 0.04 -> 1
        let (values, old, returns) = (tensor(&[1.0, 3.0]), tensor(&[0.5, 2.0]), tensor(&[2.0, 2.0]));
        let clipped = value_loss(&values, &old, &returns, Some(0.2)).double_value(&[]);
        assert!((clipped - (1.69 + 1.0) / 2.0).abs() < 1e-6, "{clipped}");
        let plain = value_loss(&values, &old, &returns, None).double_value(&[]);
        assert!((plain - 1.0).abs() < 1e-6);
    }

    const RSL_RL: [f64; 2] = [1e-5, 1e-2];

    #[test]
    fn adaptive_learning_rate_by_hand() {
        assert!((adapt_learning_rate(1e-3, 0.05, 0.01, RSL_RL) - 1e-3 / 1.5).abs() < 1e-12);
        assert!((adapt_learning_rate(1e-3, 0.001, 0.01, RSL_RL) - 1.5e-3).abs() < 1e-12);
        assert_eq!(adapt_learning_rate(1e-3, 0.01, 0.01, RSL_RL), 1e-3);
        assert_eq!(adapt_learning_rate(1e-3, 0.0, 0.01, RSL_RL), 1e-3);
        assert_eq!(adapt_learning_rate(1.2e-5, 1.0, 0.01, RSL_RL), 1e-5);
        assert_eq!(adapt_learning_rate(9e-3, 0.0001, 0.01, RSL_RL), 1e-2);
        // A lower ceiling caps the growth, a higher floor the decay.
        assert_eq!(adapt_learning_rate(9e-4, 0.0001, 0.01, [1e-5, 1e-3]), 1e-3);
        assert_eq!(adapt_learning_rate(1.2e-4, 1.0, 0.01, [1e-4, 1e-3]), 1e-4);
        // A run resumed under a lower ceiling comes down to it even with the KL on target.
        assert_eq!(adapt_learning_rate(1e-2, 0.01, 0.01, [1e-5, 1e-3]), 1e-3);
    }

    #[test]
    fn gaussian_entropy_by_hand() {
        // std 1 and 2 in two dimensions: (0 + ln 2) + 2 * (1/2 + ln(2 pi) / 2) = 0.693147 + 2.837877.
        let entropy = gaussian_entropy(&tensor(&[1.0, 2.0]).view([1, 2])).double_value(&[0]);
        assert!((entropy - 3.531024).abs() < 1e-5, "{entropy}");
    }

    #[test]
    fn gaussian_kl_by_hand() {
        // Dimension 1: same mean, std 1 -> 2: ln(2 + 1e-5) + 1 / 8 - 1/2 = 0.318152.
        // Dimension 2: mean 0 -> 1, std 1 -> 1: ln(1 + 1e-5) + (1 + 1) / 2 - 1/2 = 0.500010.
        let old_means = tensor(&[0.0, 0.0]).view([1, 2]);
        let old_std = tensor(&[1.0, 1.0]).view([1, 2]);
        let means = tensor(&[0.0, 1.0]).view([1, 2]);
        let std = tensor(&[2.0, 1.0]).view([1, 2]);
        let kl = gaussian_kl(&old_means, &old_std, &means, &std);
        assert!((kl - (0.318152 + 0.500010)).abs() < 1e-5, "{kl}");
        // Identical policies: only the 1e-5 guard, 2 x ln(1 + 1e-5).
        let same = gaussian_kl(&old_means, &old_std, &old_means, &old_std);
        assert!((same - 2.0 * 1e-5).abs() < 1e-7, "{same}");
    }
}
