//! Owned f32 tensors, the in-memory form of `policy.safetensors`.

use std::borrow::Cow;
use std::collections::BTreeMap;

use safetensors::{Dtype, View};

/// Tensors by name. A `BTreeMap` so that iteration (and hence files) are deterministic.
pub type TensorMap = BTreeMap<String, Tensor>;

/// A dense row-major (C order) f32 tensor, as PyTorch stores it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    shape: Vec<usize>,
    data: Vec<f32>,
}

/// `Tensor::new` was given data whose length does not match the shape.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shape {shape:?} holds {expected} elements, got {found}")]
pub struct ShapeMismatch {
    /// Requested shape.
    pub shape: Vec<usize>,
    /// Product of the shape.
    pub expected: usize,
    /// Data length given.
    pub found: usize,
}

impl Tensor {
    /// A tensor of `shape` holding `data` in row-major order.
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Result<Self, ShapeMismatch> {
        let expected = shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
        match expected {
            Some(expected) if expected == data.len() => Ok(Self { shape, data }),
            _ => Err(ShapeMismatch {
                expected: expected.unwrap_or(usize::MAX),
                found: data.len(),
                shape,
            }),
        }
    }

    /// A rank-1 tensor.
    pub fn vector(data: Vec<f32>) -> Self {
        Self {
            shape: vec![data.len()],
            data,
        }
    }

    /// Shape, outermost dimension first.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Elements in row-major order.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Consumes the tensor, returning `(shape, data)`.
    pub fn into_parts(self) -> (Vec<usize>, Vec<f32>) {
        (self.shape, self.data)
    }

    /// Decodes little-endian f32 bytes (the safetensors encoding).
    pub(crate) fn from_le_bytes(shape: Vec<usize>, bytes: &[u8]) -> Result<Self, ShapeMismatch> {
        let data = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if !bytes.len().is_multiple_of(4) {
            return Err(ShapeMismatch {
                expected: shape.iter().product(),
                found: bytes.len() / 4,
                shape,
            });
        }
        Self::new(shape, data)
    }
}

impl View for &Tensor {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }

    fn shape(&self) -> &[usize] {
        &self.shape
    }

    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Owned(self.data.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn data_len(&self) -> usize {
        self.data.len() * 4
    }
}
