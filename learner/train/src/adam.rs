//! Adam with global grad-norm clipping, written on tch tensors so that its state (moments and step
//! count) can be checkpointed and resumed exactly (tch does not expose its optimisers' state).
//! Same update as torch.optim.Adam (betas 0.9, 0.999, eps 1e-8, no weight decay).
//!
//! The parameters live in one flat buffer (each parameter tensor is re-pointed at its slice), and so
//! do the moments, so that a step is a handful of tensor ops and one host read, whatever the number of
//! parameters (torch's fused and foreach kernels do the same; tch exposes neither). A parameter
//! without a gradient counts as a zero gradient (its moments decay), where torch would skip it; every
//! parameter of thermoloco's networks gets a gradient at every step.

use tch::{Kind, Tensor};

/// One Adam optimiser over named parameters.
pub struct Adam {
    /// Parameter names, in the order of `parameters`.
    pub names: Vec<String>,
    parameters: Vec<Tensor>,
    /// Every parameter's values, concatenated in `names` order, [total]; the parameters are views of it.
    flat_parameters: Tensor,
    /// First moments, [total].
    flat_first: Tensor,
    /// Second moments, [total].
    flat_second: Tensor,
    /// First moments, one view of `flat_first` per parameter (shaped like it).
    pub first: Vec<Tensor>,
    /// Second moments, one view of `flat_second` per parameter (shaped like it).
    pub second: Vec<Tensor>,
    /// Steps taken.
    pub steps: i64,
}

/// Views of `flat` shaped like `parameters`, in order.
fn views_like(flat: &Tensor, parameters: &[Tensor]) -> Vec<Tensor> {
    let mut offset = 0i64;
    parameters
        .iter()
        .map(|parameter| {
            let count = parameter.numel() as i64;
            let view = flat.narrow(0, offset, count).view(parameter.size().as_slice());
            offset += count;
            view
        })
        .collect()
}

impl Adam {
    /// An optimiser over `(name, tensor)` pairs (sorted by name for a stable order); the tensors'
    /// values move into the optimiser's flat buffer, which every handle to them then shares.
    pub fn new(mut parameters: Vec<(String, Tensor)>) -> Self {
        parameters.sort_by(|left, right| left.0.cmp(&right.0));
        let (names, mut parameters): (Vec<String>, Vec<Tensor>) = parameters.into_iter().unzip();
        debug_assert!(
            parameters.windows(2).all(|pair| pair[0].kind() == pair[1].kind() && pair[0].device() == pair[1].device()),
            "one optimiser's parameters share a kind and a device"
        );
        let flat_parameters = match parameters.is_empty() {
            true => Tensor::zeros([0], (Kind::Float, tch::Device::Cpu)),
            false => tch::no_grad(|| {
                Tensor::cat(&parameters.iter().map(|parameter| parameter.detach().reshape([-1])).collect::<Vec<_>>(), 0)
            }),
        };
        let views = views_like(&flat_parameters, &parameters);
        for (parameter, view) in parameters.iter_mut().zip(&views) {
            parameter.set_data(view);
        }
        let flat_first = flat_parameters.zeros_like();
        let flat_second = flat_parameters.zeros_like();
        let first = views_like(&flat_first, &parameters);
        let second = views_like(&flat_second, &parameters);
        Self { names, parameters, flat_parameters, flat_first, flat_second, first, second, steps: 0 }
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

    /// Every parameter's gradient, concatenated in `names` order (zeros where none), [total].
    fn flat_gradient(&self) -> Tensor {
        let grads: Vec<Tensor> = self
            .parameters
            .iter()
            .map(|parameter| {
                let grad = parameter.grad();
                match grad.defined() {
                    true => grad.reshape([-1]),
                    false => parameter.detach().zeros_like().reshape([-1]),
                }
            })
            .collect();
        Tensor::cat(&grads, 0)
    }

    /// One Adam step with learning rate `learning_rate`, no clipping.
    pub fn step(&mut self, learning_rate: f64) {
        self.step_clipped(f64::INFINITY, learning_rate);
    }

    /// Clips the global gradient norm to `max_norm`, then takes one Adam step with learning rate
    /// `learning_rate`; returns the norm before clipping.
    pub fn step_clipped(&mut self, max_norm: f64, learning_rate: f64) -> f64 {
        if self.parameters.is_empty() {
            return 0.0;
        }
        let (beta1, beta2, epsilon) = (0.9f64, 0.999f64, 1e-8f64);
        self.steps += 1;
        let correction1 = 1.0 - beta1.powi(self.steps as i32);
        let correction2 = 1.0 - beta2.powi(self.steps as i32);
        tch::no_grad(|| {
            let mut grad = self.flat_gradient();
            let total = grad.square().sum(Kind::Double).double_value(&[]).sqrt();
            let scale = max_norm / (total + 1e-6);
            if scale < 1.0 {
                let _ = grad.g_mul_scalar_(scale);
            }
            let _ = self.flat_first.g_mul_scalar_(beta1).g_add_(&(&grad * (1.0 - beta1)));
            let _ = self.flat_second.g_mul_scalar_(beta2).g_add_(&(&grad * &grad * (1.0 - beta2)));
            let denominator = (self.flat_second.shallow_clone() / correction2).sqrt() + epsilon;
            let update = self.flat_first.shallow_clone() / denominator * (learning_rate / correction1);
            let _ = self.flat_parameters.g_sub_(&update);
            total
        })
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

    /// The per-parameter update this optimiser replaced (torch's single-tensor Adam with
    /// clip_grad_norm_), as an independent reference.
    fn reference_step(parameters: &mut [Tensor], moments: &mut [(Tensor, Tensor)], steps: i32, max_norm: f64, lr: f64) {
        let (beta1, beta2, epsilon) = (0.9f64, 0.999f64, 1e-8f64);
        tch::no_grad(|| {
            let total: f64 = parameters
                .iter()
                .map(|parameter| parameter.grad().pow_tensor_scalar(2).sum(Kind::Double).double_value(&[]))
                .sum::<f64>()
                .sqrt();
            let scale = max_norm / (total + 1e-6);
            for (parameter, (first, second)) in parameters.iter_mut().zip(moments.iter_mut()) {
                let mut grad = parameter.grad();
                if scale < 1.0 {
                    let _ = grad.g_mul_scalar_(scale);
                }
                let _ = first.g_mul_scalar_(beta1).g_add_(&(&grad * (1.0 - beta1)));
                let _ = second.g_mul_scalar_(beta2).g_add_(&(&grad * &grad * (1.0 - beta2)));
                let denominator = (second.shallow_clone() / (1.0 - beta2.powi(steps))).sqrt() + epsilon;
                let update = first.shallow_clone() / denominator * (lr / (1.0 - beta1.powi(steps)));
                let _ = parameter.g_sub_(&update);
            }
        });
    }

    fn loss(parameters: &[Tensor], coefficients: &[Tensor]) -> Tensor {
        parameters
            .iter()
            .zip(coefficients)
            .map(|(parameter, coefficient)| {
                (parameter * coefficient).sum(Kind::Float) + parameter.pow_tensor_scalar(2).sum(Kind::Float) * 0.5
            })
            .fold(Tensor::zeros([], (Kind::Float, Device::Cpu)), |sum, term| sum + term)
    }

    #[test]
    fn flat_update_equals_the_per_parameter_update_and_moves_the_callers_tensors() {
        tch::manual_seed(7);
        let shapes: [&[i64]; 3] = [&[4, 3], &[3], &[2, 5]];
        let initial: Vec<Tensor> =
            shapes.iter().map(|shape| Tensor::randn(*shape, (Kind::Float, Device::Cpu))).collect();
        let coefficients: Vec<Tensor> =
            shapes.iter().map(|shape| Tensor::randn(*shape, (Kind::Float, Device::Cpu)) * 3.0).collect();
        let handles: Vec<Tensor> = initial.iter().map(|tensor| tensor.copy().set_requires_grad(true)).collect();
        let named = handles.iter().enumerate().map(|(index, tensor)| (format!("p{index}"), tensor.shallow_clone()));
        let mut adam = Adam::new(named.collect());
        let mut reference: Vec<Tensor> = initial.iter().map(|tensor| tensor.copy().set_requires_grad(true)).collect();
        let mut moments: Vec<(Tensor, Tensor)> =
            reference.iter().map(|tensor| (tensor.zeros_like(), tensor.zeros_like())).collect();
        for step in 1..=6 {
            // A max norm below the gradient's norm on some steps, so that clipping is exercised.
            let max_norm = if step % 2 == 0 { 1.0 } else { 100.0 };
            adam.zero_grad();
            loss(&handles, &coefficients).backward();
            let norm = adam.step_clipped(max_norm, 0.05);
            assert!(norm > 1.0, "the clipped steps clip: norm {norm}");
            for tensor in &mut reference {
                let mut grad = tensor.grad();
                if grad.defined() {
                    let _ = grad.zero_();
                }
            }
            loss(&reference, &coefficients).backward();
            reference_step(&mut reference, &mut moments, step, max_norm, 0.05);
        }
        for (index, (handle, expected)) in handles.iter().zip(&reference).enumerate() {
            let difference = (handle - expected).abs().max().double_value(&[]);
            assert!(difference < 1e-6, "parameter {index} differs by {difference}");
            let moved = (handle - &initial[index]).abs().max().double_value(&[]);
            assert!(moved > 0.1, "parameter {index} moved only {moved}");
            let first_difference = (&adam.first[index] - &moments[index].0).abs().max().double_value(&[]);
            assert!(first_difference < 1e-6, "first moment {index} differs by {first_difference}");
        }
    }
}
