//! Audio global module (AGM, VOCA's speech encoder): speech window -> one S-vector per
//! frame, later broadcast to every vertex.
//!
//! `features (B, W, D)` -> Conv1d over time (kernel 3, stride 2, padding kernel / 2,
//! ReLU) with filters 32, 32, 64, 64 -> flatten -> Linear + tanh (128) -> Linear (S).
//! With W = 16 the window shrinks 16 -> 8 -> 4 -> 2 -> 1, as in VOCA's "same" convolutions.
//! Weights: `agm.conv{k}.{weight,bias}`, `agm.fc0`, `agm.fc1`.

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};

use crate::config::ModelConfig;
use crate::conv::TimeConv;
use crate::error::Result;

#[derive(Debug, Clone)]
pub struct Agm {
    convs: Vec<TimeConv>,
    fc0: Linear,
    fc1: Linear,
}

impl Agm {
    /// `vb` is the `agm` path of the model.
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let g = &cfg.agm;
        let mut convs = Vec::with_capacity(g.conv_filters.len());
        let mut channels = cfg.features.dim;
        for (k, &filters) in g.conv_filters.iter().enumerate() {
            let name = format!("conv{k}");
            convs.push(TimeConv::new(
                channels,
                filters,
                g.kernel,
                g.stride,
                cfg.agm_padding(),
                vb.pp(name),
            )?);
            channels = filters;
        }
        let width = channels * cfg.agm_conv_out_len().unwrap_or(1);
        let fc0 = candle_nn::linear(width, g.hidden, vb.pp("fc0"))?;
        let fc1 = candle_nn::linear(g.hidden, g.out, vb.pp("fc1"))?;
        Ok(Self { convs, fc0, fc1 })
    }

    /// `features (B, W, D)` -> `(B, S)`.
    pub fn forward(&self, features: &Tensor) -> Result<Tensor> {
        let mut x = features.clone();
        for conv in &self.convs {
            x = conv.forward(&x)?.relu()?;
        }
        // Channel-major flattening, as PyTorch's (B, C, L).flatten(1).
        let x = x.transpose(1, 2)?.contiguous()?.flatten_from(1)?;
        let x = self.fc0.forward(&x)?.tanh()?;
        Ok(self.fc1.forward(&x)?)
    }
}
