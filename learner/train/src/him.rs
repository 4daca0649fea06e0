//! The HIM estimator's contrastive part (HIMLoco `him_estimator.py`): Sinkhorn-Knopp assignments and
//! the swapped-prediction loss.

use tch::{Kind, Tensor};

/// Sinkhorn-Knopp on scores [B, K] (eps, iterations); returns assignments [B, K] whose rows sum to 1.
// `q = q / total` keeps the out-of-place division of the reference implementation.
#[allow(clippy::assign_op_pattern)]
pub fn sinkhorn(scores: &Tensor, epsilon: f64, iterations: usize) -> Tensor {
    tch::no_grad(|| {
        let mut q = (scores / epsilon).exp().transpose(0, 1);
        let total = q.sum(Kind::Float);
        q = q / total;
        let (prototypes, batch) = (q.size()[0] as f64, q.size()[1] as f64);
        for _ in 0..iterations {
            let rows = q.sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
            q = q / rows / prototypes;
            let columns = q.sum_dim_intlist([0i64].as_slice(), true, Kind::Float);
            q = q / columns / batch;
        }
        (q * batch).transpose(0, 1)
    })
}

/// Swapped-prediction loss -0.5 mean(q_s log p_t + q_t log p_s) of source and target latents [B, 16]
/// against prototypes [K, 16] (all L2-normalised), softmax temperature `temperature`.
pub fn swap_loss(
    source: &Tensor,
    target: &Tensor,
    prototypes: &Tensor,
    temperature: f64,
    epsilon: f64,
    iterations: usize,
) -> Tensor {
    let scores_source = source.matmul(&prototypes.transpose(0, 1));
    let scores_target = target.matmul(&prototypes.transpose(0, 1));
    let q_source = sinkhorn(&scores_source, epsilon, iterations);
    let q_target = sinkhorn(&scores_target, epsilon, iterations);
    let log_p_source = (scores_source / temperature).log_softmax(1, Kind::Float);
    let log_p_target = (scores_target / temperature).log_softmax(1, Kind::Float);
    let per_sample =
        (q_source * log_p_target + q_target * log_p_source).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
    per_sample.mean(Kind::Float) * -0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_sample_assignment_sums_exactly_to_one() {
        tch::manual_seed(0);
        let scores = Tensor::randn([64, 32], (Kind::Float, tch::Device::Cpu));
        let q = sinkhorn(&scores, 0.05, 3);
        let rows = Vec::<f32>::try_from(q.sum_dim_intlist([1i64].as_slice(), false, Kind::Float)).unwrap();
        for row in rows {
            assert!((row - 1.0).abs() < 1e-5, "row sum {row}");
        }
    }

    #[test]
    fn prototype_marginals_approach_uniform_with_more_iterations() {
        tch::manual_seed(1);
        let scores = Tensor::randn([256, 32], (Kind::Float, tch::Device::Cpu)) * 0.2;
        let spread = |iterations: usize| {
            let q = sinkhorn(&scores, 0.05, iterations);
            let marginal = q.mean_dim([0i64].as_slice(), false, Kind::Float);
            let deviation = (marginal - 1.0 / 32.0).abs().max();
            deviation.double_value(&[])
        };
        let (one, three, twenty) = (spread(1), spread(3), spread(20));
        assert!(three < one && twenty < three, "{one} {three} {twenty}");
        assert!(twenty < 1e-3, "{twenty}");
    }

    #[test]
    fn swap_loss_decreases_on_a_toy_batch() {
        tch::manual_seed(2);
        let options = (Kind::Float, tch::Device::Cpu);
        let source = Tensor::randn([32, 16], options).set_requires_grad(true);
        let target = crate::networks::normalise(&Tensor::randn([32, 16], options));
        let prototypes = crate::networks::normalise(&Tensor::randn([8, 16], options));
        let loss_of =
            |source: &Tensor| swap_loss(&crate::networks::normalise(source), &target, &prototypes, 3.0, 0.05, 3);
        let first = loss_of(&source).double_value(&[]);
        let mut current = source;
        for _ in 0..100 {
            let loss = loss_of(&current);
            let grad = Tensor::run_backward(&[loss], &[&current], false, false).remove(0);
            current = (current.detach() - grad * 20.0).set_requires_grad(true);
        }
        let last = loss_of(&current).double_value(&[]);
        assert!(last < first - 0.01, "swap loss {first} -> {last}");
    }
}
