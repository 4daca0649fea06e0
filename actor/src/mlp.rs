//! A pure-Rust multilayer perceptron (ELU between layers, linear output), batched with sgemm.
//!
//! Weight layout follows torch's `nn.Linear`: `weight` shape [out, in] row-major, `bias` [out].

use std::collections::BTreeMap;

use crate::error::{ActorError, Result};

/// A named tensor: shape and row-major f32 values.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub values: Vec<f32>,
}

/// A set of named tensors (what the learner broadcasts).
pub type NamedTensors = BTreeMap<String, Tensor>;

/// One fully connected layer.
#[derive(Debug, Clone)]
pub struct Linear {
    /// Weights, shape [out, in] row-major.
    pub weight: Vec<f32>,
    /// Bias, shape [out].
    pub bias: Vec<f32>,
    /// Input size.
    pub inputs: usize,
    /// Output size.
    pub outputs: usize,
}

/// An MLP with ELU activations between its layers.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
}

fn elu(value: f32) -> f32 {
    if value > 0.0 {
        value
    } else {
        value.exp_m1()
    }
}

impl Mlp {
    /// Loads `{prefix}.{k}.weight` / `{prefix}.{k}.bias` for k = 0, 1, ... and checks the chain of sizes.
    pub fn from_tensors(tensors: &NamedTensors, prefix: &str, sizes: &[usize]) -> Result<Self> {
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for (index, pair) in sizes.windows(2).enumerate() {
            let (inputs, outputs) = (pair[0], pair[1]);
            let weight = fetch(tensors, &format!("{prefix}.{index}.weight"), &[outputs, inputs])?;
            let bias = fetch(tensors, &format!("{prefix}.{index}.bias"), &[outputs])?;
            layers.push(Linear { weight, bias, inputs, outputs });
        }
        Ok(Self { layers })
    }

    /// Input size.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }

    /// Output size.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs
    }

    /// Forward pass of `batch` rows: input shape [batch, in] -> output shape [batch, out].
    pub fn forward(&self, input: &[f32], batch: usize) -> Vec<f32> {
        debug_assert_eq!(input.len(), batch * self.inputs());
        let mut current = input.to_vec();
        for (index, layer) in self.layers.iter().enumerate() {
            let mut next = vec![0.0f32; batch * layer.outputs];
            for row in next.chunks_exact_mut(layer.outputs) {
                row.copy_from_slice(&layer.bias);
            }
            // next[b, o] += sum_i current[b, i] * weight[o, i]
            unsafe {
                matrixmultiply::sgemm(
                    batch,
                    layer.inputs,
                    layer.outputs,
                    1.0,
                    current.as_ptr(),
                    layer.inputs as isize,
                    1,
                    layer.weight.as_ptr(),
                    1,
                    layer.inputs as isize,
                    1.0,
                    next.as_mut_ptr(),
                    layer.outputs as isize,
                    1,
                );
            }
            if index + 1 < self.layers.len() {
                next.iter_mut().for_each(|value| *value = elu(*value));
            }
            current = next;
        }
        current
    }
}

/// Fetches a tensor by name, checking shape and finiteness.
pub fn fetch(tensors: &NamedTensors, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
    let tensor = tensors.get(name).ok_or_else(|| ActorError::MissingTensor(name.to_string()))?;
    let count: usize = shape.iter().product();
    if tensor.shape != shape || tensor.values.len() != count {
        return Err(ActorError::BadShape {
            name: name.into(),
            actual: tensor.shape.clone(),
            expected: format!("{shape:?}"),
        });
    }
    if tensor.values.iter().any(|value| !value.is_finite()) {
        return Err(ActorError::NonFinite(name.into()));
    }
    Ok(tensor.values.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_matches_a_hand_computed_network() {
        let mut tensors = NamedTensors::new();
        // 2 -> 2 (ELU) -> 1
        tensors.insert("net.0.weight".into(), Tensor { shape: vec![2, 2], values: vec![1.0, -1.0, 0.5, 2.0] });
        tensors.insert("net.0.bias".into(), Tensor { shape: vec![2], values: vec![0.0, -1.0] });
        tensors.insert("net.1.weight".into(), Tensor { shape: vec![1, 2], values: vec![2.0, 1.0] });
        tensors.insert("net.1.bias".into(), Tensor { shape: vec![1], values: vec![0.5] });
        let mlp = Mlp::from_tensors(&tensors, "net", &[2, 2, 1]).unwrap();
        let output = mlp.forward(&[1.0, 2.0, -1.0, 0.0], 2);
        // row 1: h = [1 - 2, 0.5 + 4 - 1] = [-1, 3.5] -> elu [e^-1 - 1, 3.5] -> 2(e^-1 - 1) + 3.5 + 0.5
        let expected_first = 2.0 * ((-1.0f32).exp() - 1.0) + 3.5 + 0.5;
        // row 2: h = [-1, -0.5 - 1] = [-1, -1.5] -> elu -> 2(e^-1 - 1) + (e^-1.5 - 1) + 0.5
        let expected_second = 2.0 * ((-1.0f32).exp() - 1.0) + ((-1.5f32).exp() - 1.0) + 0.5;
        assert!((output[0] - expected_first).abs() < 1e-6);
        assert!((output[1] - expected_second).abs() < 1e-6);
    }

    #[test]
    fn wrong_shapes_and_nan_are_refused_by_name() {
        let mut tensors = NamedTensors::new();
        tensors.insert("net.0.weight".into(), Tensor { shape: vec![3, 2], values: vec![0.0; 6] });
        tensors.insert("net.0.bias".into(), Tensor { shape: vec![3], values: vec![0.0; 3] });
        let error = Mlp::from_tensors(&tensors, "net", &[2, 2]).unwrap_err().to_string();
        assert!(error.contains("net.0.weight"), "{error}");
        tensors.insert("net.0.weight".into(), Tensor { shape: vec![3, 2], values: vec![f32::NAN; 6] });
        let error = Mlp::from_tensors(&tensors, "net", &[2, 3]).unwrap_err().to_string();
        assert!(error.contains("non-finite"), "{error}");
    }
}
