//! The thermoloco.v1 protocol: generated messages and services, plus the tensor encoding both
//! sides share (little-endian bytes with shape and dtype; never repeated floats).

#![allow(clippy::derive_partial_eq_without_eq)]

pub mod transport;

/// Generated messages, client and server of package `thermoloco.v1` (their docs are the comments
/// of `proto/thermoloco.proto`).
#[allow(missing_docs)]
pub mod v1 {
    tonic::include_proto!("thermoloco.v1");
}

/// The ONNX model messages of `proto/onnx/onnx.proto` (onnx 1.20.0, Apache-2.0), for the exporter.
#[allow(missing_docs, clippy::all)]
pub mod onnx {
    tonic::include_proto!("onnx");
}

use v1::{DType, Tensor};

/// A tensor that does not match what the receiver expects; names the tensor and what is wrong.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TensorError {
    /// A required tensor is absent.
    #[error("tensor `{0}` is missing")]
    Missing(String),
    /// Wrong dtype.
    #[error("tensor `{name}` has dtype {found:?}, expected {expected:?}")]
    DType {
        /// The tensor.
        name: String,
        /// The dtype received (its protobuf number).
        found: i32,
        /// The dtype expected.
        expected: DType,
    },
    /// Wrong shape.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        /// The tensor.
        name: String,
        /// The shape received.
        found: Vec<u64>,
        /// The shape expected.
        expected: Vec<u64>,
    },
    /// Byte length does not match the shape.
    #[error("tensor `{name}` has {found} bytes, its shape needs {expected}")]
    Length {
        /// The tensor.
        name: String,
        /// Bytes received.
        found: usize,
        /// Bytes the shape needs.
        expected: usize,
    },
    /// A NaN or infinite value.
    #[error("tensor `{name}` holds a non-finite value at index {index}")]
    NonFinite {
        /// The tensor.
        name: String,
        /// Index of the first non-finite value.
        index: usize,
    },
}

/// Encodes f32 values of `shape` as a little-endian tensor.
pub fn f32_tensor(name: &str, shape: &[usize], values: &[f32]) -> Tensor {
    debug_assert_eq!(shape.iter().product::<usize>(), values.len(), "shape and values of `{name}` disagree");
    let mut data = Vec::with_capacity(values.len() * 4);
    for value in values {
        data.extend_from_slice(&value.to_le_bytes());
    }
    Tensor {
        name: name.to_string(),
        shape: shape.iter().map(|size| *size as u64).collect(),
        dtype: DType::DtypeF32 as i32,
        data: data.into(),
    }
}

/// Encodes u8 values of `shape`.
pub fn u8_tensor(name: &str, shape: &[usize], values: &[u8]) -> Tensor {
    debug_assert_eq!(shape.iter().product::<usize>(), values.len(), "shape and values of `{name}` disagree");
    Tensor {
        name: name.to_string(),
        shape: shape.iter().map(|size| *size as u64).collect(),
        dtype: DType::DtypeU8 as i32,
        data: values.to_vec().into(),
    }
}

/// The tensor named `name` among `tensors`.
pub fn find<'a>(tensors: &'a [Tensor], name: &str) -> Result<&'a Tensor, TensorError> {
    tensors.iter().find(|tensor| tensor.name == name).ok_or_else(|| TensorError::Missing(name.to_string()))
}

fn check_shape(tensor: &Tensor, dtype: DType, shape: &[usize], width: usize) -> Result<(), TensorError> {
    if tensor.dtype != dtype as i32 {
        return Err(TensorError::DType { name: tensor.name.clone(), found: tensor.dtype, expected: dtype });
    }
    let expected: Vec<u64> = shape.iter().map(|size| *size as u64).collect();
    if tensor.shape != expected {
        return Err(TensorError::Shape { name: tensor.name.clone(), found: tensor.shape.clone(), expected });
    }
    let bytes = shape.iter().product::<usize>() * width;
    if tensor.data.len() != bytes {
        return Err(TensorError::Length { name: tensor.name.clone(), found: tensor.data.len(), expected: bytes });
    }
    Ok(())
}

/// Decodes an f32 tensor of exactly `shape`, rejecting non-finite values.
pub fn decode_f32(tensor: &Tensor, shape: &[usize]) -> Result<Vec<f32>, TensorError> {
    check_shape(tensor, DType::DtypeF32, shape, 4)?;
    let mut values = Vec::with_capacity(tensor.data.len() / 4);
    for (index, bytes) in tensor.data.chunks_exact(4).enumerate() {
        let value = f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        if !value.is_finite() {
            return Err(TensorError::NonFinite { name: tensor.name.clone(), index });
        }
        values.push(value);
    }
    Ok(values)
}

/// Decodes a u8 tensor of exactly `shape` whose values are 0 or 1 (flags).
pub fn decode_flags(tensor: &Tensor, shape: &[usize]) -> Result<Vec<u8>, TensorError> {
    check_shape(tensor, DType::DtypeU8, shape, 1)?;
    if let Some(index) = tensor.data.iter().position(|value| *value > 1) {
        return Err(TensorError::NonFinite { name: tensor.name.clone(), index });
    }
    Ok(tensor.data.to_vec())
}

/// Decodes an f32 tensor of any shape (weights), returning its shape and values.
pub fn decode_any_f32(tensor: &Tensor) -> Result<(Vec<usize>, Vec<f32>), TensorError> {
    let shape: Vec<usize> = tensor.shape.iter().map(|size| *size as usize).collect();
    let values = decode_f32(tensor, &shape)?;
    Ok((shape, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_round_trip_is_exact_and_little_endian() {
        let values = [1.5f32, -0.0, 3.25e-7, f32::MAX];
        let tensor = f32_tensor("x", &[2, 2], &values);
        assert_eq!(&tensor.data[..4], &1.5f32.to_le_bytes());
        assert_eq!(decode_f32(&tensor, &[2, 2]).unwrap(), values);
    }

    #[test]
    fn bad_tensors_are_named() {
        let tensor = f32_tensor("critic", &[2, 3], &[0.0; 6]);
        let error = decode_f32(&tensor, &[3, 2]).unwrap_err().to_string();
        assert!(error.contains("critic") && error.contains("shape"), "{error}");
        let mut truncated = tensor.clone();
        truncated.data = truncated.data.slice(..20);
        assert!(matches!(decode_f32(&truncated, &[2, 3]), Err(TensorError::Length { .. })));
        let nan = f32_tensor("rewards", &[2], &[0.0, f32::NAN]);
        assert_eq!(decode_f32(&nan, &[2]).unwrap_err(), TensorError::NonFinite { name: "rewards".into(), index: 1 });
        let flags = u8_tensor("dones", &[2], &[0, 2]);
        assert!(decode_flags(&flags, &[2]).is_err());
        assert!(matches!(decode_f32(&flags, &[2]), Err(TensorError::DType { .. })));
    }
}
