//! Whisper's encoder and decoder on candle, written from candle-nn pieces so that GELU is
//! Whisper's exact erf form (candle-transformers' Whisper hard-codes the tanh
//! approximation). Forward only: nothing here is trained.

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{LayerNorm, Linear, VarBuilder};

use super::WhisperDims;
use crate::error::Result;

/// Whisper's layer-norm epsilon (PyTorch's default).
const LN_EPS: f64 = 1e-5;

fn layer_norm(d: usize, vb: VarBuilder) -> Result<LayerNorm> {
    Ok(candle_nn::layer_norm(d, LN_EPS, vb)?)
}

fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    Ok(candle_nn::linear(in_dim, out_dim, vb)?)
}

/// Whisper's key projections have no bias (a stored zero bias is accepted too).
fn linear_maybe_bias(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    if vb.contains_tensor("bias") {
        linear(in_dim, out_dim, vb)
    } else {
        Ok(candle_nn::linear_no_bias(in_dim, out_dim, vb)?)
    }
}

/// Multi-head attention with separate query/key/value/out projections.
#[derive(Debug, Clone)]
struct Attention {
    query: Linear,
    key: Linear,
    value: Linear,
    out: Linear,
    heads: usize,
}

impl Attention {
    fn new(d: usize, heads: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            query: linear(d, d, vb.pp("query"))?,
            key: linear_maybe_bias(d, d, vb.pp("key"))?,
            value: linear(d, d, vb.pp("value"))?,
            out: linear(d, d, vb.pp("out"))?,
            heads,
        })
    }

    /// `(B, T, D)` -> `(B, H, T, D/H)`.
    fn split_heads(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, d) = x.dims3()?;
        Ok(x.reshape((b, t, self.heads, d / self.heads))?
            .transpose(1, 2)?
            .contiguous()?)
    }

    /// Keys and values of `source`, split into heads.
    fn keys_values(&self, source: &Tensor) -> Result<(Tensor, Tensor)> {
        Ok((
            self.split_heads(&self.key.forward(source)?)?,
            self.split_heads(&self.value.forward(source)?)?,
        ))
    }

    fn attend(
        &self,
        x: &Tensor,
        keys: &Tensor,
        values: &Tensor,
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let (b, t, d) = x.dims3()?;
        let q = self.split_heads(&self.query.forward(x)?)?;
        let scale = 1.0 / ((d / self.heads) as f64).sqrt();
        let mut scores = (q.matmul(&keys.t()?.contiguous()?)? * scale)?;
        if let Some(mask) = mask {
            scores = scores.broadcast_add(mask)?;
        }
        let weights = candle_nn::ops::softmax_last_dim(&scores)?;
        let mixed = weights
            .matmul(values)?
            .transpose(1, 2)?
            .reshape((b, t, d))?;
        Ok(self.out.forward(&mixed)?)
    }

    fn self_attend(&self, x: &Tensor, mask: Option<&Tensor>) -> Result<Tensor> {
        let (k, v) = self.keys_values(x)?;
        self.attend(x, &k, &v, mask)
    }
}

#[derive(Debug, Clone)]
struct Mlp {
    fc1: Linear,
    fc2: Linear,
}

impl Mlp {
    fn new(d: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            fc1: linear(d, 4 * d, vb.pp("0"))?,
            fc2: linear(4 * d, d, vb.pp("2"))?,
        })
    }
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.fc2.forward(&self.fc1.forward(x)?.gelu_erf()?)?)
    }
}

/// One pre-LN residual block; decoder blocks also cross-attend to the audio.
#[derive(Debug, Clone)]
struct Block {
    attn_ln: LayerNorm,
    attn: Attention,
    cross: Option<(LayerNorm, Attention)>,
    mlp_ln: LayerNorm,
    mlp: Mlp,
}

impl Block {
    fn new(d: usize, heads: usize, cross: bool, vb: VarBuilder) -> Result<Self> {
        let cross = if cross {
            Some((
                layer_norm(d, vb.pp("cross_attn_ln"))?,
                Attention::new(d, heads, vb.pp("cross_attn"))?,
            ))
        } else {
            None
        };
        Ok(Self {
            attn_ln: layer_norm(d, vb.pp("attn_ln"))?,
            attn: Attention::new(d, heads, vb.pp("attn"))?,
            cross,
            mlp_ln: layer_norm(d, vb.pp("mlp_ln"))?,
            mlp: Mlp::new(d, vb.pp("mlp"))?,
        })
    }

    fn forward(
        &self,
        x: &Tensor,
        audio_kv: Option<&(Tensor, Tensor)>,
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let mut x = (x + self.attn.self_attend(&self.attn_ln.forward(x)?, mask)?)?;
        if let (Some((ln, cross)), Some((k, v))) = (&self.cross, audio_kv) {
            x = (&x + cross.attend(&ln.forward(&x)?, k, v, None)?)?;
        }
        Ok((&x + self.mlp.forward(&self.mlp_ln.forward(&x)?)?)?)
    }
}

/// The audio encoder: two convolutions (the second halves the frame rate to 50 fps), sinusoidal
/// positions, pre-LN transformer blocks, final layer norm.
#[derive(Debug, Clone)]
pub struct Encoder {
    conv1: (Tensor, Tensor),
    conv2: (Tensor, Tensor),
    positions: Tensor,
    blocks: Vec<Block>,
    ln_post: LayerNorm,
    dims: WhisperDims,
}

impl Encoder {
    fn new(dims: &WhisperDims, vb: VarBuilder) -> Result<Self> {
        let d = dims.n_audio_state;
        let conv = |name: &str, inputs: usize| -> Result<(Tensor, Tensor)> {
            let vb = vb.pp(name);
            Ok((
                vb.get((d, inputs, 3), "weight")?,
                vb.get(d, "bias")?.reshape((1, d, 1))?,
            ))
        };
        Ok(Self {
            conv1: conv("conv1", dims.n_mels)?,
            conv2: conv("conv2", d)?,
            positions: vb.get((dims.n_audio_ctx, d), "positional_embedding")?,
            blocks: (0..dims.n_audio_layer)
                .map(|i| Block::new(d, dims.n_audio_head, false, vb.pp(format!("blocks.{i}"))))
                .collect::<Result<_>>()?,
            ln_post: layer_norm(d, vb.pp("ln_post"))?,
            dims: dims.clone(),
        })
    }

    /// Log-mel `(B, n_mels, 2 T)` -> encoder states `(B, T, n_audio_state)`, `T <= n_audio_ctx`.
    pub fn forward(&self, mel: &Tensor) -> Result<Tensor> {
        let x = mel
            .conv1d(&self.conv1.0, 1, 1, 1, 1)?
            .broadcast_add(&self.conv1.1)?
            .gelu_erf()?;
        let x = x
            .conv1d(&self.conv2.0, 1, 2, 1, 1)?
            .broadcast_add(&self.conv2.1)?
            .gelu_erf()?;
        let x = x.transpose(1, 2)?;
        let t = x.dim(1)?;
        if t > self.dims.n_audio_ctx {
            return Err(crate::Error::Input(format!(
                "encoder input of {t} frames exceeds the model's {} positions",
                self.dims.n_audio_ctx
            )));
        }
        let mut x = x.broadcast_add(&self.positions.narrow(0, 0, t)?)?;
        for block in &self.blocks {
            x = block.forward(&x, None, None)?;
        }
        Ok(self.ln_post.forward(&x)?)
    }
}

/// The text decoder (used for the transcription check, not for features).
#[derive(Debug, Clone)]
pub struct Decoder {
    token_embedding: Tensor,
    positions: Tensor,
    blocks: Vec<Block>,
    ln: LayerNorm,
}

/// Cross-attention keys and values of one audio segment, one pair per decoder block.
#[derive(Debug, Clone)]
pub struct AudioContext(Vec<(Tensor, Tensor)>);

impl Decoder {
    fn new(dims: &WhisperDims, vb: VarBuilder) -> Result<Self> {
        let d = dims.n_text_state;
        Ok(Self {
            token_embedding: vb.get((dims.n_vocab, d), "token_embedding.weight")?,
            positions: vb.get((dims.n_text_ctx, d), "positional_embedding")?,
            blocks: (0..dims.n_text_layer)
                .map(|i| Block::new(d, dims.n_text_head, true, vb.pp(format!("blocks.{i}"))))
                .collect::<Result<_>>()?,
            ln: layer_norm(d, vb.pp("ln"))?,
        })
    }

    /// Precomputes every block's cross-attention keys/values of encoder states `(1, T, D)`.
    pub fn audio_context(&self, audio: &Tensor) -> Result<AudioContext> {
        Ok(AudioContext(
            self.blocks
                .iter()
                .map(|b| {
                    b.cross
                        .as_ref()
                        .expect("decoder blocks cross-attend")
                        .1
                        .keys_values(audio)
                })
                .collect::<Result<_>>()?,
        ))
    }

    /// Logits `(n_vocab,)` of the token after `tokens` (the whole prefix is re-run: the
    /// check decodes short sentences, so no key/value cache).
    pub fn next_logits(&self, tokens: &[u32], audio: &AudioContext) -> Result<Tensor> {
        let n = tokens.len();
        let device = self.token_embedding.device();
        let ids = Tensor::new(tokens, device)?;
        let x = self.token_embedding.index_select(&ids, 0)?;
        let mut x = (x + self.positions.narrow(0, 0, n)?)?.unsqueeze(0)?;
        let mask = causal_mask(n, device)?;
        for (block, kv) in self.blocks.iter().zip(&audio.0) {
            x = block.forward(&x, Some(kv), Some(&mask))?;
        }
        let last = self.ln.forward(&x)?.squeeze(0)?.narrow(0, n - 1, 1)?;
        Ok(last.matmul(&self.token_embedding.t()?)?.squeeze(0)?)
    }
}

fn causal_mask(n: usize, device: &Device) -> Result<Tensor> {
    let values: Vec<f32> = (0..n)
        .flat_map(|i| (0..n).map(move |j| if j > i { f32::NEG_INFINITY } else { 0.0 }))
        .collect();
    Ok(Tensor::from_vec(values, (n, n), device)?)
}

/// Encoder and decoder built from one set of weights.
#[derive(Debug, Clone)]
pub struct WhisperNet {
    pub encoder: Encoder,
    pub decoder: Decoder,
}

impl WhisperNet {
    /// Builds the network from OpenAI-named weights (any float dtype; computed in f32).
    pub fn new(dims: &WhisperDims, vb: VarBuilder) -> Result<Self> {
        debug_assert_eq!(vb.dtype(), DType::F32);
        Ok(Self {
            encoder: Encoder::new(dims, vb.pp("encoder"))?,
            decoder: Decoder::new(dims, vb.pp("decoder"))?,
        })
    }
}
