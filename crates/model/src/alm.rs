//! Audio local module (ALM): speech window -> one local feature per vertex.
//!
//! `features (B, W, D)` -> Conv1d over time (D channels in, kernel 4, stride 1, no
//! padding, ReLU) x 5 -> flatten (channel-major, as PyTorch's `flatten(1)`) -> Linear +
//! ReLU x 3 -> Linear -> N * c_local, reshaped to (B, N, c_local). With W = 16 the five
//! valid convolutions shrink the window 16 -> 13 -> 10 -> 7 -> 4 -> 1.
//! Weights: `alm.conv{k}.{weight,bias}`, `alm.fc{k}.{weight,bias}`.

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};

use crate::config::ModelConfig;
use crate::conv::TimeConv;
use crate::error::Result;

#[derive(Debug, Clone)]
pub struct Alm {
    convs: Vec<TimeConv>,
    fcs: Vec<Linear>,
    vertex_count: usize,
    c_local: usize,
}

impl Alm {
    /// `vb` is the `alm` path of the model.
    pub fn new(cfg: &ModelConfig, vertex_count: usize, vb: VarBuilder) -> Result<Self> {
        let a = &cfg.alm;
        let mut convs = Vec::with_capacity(a.conv_layers);
        let mut channels = cfg.features.dim;
        for k in 0..a.conv_layers {
            convs.push(TimeConv::new(
                channels,
                a.conv_channels,
                a.kernel,
                a.stride,
                0,
                vb.pp(format!("conv{k}")),
            )?);
            channels = a.conv_channels;
        }
        let out_len = cfg.alm_conv_out_len().unwrap_or(1);
        let mut width = channels * out_len;
        let mut fcs = Vec::with_capacity(a.linear_layers);
        for k in 0..a.linear_layers {
            let out = if k + 1 == a.linear_layers {
                vertex_count * a.c_local
            } else {
                a.hidden
            };
            fcs.push(candle_nn::linear(width, out, vb.pp(format!("fc{k}")))?);
            width = out;
        }
        Ok(Self {
            convs,
            fcs,
            vertex_count,
            c_local: a.c_local,
        })
    }

    /// `features (B, W, D)` -> `(B, N, c_local)`.
    pub fn forward(&self, features: &Tensor) -> Result<Tensor> {
        let b = features.dim(0)?;
        let mut x = features.clone();
        for conv in &self.convs {
            x = conv.forward(&x)?.relu()?;
        }
        // Channel-major flattening, as PyTorch's (B, C, L).flatten(1).
        let mut x = x.transpose(1, 2)?.contiguous()?.flatten_from(1)?;
        let last = self.fcs.len() - 1;
        for (k, fc) in self.fcs.iter().enumerate() {
            x = fc.forward(&x)?;
            if k != last {
                x = x.relu()?;
            }
        }
        Ok(x.reshape((b, self.vertex_count, self.c_local))?)
    }
}
