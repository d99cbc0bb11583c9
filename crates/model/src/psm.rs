//! Pose module (PsM, stage 2): log-mel frames -> per-frame head rotation vector.
//!
//! `mels (B, T, M)` -> 7 causal Conv1d over time (kernel 3; each sees its input's current
//! frame and the `kernel - 1` before it, zeros before the clip start; ReLU) -> 2 stacked
//! LSTM layers (PyTorch's equations, gate order i, f, g, o, both biases b_ih and b_hh) ->
//! Linear -> `(B, T, 3)` axis-angle radians relative to the clip's first frame.
//!
//! Frame rate: PsM maps one input frame to one output frame. The caller aligns the
//! log-mel frames to the mesh frame rate before calling (e.g. a hop of sample_rate / fps),
//! so every output row is the pose of one mesh frame.
//!
//! Everything is causal, so a clip of any length can be processed in chunks: a
//! [`PsmState`] carries each convolution's last `kernel - 1` input frames and each LSTM
//! layer's (h, c) from one chunk to the next, and chunked output equals one pass.
//! Weights: `psm.conv{k}.{weight,bias}`, `psm.lstm.{weight,bias}_{ih,hh}_l{k}` (the names of
//! one PyTorch `nn.LSTM(num_layers=2)`), `psm.out`.
//!
//! Input normalisation: a checkpoint may carry `psm.input_norm.{mean,std}` (`M` values
//! each, the training corpus's per-band statistics); the input is then `(mels - mean) / std`
//! before the first layer. Raw log-mel (natural log, floor about -23) is far from zero-mean
//! unit-scale, and with it Adam at lr 1e-3 collapses the PsM to the zero predictor. The
//! statistics are constants, never trained; checkpoints without them take raw input.

use candle_core::{DType, Module, Tensor};
use candle_nn::{Init, Linear, VarBuilder};

use crate::config::ModelConfig;
use crate::conv::TimeConv;
use crate::error::{ModelError, Result};

/// One LSTM layer with PyTorch's parameters and equations.
#[derive(Debug, Clone)]
pub struct LstmLayer {
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    hidden: usize,
}

impl LstmLayer {
    /// Weights `weight_ih_l{k}`, `weight_hh_l{k}`, `bias_ih_l{k}`, `bias_hh_l{k}` under `vb`,
    /// initialised as PyTorch does (uniform in +-1/sqrt(hidden)) when created.
    pub fn new(in_dim: usize, hidden: usize, layer: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / (hidden as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let w_ih = vb.get_with_hints((4 * hidden, in_dim), &format!("weight_ih_l{layer}"), init)?;
        let w_hh = vb.get_with_hints((4 * hidden, hidden), &format!("weight_hh_l{layer}"), init)?;
        let b_ih = vb.get_with_hints(4 * hidden, &format!("bias_ih_l{layer}"), init)?;
        let b_hh = vb.get_with_hints(4 * hidden, &format!("bias_hh_l{layer}"), init)?;
        Ok(Self {
            w_ih,
            w_hh,
            b_ih,
            b_hh,
            hidden,
        })
    }

    /// One time step: `x (B, in)`, state `(h, c)` each `(B, H)` -> new `(h, c)`.
    /// b_ih + b_hh, summed per call so optimiser updates of either are seen.
    fn bias(&self) -> Result<Tensor> {
        Ok((&self.b_ih + &self.b_hh)?)
    }

    pub fn step(&self, x: &Tensor, h: &Tensor, c: &Tensor) -> Result<(Tensor, Tensor)> {
        let gates = x.matmul(&self.w_ih.t()?)?.broadcast_add(&self.bias()?)?;
        self.step_projected(&gates, h, c)
    }

    /// A step whose input projection `x W_ih^T + b` is already computed.
    fn step_projected(&self, gates_x: &Tensor, h: &Tensor, c: &Tensor) -> Result<(Tensor, Tensor)> {
        let gates = (gates_x + h.matmul(&self.w_hh.t()?)?)?;
        let hd = self.hidden;
        let i = candle_nn::ops::sigmoid(&gates.narrow(1, 0, hd)?)?;
        let f = candle_nn::ops::sigmoid(&gates.narrow(1, hd, hd)?)?;
        let g = gates.narrow(1, 2 * hd, hd)?.tanh()?;
        let o = candle_nn::ops::sigmoid(&gates.narrow(1, 3 * hd, hd)?)?;
        let c = ((f * c)? + (i * g)?)?;
        let h = (o * c.tanh()?)?;
        Ok((h, c))
    }

    /// A sequence `x (B, T, in)` from state `(h, c)`: returns `(B, T, H)` and the final state.
    pub fn forward_seq(
        &self,
        x: &Tensor,
        h: &Tensor,
        c: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (b, t, d) = x.dims3()?;
        // The input projection of all steps is one matrix product; only h W_hh is sequential.
        let gates = x
            .reshape((b * t, d))?
            .matmul(&self.w_ih.t()?)?
            .broadcast_add(&self.bias()?)?
            .reshape((b, t, 4 * self.hidden))?;
        let (mut h, mut c) = (h.clone(), c.clone());
        let mut outs = Vec::with_capacity(t);
        for step in 0..t {
            let g = gates.narrow(1, step, 1)?.squeeze(1)?;
            (h, c) = self.step_projected(&g, &h, &c)?;
            outs.push(h.clone());
        }
        Ok((Tensor::stack(&outs, 1)?, h, c))
    }
}

use crate::norm::InputNorm;
pub use crate::norm::{INPUT_MEAN, INPUT_STD, InputStatistics, MIN_INPUT_STD};

/// What PsM carries from one chunk to the next.
#[derive(Debug, Clone)]
pub struct PsmState {
    /// Per convolution: its last `kernel - 1` input frames, `(B, kernel - 1, C_in)`.
    conv_context: Vec<Tensor>,
    /// Per LSTM layer: `(h, c)`, each `(B, H)`.
    lstm: Vec<(Tensor, Tensor)>,
    batch: usize,
}

impl PsmState {
    /// Number of clips processed side by side.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

#[derive(Debug, Clone)]
pub struct Psm {
    norm: Option<InputNorm>,
    convs: Vec<TimeConv>,
    conv_in: Vec<usize>,
    kernel: usize,
    lstm: Vec<LstmLayer>,
    out: Linear,
    mels: usize,
}

impl Psm {
    /// `vb` is the `psm` path of the model. Input statistics are used when `vb` holds
    /// them (a training run inserts them into its VarMap before building the model).
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate().map_err(|message| ModelError::Config {
            origin: "<in memory>".into(),
            message,
        })?;
        let p = &cfg.psm;
        let norm = InputNorm::load(p.mels, &vb)?;
        let mut convs = Vec::with_capacity(p.conv_layers);
        let mut conv_in = Vec::with_capacity(p.conv_layers);
        let mut width = p.mels;
        for k in 0..p.conv_layers {
            convs.push(TimeConv::new(
                width,
                p.conv_channels,
                p.kernel,
                1,
                0,
                vb.pp(format!("conv{k}")),
            )?);
            conv_in.push(width);
            width = p.conv_channels;
        }
        let mut lstm = Vec::with_capacity(p.lstm_layers);
        for k in 0..p.lstm_layers {
            lstm.push(LstmLayer::new(width, p.lstm_hidden, k, vb.pp("lstm"))?);
            width = p.lstm_hidden;
        }
        // Zero-initialised: an untrained model predicts the zero pose.
        let out = crate::linear::linear_init(width, 3, Init::Const(0.0), vb.pp("out"))?;
        Ok(Self {
            norm,
            convs,
            conv_in,
            kernel: p.kernel,
            lstm,
            out,
            mels: p.mels,
        })
    }

    /// Whether the input is normalised by stored per-band statistics.
    pub fn normalizes_input(&self) -> bool {
        self.norm.is_some()
    }

    /// The state before the first frame of `batch` clips: zero input frames before the
    /// start (after normalisation: the training corpus's mean frame).
    pub fn zero_state(&self, batch: usize) -> Result<PsmState> {
        let device = self.out.weight().device();
        let conv_context = self
            .conv_in
            .iter()
            .map(|&c| Tensor::zeros((batch, self.kernel - 1, c), DType::F32, device))
            .collect::<candle_core::Result<Vec<_>>>()?;
        let lstm = self
            .lstm
            .iter()
            .map(|l| {
                let z = Tensor::zeros((batch, l.hidden), DType::F32, device)?;
                Ok((z.clone(), z))
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(PsmState {
            conv_context,
            lstm,
            batch,
        })
    }

    /// A whole clip at once: `mels (B, T, M)` -> `(B, T, 3)`.
    pub fn forward(&self, mels: &Tensor) -> Result<Tensor> {
        let mut state = self.zero_state(mels.dim(0)?)?;
        self.forward_chunk(mels, &mut state)
    }

    /// The next `T` frames of the clips in `state`: `(B, T, M)` -> `(B, T, 3)`, updating
    /// `state` so the following chunk continues where this one ended.
    pub fn forward_chunk(&self, mels: &Tensor, state: &mut PsmState) -> Result<Tensor> {
        let (b, t) = match mels.dims() {
            &[b, t, m] if m == self.mels && mels.dtype() == DType::F32 => (b, t),
            dims => {
                return Err(ModelError::Input(format!(
                    "log-mel input must be f32 (clips, frames, {}), got {:?} {dims:?}",
                    self.mels,
                    mels.dtype()
                )));
            }
        };
        if b != state.batch {
            return Err(ModelError::Input(format!(
                "chunk has {b} clips but the streaming state was made for {}",
                state.batch
            )));
        }
        if t == 0 {
            return Ok(Tensor::zeros((b, 0, 3), DType::F32, mels.device())?);
        }
        let ctx = self.kernel - 1;
        let mut x = match &self.norm {
            Some(norm) => norm.apply(mels)?,
            None => mels.clone(),
        };
        for (conv, context) in self.convs.iter().zip(state.conv_context.iter_mut()) {
            let input = if ctx > 0 {
                Tensor::cat(&[&*context, &x], 1)?
            } else {
                x
            };
            if ctx > 0 {
                *context = input.narrow(1, t, ctx)?.contiguous()?;
            }
            x = conv.forward_padded(&input)?.relu()?;
        }
        for (layer, (h, c)) in self.lstm.iter().zip(state.lstm.iter_mut()) {
            let (y, h_new, c_new) = layer.forward_seq(&x, h, c)?;
            (*h, *c) = (h_new, c_new);
            x = y;
        }
        let width = x.dim(2)?;
        let y = self.out.forward(&x.reshape((b * t, width))?)?;
        Ok(y.reshape((b, t, 3))?)
    }

    /// The LSTM layers, in order.
    pub fn lstm_layers(&self) -> &[LstmLayer] {
        &self.lstm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_statistics_are_the_population_mean_and_std_per_band() {
        // Band 0: 1, 2, 3, 6 -> mean 3, variance (4 + 1 + 0 + 9) / 4 = 3.5.
        // Band 1: constant -> std floored at MIN_INPUT_STD.
        // Added in two blocks, as training adds one sequence at a time.
        let mut stats = InputStatistics::new(2);
        assert!(stats.finish().is_none());
        stats.add(&[1.0, -5.0, 2.0, -5.0]);
        stats.add(&[3.0, -5.0, 6.0, -5.0]);
        let (mean, std) = stats.finish().unwrap();
        assert_eq!(mean, vec![3.0, -5.0]);
        assert!((std[0] - 3.5f32.sqrt()).abs() < 1e-6, "{}", std[0]);
        assert_eq!(std[1], MIN_INPUT_STD);
    }
}
