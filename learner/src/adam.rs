//! Adam with global grad-norm clipping, written on tch tensors so that its state (moments and step
//! count) can be checkpointed and resumed exactly (tch does not expose its optimisers' state).
//! Same update as torch.optim.Adam (betas 0.9, 0.999, eps 1e-8, no weight decay).

use tch::Tensor;

/// One Adam optimiser over named parameters.
pub struct Adam {
    /// Parameter names, in the order of `parameters`.
    pub names: Vec<String>,
    parameters: Vec<Tensor>,
    /// First moments.
    pub first: Vec<Tensor>,
    /// Second moments.
    pub second: Vec<Tensor>,
    /// Steps taken.
    pub steps: i64,
}

impl Adam {
    /// An optimiser over `(name, tensor)` pairs (sorted by name for a stable order).
    pub fn new(mut parameters: Vec<(String, Tensor)>) -> Self {
        parameters.sort_by(|left, right| left.0.cmp(&right.0));
        let first = parameters.iter().map(|(_, tensor)| tensor.zeros_like()).collect();
        let second = parameters.iter().map(|(_, tensor)| tensor.zeros_like()).collect();
        let (names, parameters) = parameters.into_iter().unzip();
        Self { names, parameters, first, second, steps: 0 }
    }

    /// Zeroes every gradient.
    pub fn zero_grad(&mut self) {
        for parameter in &mut self.parameters {
            let mut grad = parameter.grad();
            if grad.defined() {
                let _ = grad.zero_();
            }
        }
    }

    /// Clips the global gradient norm to `max_norm`; returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let total: f64 = self
            .parameters
            .iter()
            .map(|parameter| parameter.grad())
            .filter(Tensor::defined)
            .map(|grad| grad.pow_tensor_scalar(2).sum(tch::Kind::Double).double_value(&[]))
            .sum::<f64>()
            .sqrt();
        let scale = max_norm / (total + 1e-6);
        if scale < 1.0 {
            for parameter in &self.parameters {
                let mut grad = parameter.grad();
                if grad.defined() {
                    let _ = grad.g_mul_scalar_(scale);
                }
            }
        }
        total
    }

    /// One Adam step with learning rate `learning_rate`.
    pub fn step(&mut self, learning_rate: f64) {
        let (beta1, beta2, epsilon) = (0.9f64, 0.999f64, 1e-8f64);
        self.steps += 1;
        let correction1 = 1.0 - beta1.powi(self.steps as i32);
        let correction2 = 1.0 - beta2.powi(self.steps as i32);
        tch::no_grad(|| {
            for ((parameter, first), second) in self.parameters.iter_mut().zip(&mut self.first).zip(&mut self.second) {
                let grad = parameter.grad();
                if !grad.defined() {
                    continue;
                }
                let _ = first.g_mul_scalar_(beta1).g_add_(&(&grad * (1.0 - beta1)));
                let _ = second.g_mul_scalar_(beta2).g_add_(&(&grad * &grad * (1.0 - beta2)));
                let denominator = (second.shallow_clone() / correction2).sqrt() + epsilon;
                let update = first.shallow_clone() / denominator * (learning_rate / correction1);
                let _ = parameter.g_sub_(&update);
            }
        });
    }
}
