//! The dedicated CPU path of stage 2, the pose module (PsM): the same maths as
//! `hava_model::Psm` (causal Conv1d stack with ReLU, stacked LSTM, Linear -> rotation
//! vector), on plain f32 buffers and the crate's gemm kernels, tested against it.
//!
//! - Each causal convolution is one product of overlapping windows of a buffer that holds
//!   its last `kernel - 1` input frames in front of the chunk; the previous layer writes its
//!   output straight behind that context, so nothing is concatenated, and moving the
//!   buffer's last `kernel - 1` rows to its front is the whole state update.
//! - Each LSTM layer's input projection (with `b_ih + b_hh` summed once at build time) is
//!   one product over the chunk; only `h W_hh^T` is sequential, one gemv per step added in
//!   place to the step's precomputed gates, followed by one fused pass over the gates.
//! - Every buffer lives in [`PsmStream`] and is reused from chunk to chunk, so a clip of
//!   any length costs memory proportional to the chunk, not the clip.

use hava_model::ModelConfig;
use hava_model::config::PsmConfig;

use crate::error::{EngineError, Result};
use crate::kernels::{MatRef, add_row_bias, matmul, relu_rows};
use crate::weights::{Conv, Dense, InputNorm, NamedWeights, transpose};

/// Products larger than this many multiply-adds use every rayon thread.
const PARALLEL_MACS: usize = 1 << 22;

#[derive(Debug, Clone)]
struct LstmLayer {
    /// `(in, 4H)`: `W_ih^T`.
    w_ih_t: Vec<f32>,
    /// `(H, 4H)`: `W_hh^T`.
    w_hh_t: Vec<f32>,
    /// `b_ih + b_hh`, `(4H)`.
    bias: Vec<f32>,
    in_dim: usize,
}

/// Stage 2 on plain f32 buffers. Built once per set of weights; one [`PsmStream`] per clip.
#[derive(Debug, Clone)]
pub struct PsmEngine {
    cfg: PsmConfig,
    norm: Option<InputNorm>,
    convs: Vec<Conv>,
    lstm: Vec<LstmLayer>,
    out: Dense,
}

/// The streaming state of one clip (what `hava_model::PsmState` carries: each
/// convolution's last `kernel - 1` input frames and each LSTM layer's `(h, c)`) together
/// with the buffers of a chunk, reused from chunk to chunk.
#[derive(Debug, Clone)]
pub struct PsmStream {
    /// Per convolution: `(kernel - 1 + T, C_in)`, the context rows in front of the chunk.
    conv_in: Vec<Vec<f32>>,
    /// Per LSTM layer: `h` and `c`, `(H)` each.
    h: Vec<Vec<f32>>,
    c: Vec<Vec<f32>>,
    /// `(T, C)`: the last convolution's output, the first LSTM layer's input.
    conv_out: Vec<f32>,
    /// `(T, 4H)`: one layer's gates.
    gates: Vec<f32>,
    /// `(T, H)` each: LSTM layer outputs (ping-pong).
    seq_a: Vec<f32>,
    seq_b: Vec<f32>,
    /// Unused padding scratch of [`Conv::forward`] (the convolutions here are unpadded).
    pad: Vec<f32>,
    /// `(T, M)`: the normalised chunk when there is no convolution to hold it.
    normalized: Vec<f32>,
    frames: usize,
}

impl PsmStream {
    /// Frames processed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Bytes currently held (state and chunk buffers).
    pub fn allocated_bytes(&self) -> usize {
        let vecs = self
            .conv_in
            .iter()
            .chain(&self.h)
            .chain(&self.c)
            .map(Vec::capacity)
            .sum::<usize>();
        4 * (vecs
            + self.conv_out.capacity()
            + self.gates.capacity()
            + self.seq_a.capacity()
            + self.seq_b.capacity()
            + self.pad.capacity()
            + self.normalized.capacity())
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl PsmEngine {
    /// Builds the engine from named weights (hava-model's names: `psm.conv{k}.*`,
    /// `psm.lstm.{weight,bias}_{ih,hh}_l{k}`, `psm.out.*`) for `cfg.psm`'s widths.
    pub fn new(cfg: &ModelConfig, weights: &NamedWeights) -> Result<Self> {
        cfg.validate().map_err(EngineError::Config)?;
        let p = cfg.psm.clone();
        let norm = InputNorm::load(weights, "psm.", p.mels)?;
        let mut convs = Vec::with_capacity(p.conv_layers);
        let mut width = p.mels;
        for k in 0..p.conv_layers {
            convs.push(Conv::load(
                weights,
                &format!("psm.conv{k}"),
                (width, p.conv_channels, p.kernel),
                1,
                0,
            )?);
            width = p.conv_channels;
        }
        let h = p.lstm_hidden;
        let mut lstm = Vec::with_capacity(p.lstm_layers);
        for k in 0..p.lstm_layers {
            let get =
                |what: &str, dims: &[usize]| weights.get(&format!("psm.lstm.{what}_l{k}"), dims);
            let w_ih = get("weight_ih", &[4 * h, width])?;
            let w_hh = get("weight_hh", &[4 * h, h])?;
            let mut bias = get("bias_ih", &[4 * h])?;
            for (b, x) in bias.iter_mut().zip(get("bias_hh", &[4 * h])?) {
                *b += x;
            }
            lstm.push(LstmLayer {
                w_ih_t: transpose(&w_ih, 4 * h, width),
                w_hh_t: transpose(&w_hh, 4 * h, h),
                bias,
                in_dim: width,
            });
            width = h;
        }
        let out = Dense::load(weights, "psm.out", width, 3)?;
        Ok(Self {
            cfg: p,
            norm,
            convs,
            lstm,
            out,
        })
    }

    /// The engine for a training VarMap's current weights.
    pub fn from_varmap(cfg: &ModelConfig, varmap: &candle_nn::VarMap) -> Result<Self> {
        Self::new(cfg, &NamedWeights::from_varmap(varmap))
    }

    /// The engine for a loaded checkpoint's pose-module weights; errors name the file.
    pub fn from_checkpoint(checkpoint: &hava_model::Checkpoint) -> Result<Self> {
        let weights = NamedWeights::new(checkpoint.tensors.clone());
        Self::new(&checkpoint.meta.config, &weights).map_err(|e| e.in_checkpoint(&checkpoint.path))
    }

    pub fn config(&self) -> &PsmConfig {
        &self.cfg
    }

    /// Mel bands per input frame.
    pub fn mels(&self) -> usize {
        self.cfg.mels
    }

    /// Multiply-add FLOPs (2 per multiply-add) per frame.
    pub fn flops_per_frame(&self) -> f64 {
        let conv: usize = self
            .convs
            .iter()
            .map(|c| c.kernel * c.in_dim * c.out_dim)
            .sum();
        let h = self.cfg.lstm_hidden;
        let lstm: usize = self.lstm.iter().map(|l| (l.in_dim + h) * 4 * h).sum();
        2.0 * (conv + lstm + self.out.in_dim * 3) as f64
    }

    /// The state before the first frame of a clip (silence before the start), with empty
    /// chunk buffers.
    pub fn new_stream(&self) -> PsmStream {
        let ctx = self.cfg.kernel - 1;
        let h = self.cfg.lstm_hidden;
        PsmStream {
            conv_in: self
                .convs
                .iter()
                .map(|c| vec![0f32; ctx * c.in_dim])
                .collect(),
            h: self.lstm.iter().map(|_| vec![0f32; h]).collect(),
            c: self.lstm.iter().map(|_| vec![0f32; h]).collect(),
            conv_out: Vec::new(),
            gates: Vec::new(),
            seq_a: Vec::new(),
            seq_b: Vec::new(),
            pad: Vec::new(),
            normalized: Vec::new(),
            frames: 0,
        }
    }

    /// A whole clip at once: `mels (T, M)` -> `(T, 3)` rotation vectors.
    pub fn forward(&self, mels: &[f32]) -> Result<Vec<f32>> {
        let frames = mels.len() / self.cfg.mels;
        let mut out = vec![0f32; frames * 3];
        self.forward_chunk(&mut self.new_stream(), mels, &mut out)?;
        Ok(out)
    }

    /// The next `T` frames of the clip in `stream`: `mels (T, M)` -> `out (T, 3)`, updating
    /// the stream so the following chunk continues where this one ended (chunked output
    /// equals one pass).
    pub fn forward_chunk(
        &self,
        stream: &mut PsmStream,
        mels: &[f32],
        out: &mut [f32],
    ) -> Result<()> {
        let m = self.cfg.mels;
        if !mels.len().is_multiple_of(m) {
            return Err(EngineError::Input(format!(
                "log-mel input holds {} values, not a whole number of {m}-band frames",
                mels.len()
            )));
        }
        let t = mels.len() / m;
        if out.len() != t * 3 {
            return Err(EngineError::Input(format!(
                "pose output holds {} values, {t} frames need {}",
                out.len(),
                t * 3
            )));
        }
        let ctx = self.cfg.kernel - 1;
        let fits = stream.conv_in.len() == self.convs.len()
            && stream.h.len() == self.lstm.len()
            && self
                .convs
                .iter()
                .zip(&stream.conv_in)
                .all(|(conv, buf)| buf.len() == ctx * conv.in_dim)
            && stream
                .h
                .iter()
                .chain(&stream.c)
                .all(|v| v.len() == self.cfg.lstm_hidden);
        if !fits {
            return Err(EngineError::Input(
                "the stream was made by a pose engine of another shape".into(),
            ));
        }
        if let Some(i) = mels.iter().position(|v| !v.is_finite()) {
            return Err(EngineError::Input(format!(
                "log-mel value {i} (frame {}) is not finite",
                stream.frames + i / m
            )));
        }
        if t == 0 {
            return Ok(());
        }
        let PsmStream {
            conv_in,
            h: hs,
            c: cs,
            conv_out,
            gates,
            seq_a,
            seq_b,
            pad,
            normalized,
            frames,
        } = stream;

        // The chunk's input rows: the first convolution's buffer behind its context, or
        // (no convolution) their own buffer when they are normalised.
        let input_rows: &mut [f32] = match conv_in.first_mut() {
            Some(first) => {
                first.resize((ctx + t) * m, 0.0);
                &mut first[ctx * m..]
            }
            None => {
                normalized.resize(t * m, 0.0);
                &mut normalized[..]
            }
        };
        input_rows.copy_from_slice(mels);
        if let Some(norm) = &self.norm {
            norm.apply(input_rows);
        }

        // Convolutions: buffer k holds [context | chunk] of layer k's input.
        for (k, conv) in self.convs.iter().enumerate() {
            let (cur, rest) = conv_in[k..].split_first_mut().expect("one buffer per conv");
            let c_out = conv.out_dim;
            let dst: &mut [f32] = match rest.first_mut() {
                Some(next) => {
                    next.resize((ctx + t) * c_out, 0.0);
                    &mut next[ctx * c_out..]
                }
                None => {
                    conv_out.resize(t * c_out, 0.0);
                    &mut conv_out[..]
                }
            };
            conv.forward(cur, ctx + t, pad, dst);
            relu_rows(dst, t, c_out, c_out);
            // The last `ctx` input rows are the next chunk's context (rows may overlap
            // when the chunk is shorter than the context; copy_within is a memmove).
            let c_in = conv.in_dim;
            cur.copy_within(t * c_in..(t + ctx) * c_in, 0);
            cur.truncate(ctx * c_in);
        }

        // LSTM layers, ping-ponging between two sequence buffers.
        let hd = self.cfg.lstm_hidden;
        let g4 = 4 * hd;
        let first: &[f32] = if self.convs.is_empty() {
            &normalized[..]
        } else {
            conv_out
        };
        for (l, (layer, (h, c))) in self
            .lstm
            .iter()
            .zip(hs.iter_mut().zip(cs.iter_mut()))
            .enumerate()
        {
            let (input, seq): (&[f32], &mut Vec<f32>) = match l {
                0 => (first, &mut *seq_a),
                l if l % 2 == 1 => (&seq_a[..], &mut *seq_b),
                _ => (&seq_b[..], &mut *seq_a),
            };
            gates.resize(t * g4, 0.0);
            let threads = if t * layer.in_dim * g4 > PARALLEL_MACS {
                rayon::current_num_threads()
            } else {
                1
            };
            matmul(
                gates,
                g4,
                MatRef::dense(&input[..t * layer.in_dim], t, layer.in_dim),
                MatRef::dense(&layer.w_ih_t, layer.in_dim, g4),
                false,
                threads,
            );
            add_row_bias(gates, t, g4, &layer.bias);
            seq.resize(t * hd, 0.0);
            for step in 0..t {
                let (done, rest) = seq.split_at_mut(step * hd);
                let h_prev: &[f32] = if step == 0 {
                    h
                } else {
                    &done[(step - 1) * hd..]
                };
                let g = &mut gates[step * g4..(step + 1) * g4];
                // gates += h_{t-1} W_hh^T: a gemv (gemm's m = 1 path).
                matmul(
                    g,
                    g4,
                    MatRef::dense(h_prev, 1, hd),
                    MatRef::dense(&layer.w_hh_t, hd, g4),
                    true,
                    1,
                );
                let h_new = &mut rest[..hd];
                let (gi, g) = g.split_at(hd);
                let (gf, g) = g.split_at(hd);
                let (gg, go) = g.split_at(hd);
                for j in 0..hd {
                    let cell = sigmoid(gf[j]) * c[j] + sigmoid(gi[j]) * gg[j].tanh();
                    c[j] = cell;
                    h_new[j] = sigmoid(go[j]) * cell.tanh();
                }
            }
            h.copy_from_slice(&seq[(t - 1) * hd..t * hd]);
        }
        let last: &[f32] = if self.lstm.len() % 2 == 1 {
            seq_a
        } else {
            seq_b
        };

        // Output layer.
        matmul(
            out,
            3,
            MatRef::dense(&last[..t * self.out.in_dim], t, self.out.in_dim),
            MatRef::dense(&self.out.wt, self.out.in_dim, 3),
            false,
            1,
        );
        add_row_bias(out, t, 3, &self.out.bias);
        *frames += t;
        Ok(())
    }
}
