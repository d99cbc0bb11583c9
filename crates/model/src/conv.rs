//! 1-D convolution over time in (batch, time, channels) layout, as unfold + one matrix
//! product.
//!
//! candle 0.11.1's own `conv1d` backward is wrong on the CPU: its input gradient differs
//! from finite differences (kernel 4, stride 1, no padding), and with stride 2, padding 1
//! and a one-frame output its `conv_transpose1d` underflows and panics. This version is
//! built only from ops whose backward is right (`pad_with_zeros`, `narrow`,
//! `index_select`, `cat`, `matmul`; checked in tests/gradients.rs). Weights have PyTorch's
//! `Conv1d` layout, `weight (out, in, kernel)` and `bias (out)`, so checkpoints and
//! PyTorch state dicts share names and shapes.

use candle_core::{D, Tensor};
use candle_nn::{Init, VarBuilder};

use crate::error::Result;

#[derive(Debug, Clone)]
pub struct TimeConv {
    /// `(out, in, kernel)`: the variable itself, so optimiser updates are seen. (A
    /// reordered copy made here would freeze the weights during training.)
    weight: Tensor,
    bias: Tensor,
    kernel: usize,
    stride: usize,
    padding: usize,
}

impl TimeConv {
    /// `weight` and `bias` under `vb`; fresh weights are PyTorch's default
    /// (uniform in +-1/sqrt(in * kernel)).
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        kernel: usize,
        stride: usize,
        padding: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let bound = 1.0 / ((in_dim * kernel) as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let weight = vb.get_with_hints((out_dim, in_dim, kernel), "weight", init)?;
        let bias = vb.get_with_hints(out_dim, "bias", init)?;
        Ok(Self {
            weight,
            bias,
            kernel,
            stride,
            padding,
        })
    }

    /// Number of output frames for `len` input frames (0 when the input is too short).
    pub fn out_len(&self, len: usize) -> usize {
        crate::config::conv_out_len(len, self.kernel, self.stride, self.padding).unwrap_or(0)
    }

    /// `x (B, L, in)` -> `(B, L_out, out)`, zero padding on both sides.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let x = if self.padding > 0 {
            x.pad_with_zeros(1, self.padding, self.padding)?
        } else {
            x.clone()
        };
        self.forward_padded(&x)
    }

    /// As [`TimeConv::forward`] on an input that already holds its own context frames
    /// (no padding added).
    pub fn forward_padded(&self, x: &Tensor) -> Result<Tensor> {
        let (b, len, c) = x.dims3()?;
        let out_len =
            crate::config::conv_out_len(len, self.kernel, self.stride, 0).ok_or_else(|| {
                crate::ModelError::Input(format!(
                    "{len} frames are too few for a kernel of {}",
                    self.kernel
                ))
            })?;
        let taps = (0..self.kernel)
            .map(|j| {
                if self.stride == 1 {
                    Ok(x.narrow(1, j, out_len)?)
                } else {
                    let rows: Vec<u32> =
                        (0..out_len).map(|t| (j + t * self.stride) as u32).collect();
                    Ok(x.index_select(&Tensor::new(rows.as_slice(), x.device())?, 1)?)
                }
            })
            .collect::<Result<Vec<_>>>()?;
        let cols = Tensor::cat(&taps, D::Minus1)?.reshape((b * out_len, self.kernel * c))?;
        // (out, in, kernel) -> (kernel * in, out), kernel-major like the unfolded columns.
        let out_dim = self.weight.dim(0)?;
        let w = self
            .weight
            .permute((2, 1, 0))?
            .reshape((self.kernel * c, out_dim))?;
        let y = cols.matmul(&w)?.broadcast_add(&self.bias)?;
        Ok(y.reshape((b, out_len, out_dim))?)
    }
}
