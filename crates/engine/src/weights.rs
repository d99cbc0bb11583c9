//! Weight extraction: named candle tensors (a checkpoint's, or a training VarMap's) become
//! contiguous f32 matrices laid out for the kernels, once, when an engine is built.

use std::collections::HashMap;

use candle_core::Tensor;

use crate::error::{EngineError, Result};

/// Named weights, looked up with shape checks.
pub struct NamedWeights {
    tensors: HashMap<String, Tensor>,
}

impl NamedWeights {
    pub fn new(tensors: HashMap<String, Tensor>) -> Self {
        Self { tensors }
    }

    /// The tensors of a VarMap (its current values).
    pub fn from_varmap(varmap: &candle_nn::VarMap) -> Self {
        Self::new(
            hava_model::checkpoint::varmap_tensors(varmap)
                .into_iter()
                .collect(),
        )
    }

    /// Whether a tensor named `name` is present.
    pub fn contains(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// The values of `name`, which must have shape `dims`, row-major.
    pub fn get(&self, name: &str, dims: &[usize]) -> Result<Vec<f32>> {
        let t = self
            .tensors
            .get(name)
            .ok_or_else(|| EngineError::Weights(format!("'{name}' is missing")))?;
        if t.dims() != dims {
            return Err(EngineError::Weights(format!(
                "'{name}' has shape {:?}, the config needs {dims:?}",
                t.dims()
            )));
        }
        let flat = t.flatten_all()?;
        let values = match t.dtype() {
            candle_core::DType::F32 => flat.to_vec1::<f32>()?,
            // Converted in one pass into the values' own buffer (candle's `to_dtype` makes
            // an f32 tensor first, then a copy of it: most of loading Whisper's encoder).
            candle_core::DType::F16 => {
                use half::slice::HalfFloatSliceExt;
                let halves = flat.to_vec1::<half::f16>()?;
                let mut values = vec![0f32; halves.len()];
                halves.convert_to_f32_slice(&mut values);
                values
            }
            _ => flat.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>()?,
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(EngineError::Weights(format!(
                "'{name}' holds NaN or infinite values"
            )));
        }
        Ok(values)
    }
}

/// A module's input normalisation (`PREFIX.input_norm.{mean,std}`, hava-model's
/// [`hava_model::norm`]): `(x - mean) * inv_std` per channel.
#[derive(Debug, Clone)]
pub(crate) struct InputNorm {
    pub mean: Vec<f32>,
    pub inv_std: Vec<f32>,
}

impl InputNorm {
    /// The statistics under `prefix` (`"psm."`, or `""` for stage 1), `dim` values each;
    /// `None` when the weights carry none.
    pub fn load(weights: &NamedWeights, prefix: &str, dim: usize) -> Result<Option<Self>> {
        use hava_model::norm::{INPUT_MEAN, INPUT_STD};
        if !weights.contains(&format!("{prefix}{INPUT_MEAN}")) {
            return Ok(None);
        }
        let std = weights.get(&format!("{prefix}{INPUT_STD}"), &[dim])?;
        if let Some(v) = std.iter().find(|v| **v <= 0.0) {
            return Err(EngineError::Weights(format!(
                "'{prefix}{INPUT_STD}' holds {v}; every channel's standard deviation must be positive"
            )));
        }
        Ok(Some(Self {
            mean: weights.get(&format!("{prefix}{INPUT_MEAN}"), &[dim])?,
            inv_std: std.iter().map(|s| 1.0 / s).collect(),
        }))
    }

    /// Normalises whole rows of `dim` values in place.
    pub fn apply(&self, rows: &mut [f32]) {
        for row in rows.chunks_exact_mut(self.mean.len()) {
            for ((x, mu), s) in row.iter_mut().zip(&self.mean).zip(&self.inv_std) {
                *x = (*x - mu) * s;
            }
        }
    }
}

/// `(rows, cols)` row-major -> `(cols, rows)` row-major.
pub fn transpose(a: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    debug_assert_eq!(a.len(), rows * cols);
    // In square tiles, so both sides stay in cache: element by element, every write of a
    // large matrix (Whisper's 2048 x 512 layers) missed it, and transposing was a fifth of
    // loading the encoder.
    const TILE: usize = 32;
    let mut t = vec![0f32; a.len()];
    for r0 in (0..rows).step_by(TILE) {
        let r1 = (r0 + TILE).min(rows);
        for c0 in (0..cols).step_by(TILE) {
            for c in c0..(c0 + TILE).min(cols) {
                let column = a[r0 * cols + c..].iter().step_by(cols);
                for (out, &v) in t[c * rows + r0..c * rows + r1].iter_mut().zip(column) {
                    *out = v;
                }
            }
        }
    }
    t
}

/// A Linear layer as `y = x Wt + b` with `Wt (in, out)`.
#[derive(Debug, Clone)]
pub struct Dense {
    pub wt: Vec<f32>,
    pub bias: Vec<f32>,
    pub in_dim: usize,
    pub out_dim: usize,
}

impl Dense {
    /// candle-nn Linear weights `{prefix}.weight (out, in)`, `{prefix}.bias (out)`.
    pub fn load(w: &NamedWeights, prefix: &str, in_dim: usize, out_dim: usize) -> Result<Self> {
        let weight = w.get(&format!("{prefix}.weight"), &[out_dim, in_dim])?;
        Ok(Self {
            wt: transpose(&weight, out_dim, in_dim),
            bias: w.get(&format!("{prefix}.bias"), &[out_dim])?,
            in_dim,
            out_dim,
        })
    }
}

/// A Conv1d over time as one product of unfolded windows `(L_out, kernel * in)` with
/// `w (kernel * in, out)`, kernel-major like hava-model's `TimeConv`.
#[derive(Debug, Clone)]
pub struct Conv {
    pub w: Vec<f32>,
    pub bias: Vec<f32>,
    pub in_dim: usize,
    pub out_dim: usize,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl Conv {
    /// PyTorch layout `{prefix}.weight (out, in, kernel)`, `{prefix}.bias (out)`.
    pub fn load(
        w: &NamedWeights,
        prefix: &str,
        (in_dim, out_dim, kernel): (usize, usize, usize),
        stride: usize,
        padding: usize,
    ) -> Result<Self> {
        let weight = w.get(&format!("{prefix}.weight"), &[out_dim, in_dim, kernel])?;
        let mut unfolded = vec![0f32; weight.len()];
        for o in 0..out_dim {
            for c in 0..in_dim {
                for j in 0..kernel {
                    unfolded[(j * in_dim + c) * out_dim + o] =
                        weight[(o * in_dim + c) * kernel + j];
                }
            }
        }
        Ok(Self {
            w: unfolded,
            bias: w.get(&format!("{prefix}.bias"), &[out_dim])?,
            in_dim,
            out_dim,
            kernel,
            stride,
            padding,
        })
    }

    /// Output frames for `len` input frames.
    pub fn out_len(&self, len: usize) -> usize {
        let padded = len + 2 * self.padding;
        if padded < self.kernel {
            0
        } else {
            (padded - self.kernel) / self.stride + 1
        }
    }

    /// `x (len, in)` -> `y (out_len, out)`; `pad` is scratch for the zero-padded input.
    pub fn forward(&self, x: &[f32], len: usize, pad: &mut Vec<f32>, y: &mut [f32]) {
        use crate::kernels::{MatRef, add_row_bias, matmul};
        let out_len = self.out_len(len);
        let src: &[f32] = if self.padding > 0 {
            pad.clear();
            pad.resize((len + 2 * self.padding) * self.in_dim, 0.0);
            pad[self.padding * self.in_dim..(self.padding + len) * self.in_dim]
                .copy_from_slice(&x[..len * self.in_dim]);
            pad
        } else {
            x
        };
        // Window t starts at frame t * stride: overlapping rows of one buffer.
        let lhs = MatRef::strided(
            src,
            out_len,
            self.kernel * self.in_dim,
            self.stride * self.in_dim,
        );
        let rhs = MatRef::dense(&self.w, self.kernel * self.in_dim, self.out_dim);
        matmul(y, self.out_dim, lhs, rhs, false, 1);
        add_row_bias(y, out_len, self.out_dim, &self.bias);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_moves_every_element_across_partial_tiles() {
        // Neither side a multiple of the tile, so the edge tiles are exercised.
        let (rows, cols) = (37, 70);
        let a: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
        let t = transpose(&a, rows, cols);
        for r in 0..rows {
            for c in 0..cols {
                assert_eq!(t[c * rows + r], a[r * cols + c], "({r}, {c})");
            }
        }
        assert_eq!(transpose(&t, cols, rows), a);
    }

    #[test]
    fn half_precision_weights_read_as_candle_converts_them() {
        let values: Vec<f32> = (0..24).map(|i| (i as f32 - 11.5) * 0.37).collect();
        let stored = Tensor::from_vec(values, (4, 6), &candle_core::Device::Cpu)
            .unwrap()
            .to_dtype(candle_core::DType::F16)
            .unwrap();
        let expected = stored
            .to_dtype(candle_core::DType::F32)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let weights = NamedWeights::new(HashMap::from([("w".to_string(), stored)]));
        assert_eq!(weights.get("w", &[4, 6]).unwrap(), expected);
        assert!(
            weights.get("w", &[6, 4]).is_err(),
            "a wrong shape is refused"
        );
    }
}
