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

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn first_steps_match_torch_adam_by_hand() {
        let parameter = Tensor::from_slice(&[1.0f32, -2.0]).set_requires_grad(true);
        let mut adam = Adam::new(vec![("p".into(), parameter.shallow_clone())]);
        // loss = 3 p0 + p1^2 -> grad [3, 2 p1] = [3, -4]
        for _ in 0..2 {
            adam.zero_grad();
            let loss = (&parameter * Tensor::from_slice(&[3.0f32, 0.0])).sum(Kind::Float)
                + parameter.get(1).pow_tensor_scalar(2);
            loss.backward();
            adam.step(0.1);
        }
        let values: Vec<f32> = Vec::try_from(parameter.detach().to_device(Device::Cpu)).unwrap();
        // step 1: both move by lr against the gradient sign: [0.9, -1.9].
        // step 2 (p0): m = 0.19 * 3 ... constant gradient -> m_hat = 3, v_hat = 9 -> another 0.1: 0.8.
        assert!((values[0] - 0.8).abs() < 1e-5, "{values:?}");
        // p1: grads -4 then -3.8: m = 0.1*(-4)*0.9 + 0.1*(-3.8) = -0.74, m_hat = -0.74/0.19;
        // v = 0.999*0.001*16 + 0.001*14.44 = 0.030424, v_hat = v/0.001999
        let m_hat = -0.74f64 / 0.19;
        let v_hat = 0.030424f64 / (1.0 - 0.999f64 * 0.999);
        let expected = -1.9 - 0.1 * m_hat / (v_hat.sqrt() + 1e-8);
        assert!((values[1] as f64 - expected).abs() < 1e-4, "{values:?} vs {expected}");
    }
}
