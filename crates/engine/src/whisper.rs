//! The dedicated CPU path of the Whisper base encoder: the same maths as hava-features'
//! candle `Encoder` (two GELU convolutions, positions, pre-LN blocks, final layer norm) on
//! plain f32 buffers and the crate's gemm kernels, tested against it.
//!
//! - Each convolution is one product of overlapping windows of a zero-bordered buffer (the
//!   stride-2 one steps two rows per output row), so nothing is unfolded by copying.
//! - Query, key and value come from one product with `[Wq/sqrt(dh) | Wk | Wv]`; keys are
//!   transposed once per layer so each head's scores are a plain product.
//! - Attention runs per head on blocks of query rows: a block's scores stay in cache and
//!   the memory is `heads x block x T`, not `heads x T x T`. The softmax subtracts the row
//!   maximum and divides after the value product (`rows x dh` instead of `rows x T`).
//! - Both residual products accumulate straight into the residual stream.
//! - exp and erf are branch-free polynomials (error ~1e-7, tested against libm) whose loops
//!   are compiled for AVX-512 and AVX2 as well and chosen at run time.
//! - Every buffer lives in a [`WhisperWorkspace`] reused from window to window.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock, TryLockError};

use candle_core::Device;
use hava_audio::FrameMatrix;
use hava_features::SpeechFeatures;
use hava_features::backends::{Cached, WhisperBase};
use hava_features::whisper::{self as fw, StitchConfig, WhisperDims, WindowEncoder};
use rayon::prelude::*;

use crate::error::{EngineError, Result};
use crate::kernels::{MatRef, add_row_bias, matmul};
use crate::weights::{Conv, Dense, NamedWeights, transpose};

/// Whisper's layer-norm epsilon (PyTorch's default).
const LN_EPS: f32 = 1e-5;
/// Products larger than this many multiply-adds use every rayon thread.
const PARALLEL_MACS: usize = 1 << 22;
/// Query rows per attention block: 128 x 1500 scores are 750 KiB, within L2; smaller
/// blocks make the k = 64 score products less efficient.
const ATTENTION_ROWS: usize = 128;
/// Rows per rayon task of the element-wise passes.
const ROWS_PER_TASK: usize = 32;

/// A layer norm's scale and shift.
#[derive(Debug, Clone)]
struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

impl Norm {
    fn load(w: &NamedWeights, prefix: &str, d: usize) -> Result<Self> {
        Ok(Self {
            gamma: w.get(&format!("{prefix}.weight"), &[d])?,
            beta: w.get(&format!("{prefix}.bias"), &[d])?,
        })
    }

    /// `dst` rows = the layer norm of `src` rows (`d` wide), over both cores.
    fn apply(&self, src: &[f32], dst: &mut [f32]) {
        let d = self.gamma.len();
        dst.par_chunks_mut(d * ROWS_PER_TASK)
            .zip(src.par_chunks(d * ROWS_PER_TASK))
            .for_each(|(dst, src)| {
                simd::run(
                    #[inline(always)]
                    || {
                        for (y, x) in dst.chunks_exact_mut(d).zip(src.chunks_exact(d)) {
                            layer_norm_row(x, y, &self.gamma, &self.beta);
                        }
                    },
                )
            });
    }
}

/// One pre-LN block.
#[derive(Debug, Clone)]
struct Block {
    attn_ln: Norm,
    /// `(d, 3d)`: `[Wq^T / sqrt(dh) | Wk^T | Wv^T]`.
    qkv_w: Vec<f32>,
    /// `[bq / sqrt(dh) | bk | bv]` (Whisper has no key bias: zeros then).
    qkv_b: Vec<f32>,
    out: Dense,
    mlp_ln: Norm,
    fc1: Dense,
    fc2: Dense,
}

/// The buffers of one window, reused from window to window (sizes for `T` frames).
#[derive(Debug, Default)]
pub struct WhisperWorkspace {
    /// `(2T + 2, n_mels)`: the log-mel between zero rows (the first convolution's padding).
    mel: Vec<f32>,
    /// `(2T + 2, d)`: the first convolution's output between zero rows.
    conv1: Vec<f32>,
    /// `(T, d)`: the residual stream.
    x: Vec<f32>,
    /// `(T, d)`: layer-norm output, then the heads' mixed values.
    h: Vec<f32>,
    /// `(T, 3d)`.
    qkv: Vec<f32>,
    /// `(d, T)`: keys transposed, head after head.
    kt: Vec<f32>,
    /// `(heads, T, dh)`: attention output, head-major.
    heads: Vec<f32>,
    /// `(heads, ATTENTION_ROWS, T)`: one score block per head.
    scores: Vec<f32>,
    /// `(T, 4d)`: the MLP's hidden layer.
    hidden: Vec<f32>,
}

impl WhisperWorkspace {
    /// Bytes currently held.
    pub fn allocated_bytes(&self) -> usize {
        4 * [
            &self.mel,
            &self.conv1,
            &self.x,
            &self.h,
            &self.qkv,
            &self.kt,
            &self.heads,
            &self.scores,
            &self.hidden,
        ]
        .iter()
        .map(|v| v.capacity())
        .sum::<usize>()
    }
}

/// Whisper's audio encoder on plain f32 buffers. Built once per set of weights; safe to
/// share between threads (a second concurrent caller gets a fresh workspace).
#[derive(Debug)]
pub struct WhisperEncoderEngine {
    dims: WhisperDims,
    conv1: Conv,
    conv2: Conv,
    /// `(n_audio_ctx, d)`.
    positions: Vec<f32>,
    blocks: Vec<Block>,
    ln_post: Norm,
    workspace: Mutex<WhisperWorkspace>,
}

/// Threads for a product of `macs` multiply-adds.
fn threads_for(macs: usize) -> usize {
    if macs > PARALLEL_MACS {
        rayon::current_num_threads()
    } else {
        1
    }
}

impl WhisperEncoderEngine {
    /// Builds the encoder from named tensors with OpenAI's names (`encoder.conv1.weight`,
    /// `encoder.blocks.0.attn.query.weight`, ...; any float dtype) for `dims`.
    pub fn new(dims: &WhisperDims, w: &NamedWeights) -> Result<Self> {
        dims.validate().map_err(EngineError::Config)?;
        let d = dims.n_audio_state;
        let dh = d / dims.n_audio_head;
        let scale = (1.0 / (dh as f64).sqrt()) as f32;
        // The blocks are converted in parallel (the f16 reads and transposes of one block
        // are independent of the others'): loading is on the path to every clip's first
        // frame.
        let block = |i: usize| -> Result<Block> {
            let p = format!("encoder.blocks.{i}");
            let get = |name: &str, shape: &[usize]| w.get(&format!("{p}.{name}"), shape);
            let mut qkv_w = vec![0f32; d * 3 * d];
            let mut qkv_b = vec![0f32; 3 * d];
            for (part, name) in ["query", "key", "value"].iter().enumerate() {
                // (out, in) -> (in, out), then each input's row into its third of `qkv_w`.
                let weight_t = transpose(&get(&format!("attn.{name}.weight"), &[d, d])?, d, d);
                let bias_name = format!("{p}.attn.{name}.bias");
                // Whisper's key has no bias; a stored (zero) one is used like candle's.
                let bias = if *name != "key" || w.contains(&bias_name) {
                    w.get(&bias_name, &[d])?
                } else {
                    vec![0f32; d]
                };
                let s = if part == 0 { scale } else { 1.0 };
                for (k, row) in weight_t.chunks_exact(d).enumerate() {
                    let out = &mut qkv_w[k * 3 * d + part * d..][..d];
                    for (o, &v) in out.iter_mut().zip(row) {
                        *o = v * s;
                    }
                }
                for (o, &b) in qkv_b[part * d..][..d].iter_mut().zip(&bias) {
                    *o = b * s;
                }
            }
            Ok(Block {
                attn_ln: Norm::load(w, &format!("{p}.attn_ln"), d)?,
                qkv_w,
                qkv_b,
                out: Dense::load(w, &format!("{p}.attn.out"), d, d)?,
                mlp_ln: Norm::load(w, &format!("{p}.mlp_ln"), d)?,
                fc1: Dense::load(w, &format!("{p}.mlp.0"), d, 4 * d)?,
                fc2: Dense::load(w, &format!("{p}.mlp.2"), 4 * d, d)?,
            })
        };
        let (blocks, convs) = rayon::join(
            || {
                (0..dims.n_audio_layer)
                    .into_par_iter()
                    .map(block)
                    .collect::<Result<Vec<Block>>>()
            },
            || -> Result<_> {
                Ok((
                    Conv::load(w, "encoder.conv1", (dims.n_mels, d, 3), 1, 1)?,
                    Conv::load(w, "encoder.conv2", (d, d, 3), 2, 1)?,
                    w.get("encoder.positional_embedding", &[dims.n_audio_ctx, d])?,
                ))
            },
        );
        // The convolutions' errors first, as when they loaded first.
        let (conv1, conv2, positions) = convs?;
        let blocks = blocks?;
        Ok(Self {
            dims: dims.clone(),
            conv1,
            conv2,
            positions,
            blocks,
            ln_post: Norm::load(w, "encoder.ln_post", d)?,
            workspace: Mutex::new(WhisperWorkspace::default()),
        })
    }

    /// The encoder of a model folder as `hava setup` writes it (`model.safetensors` with
    /// its dims in the metadata), the one `hava_features::whisper::WhisperModel::load`
    /// reads. Only the encoder's tensors are converted.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(fw::WEIGHTS_FILE);
        if !path.is_file() {
            return Err(hava_features::Error::WeightsMissing {
                dir: dir.to_path_buf(),
            }
            .into());
        }
        let io_error = |what: &'static str| {
            let path = path.clone();
            move |err| EngineError::Io { path, what, err }
        };
        let file = std::fs::File::open(&path).map_err(io_error("cannot read weights"))?;
        // Mapped, not read: only the encoder's pages (under half of the file: the decoder
        // and its token embedding are never used here) are brought in, once.
        // SAFETY: the map is read-only and lives only while this function does; a file
        // changed underneath it while loading is the user's doing, as with any reader.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io_error("cannot map weights"))?;
        let bytes: &[u8] = &map;
        let dims = fw::dims_from_safetensors(bytes, &path)?;
        let bad = |message: String| {
            EngineError::Features(hava_features::Error::ModelFile {
                path: path.clone(),
                message,
            })
        };
        let tensors_file = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let mut tensors = HashMap::new();
        for (name, view) in tensors_file.tensors() {
            if name.starts_with("encoder.") {
                let t = candle_core::safetensors::Load::load(&view, &Device::Cpu)
                    .map_err(|e| bad(format!("tensor '{name}': {e}")))?;
                tensors.insert(name, t);
            }
        }
        Self::new(&dims, &NamedWeights::new(tensors)).map_err(|e| match e {
            EngineError::Weights(m) | EngineError::Config(m) => bad(m),
            other => other,
        })
    }

    /// The model's dimensions.
    pub fn dims(&self) -> &WhisperDims {
        &self.dims
    }

    /// Multiply-add FLOPs (2 per multiply-add) of one window of `window_frames` frames.
    pub fn flops_per_window(&self, window_frames: usize) -> f64 {
        let (t, d, m) = (window_frames, self.dims.n_audio_state, self.dims.n_mels);
        let convs = 2 * t * 3 * m * d + t * 3 * d * d;
        let block = t * d * 3 * d + 2 * t * t * d + t * d * d + 2 * t * d * 4 * d;
        2.0 * (convs + self.dims.n_audio_layer * block) as f64
    }

    /// Encoder states of one window of 16 kHz audio, exactly as
    /// `WhisperModel::encode_window` defines them (zero-padded to `window_frames` encoder
    /// frames; the whole padded window's states, `window_frames x n_audio_state`).
    pub fn encode_window(&self, samples_16k: &[f32], window_frames: usize) -> Result<FrameMatrix> {
        match self.workspace.try_lock() {
            Ok(mut ws) => self.encode_window_with(&mut ws, samples_16k, window_frames),
            // The buffers are resized and overwritten before use, so a panic elsewhere
            // cannot leave them in a state that matters.
            Err(TryLockError::Poisoned(p)) => {
                self.encode_window_with(&mut p.into_inner(), samples_16k, window_frames)
            }
            Err(TryLockError::WouldBlock) => self.encode_window_with(
                &mut WhisperWorkspace::default(),
                samples_16k,
                window_frames,
            ),
        }
    }

    /// [`WhisperEncoderEngine::encode_window`] with the caller's buffers.
    pub fn encode_window_with(
        &self,
        ws: &mut WhisperWorkspace,
        samples_16k: &[f32],
        window_frames: usize,
    ) -> Result<FrameMatrix> {
        let mel = fw::window_log_mel(&self.dims, samples_16k, window_frames)?;
        let mut out = Vec::new();
        let t = self.forward_mel(ws, mel.as_slice(), mel.frames(), &mut out)?;
        FrameMatrix::from_vec(t, self.dims.n_audio_state, out)
            .map_err(|e| hava_features::Error::Audio(e).into())
    }

    /// Log-mel `(frames, n_mels)` (frame-major, as `whisper_log_mel` gives it) -> states
    /// `(T, d)` into `out`, `T = ceil(frames / 2)`; returns `T`.
    pub fn forward_mel(
        &self,
        ws: &mut WhisperWorkspace,
        mel: &[f32],
        frames: usize,
        out: &mut Vec<f32>,
    ) -> Result<usize> {
        let (m, d) = (self.dims.n_mels, self.dims.n_audio_state);
        if frames == 0 || mel.len() != frames * m {
            return Err(EngineError::Input(format!(
                "log-mel input holds {} values, expected {frames} frames of {m} bands",
                mel.len()
            )));
        }
        let t = (frames - 1) / 2 + 1;
        if t > self.dims.n_audio_ctx {
            return Err(EngineError::Input(format!(
                "encoder input of {t} frames exceeds the model's {} positions",
                self.dims.n_audio_ctx
            )));
        }
        if let Some(i) = mel.iter().position(|v| !v.is_finite()) {
            return Err(EngineError::Input(format!(
                "log-mel value {i} (frame {}) is not finite",
                i / m
            )));
        }

        // conv1 (stride 1, padding 1) over [0 | mel | 0]; its output lands between the zero
        // rows conv2's padding needs.
        ws.mel.clear();
        ws.mel.resize((frames + 2) * m, 0.0);
        ws.mel[m..(frames + 1) * m].copy_from_slice(mel);
        ws.conv1.clear();
        ws.conv1.resize((frames + 2) * d, 0.0);
        let c1 = &mut ws.conv1[d..(frames + 1) * d];
        matmul(
            c1,
            d,
            MatRef::strided(&ws.mel, frames, 3 * m, m),
            MatRef::dense(&self.conv1.w, 3 * m, d),
            false,
            threads_for(frames * 3 * m * d),
        );
        bias_gelu_rows(c1, &self.conv1.bias);

        // conv2 (stride 2, padding 1): window t starts at padded row 2t.
        ws.x.resize(t * d, 0.0);
        matmul(
            &mut ws.x,
            d,
            MatRef::strided(&ws.conv1, t, 3 * d, 2 * d),
            MatRef::dense(&self.conv2.w, 3 * d, d),
            false,
            threads_for(t * 3 * d * d),
        );
        bias_gelu_rows(&mut ws.x, &self.conv2.bias);
        for (x, p) in ws.x.iter_mut().zip(&self.positions[..t * d]) {
            *x += p;
        }

        for block in &self.blocks {
            self.block_forward(block, ws, t);
        }
        out.clear();
        out.resize(t * d, 0.0);
        self.ln_post.apply(&ws.x, out);
        Ok(t)
    }

    fn block_forward(&self, b: &Block, ws: &mut WhisperWorkspace, t: usize) {
        let d = self.dims.n_audio_state;
        let heads = self.dims.n_audio_head;
        let dh = d / heads;
        ws.h.resize(t * d, 0.0);
        ws.qkv.resize(t * 3 * d, 0.0);
        ws.kt.resize(d * t, 0.0);
        ws.heads.resize(t * d, 0.0);
        let block_rows = ATTENTION_ROWS.min(t);
        ws.scores.resize(heads * block_rows * t, 0.0);
        ws.hidden.resize(t * 4 * d, 0.0);

        // Attention: x += out(attend(ln(x))) + b_out.
        b.attn_ln.apply(&ws.x, &mut ws.h);
        matmul(
            &mut ws.qkv,
            3 * d,
            MatRef::dense(&ws.h, t, d),
            MatRef::dense(&b.qkv_w, d, 3 * d),
            false,
            threads_for(t * d * 3 * d),
        );
        ws.qkv
            .par_chunks_mut(3 * d * ROWS_PER_TASK)
            .for_each(|rows| add_row_bias(rows, rows.len() / (3 * d), 3 * d, &b.qkv_b));
        transpose_keys(&ws.qkv, &mut ws.kt, t, d);
        attention(&ws.qkv, &ws.kt, &mut ws.heads, &mut ws.scores, t, d, dh);
        // Heads back to (T, d) rows.
        ws.h.par_chunks_mut(d * ROWS_PER_TASK)
            .enumerate()
            .for_each(|(task, rows)| {
                for (i, row) in rows.chunks_exact_mut(d).enumerate() {
                    let r = task * ROWS_PER_TASK + i;
                    for (hh, part) in row.chunks_exact_mut(dh).enumerate() {
                        let src = (hh * t + r) * dh;
                        part.copy_from_slice(&ws.heads[src..src + dh]);
                    }
                }
            });
        matmul(
            &mut ws.x,
            d,
            MatRef::dense(&ws.h, t, d),
            MatRef::dense(&b.out.wt, d, d),
            true,
            threads_for(t * d * d),
        );
        add_row_bias(&mut ws.x, t, d, &b.out.bias);

        // MLP: x += fc2(gelu(fc1(ln(x)))).
        b.mlp_ln.apply(&ws.x, &mut ws.h);
        matmul(
            &mut ws.hidden,
            4 * d,
            MatRef::dense(&ws.h, t, d),
            MatRef::dense(&b.fc1.wt, d, 4 * d),
            false,
            threads_for(t * d * 4 * d),
        );
        bias_gelu_rows(&mut ws.hidden, &b.fc1.bias);
        matmul(
            &mut ws.x,
            d,
            MatRef::dense(&ws.hidden, t, 4 * d),
            MatRef::dense(&b.fc2.wt, 4 * d, d),
            true,
            threads_for(t * 4 * d * d),
        );
        add_row_bias(&mut ws.x, t, d, &b.fc2.bias);
    }
}

/// `kt (d, T)` = the key columns of `qkv (T, 3d)`, transposed in tiles.
fn transpose_keys(qkv: &[f32], kt: &mut [f32], t: usize, d: usize) {
    const TILE: usize = 32;
    kt.par_chunks_mut(TILE * t)
        .enumerate()
        .for_each(|(tile, rows)| {
            let c0 = tile * TILE;
            let cols = rows.len() / t;
            for r0 in (0..t).step_by(TILE) {
                for r in r0..(r0 + TILE).min(t) {
                    let src = &qkv[r * 3 * d + d + c0..r * 3 * d + d + c0 + cols];
                    for (c, &v) in src.iter().enumerate() {
                        rows[c * t + r] = v;
                    }
                }
            }
        });
}

/// Softmax attention of every head, in blocks of query rows, into `heads (H, T, dh)`.
/// The query columns are pre-scaled by `1 / sqrt(dh)`.
fn attention(
    qkv: &[f32],
    kt: &[f32],
    heads: &mut [f32],
    scores: &mut [f32],
    t: usize,
    d: usize,
    dh: usize,
) {
    let block_rows = ATTENTION_ROWS.min(t);
    heads
        .par_chunks_mut(t * dh)
        .zip(scores.par_chunks_mut(block_rows * t))
        .enumerate()
        .for_each(|(hh, (out, scores))| {
            let keys = MatRef::dense(&kt[hh * dh * t..(hh + 1) * dh * t], dh, t);
            let values = MatRef::strided(&qkv[2 * d + hh * dh..], t, dh, 3 * d);
            let mut inv_sums = [0f32; ATTENTION_ROWS];
            for r0 in (0..t).step_by(block_rows) {
                let rows = block_rows.min(t - r0);
                let queries = MatRef::strided(&qkv[r0 * 3 * d + hh * dh..], rows, dh, 3 * d);
                let s = &mut scores[..rows * t];
                matmul(s, t, queries, keys, false, 1);
                simd::run(
                    #[inline(always)]
                    || {
                        for (row, inv) in s.chunks_exact_mut(t).zip(&mut inv_sums) {
                            *inv = softmax_unnormalized(row);
                        }
                    },
                );
                let o = &mut out[r0 * dh..(r0 + rows) * dh];
                matmul(o, dh, MatRef::dense(s, rows, t), values, false, 1);
                for (row, &inv) in o.chunks_exact_mut(dh).zip(&inv_sums) {
                    for v in row {
                        *v *= inv;
                    }
                }
            }
        });
}

/// In place `gelu(x + bias)` on rows `bias.len()` wide, over both cores.
fn bias_gelu_rows(rows: &mut [f32], bias: &[f32]) {
    let w = bias.len();
    rows.par_chunks_mut(w * ROWS_PER_TASK).for_each(|chunk| {
        simd::run(
            #[inline(always)]
            || {
                for row in chunk.chunks_exact_mut(w) {
                    for (v, b) in row.iter_mut().zip(bias) {
                        *v = gelu_f32(*v + b);
                    }
                }
            },
        )
    });
}

/// `exp(x)` for f32, branch-free: `2^n * p(r)` with `x = n ln 2 + r`, `|r| <= ln 2 / 2`
/// (Cephes' `expf` polynomial; about 1 ulp). Inputs are clamped to [-87, 88], so below -87
/// it gives exp(-87) ~ 1.6e-38, not 0: only softmax uses it, where that is far below the
/// row sum's rounding.
#[inline(always)]
// The published constants, verbatim, so they can be checked against their source.
#[allow(clippy::excessive_precision)]
pub fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_375;
    const LN2_LO: f32 = -2.12194440e-4;
    // 1.5 * 2^23: adding it rounds to an integer held in the low mantissa bits.
    const MAGIC: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let shifted = x * LOG2E + MAGIC;
    let n = shifted - MAGIC;
    let r = x - n * LN2_HI - n * LN2_LO;
    let mut p = 1.9875691500e-4_f32;
    p = p * r + 1.3981999507e-3;
    p = p * r + 8.3334519073e-3;
    p = p * r + 4.1665795894e-2;
    p = p * r + 1.6666665459e-1;
    p = p * r + 5.0000001201e-1;
    let y = p * r * r + r + 1.0;
    // 2^n from n's bits: the mantissa of `shifted` holds n + 0x40_0000.
    let exponent = (shifted.to_bits() as i32 - 0x4B40_0000 + 127) as u32;
    y * f32::from_bits(exponent << 23)
}

/// `erf(x)` for f32, branch-free: the rational approximation Eigen and XLA use (odd degree
/// 13 over even degree 8 on `[-4, 4]`, where f32's erf reaches 1); error about 1e-7.
#[inline(always)]
// The published constants, verbatim, so they can be checked against their source.
#[allow(clippy::excessive_precision)]
pub fn erf_f32(x: f32) -> f32 {
    let x = x.clamp(-4.0, 4.0);
    let x2 = x * x;
    let mut p = -2.72614225801306e-10_f32;
    p = p * x2 + 2.77068142495902e-08;
    p = p * x2 + -2.10102402082508e-06;
    p = p * x2 + -5.69250639462346e-05;
    p = p * x2 + -7.34990630326855e-04;
    p = p * x2 + -2.95459980854025e-03;
    p = p * x2 + -1.60960333262415e-02;
    let mut q = -1.45660718464996e-05_f32;
    q = q * x2 + -2.13374055278905e-04;
    q = q * x2 + -1.68282697438203e-03;
    q = q * x2 + -7.37332916720468e-03;
    q = q * x2 + -1.42647390514189e-02;
    x * p / q
}

/// Whisper's exact (erf) GELU.
#[inline(always)]
pub fn gelu_f32(x: f32) -> f32 {
    0.5 * x * (1.0 + erf_f32(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// Runs `f` compiled for the best instruction set the CPU has (AVX-512, AVX2, baseline),
/// found at run time. `f` must be inlined into the wrappers for this to matter, so the
/// bodies it calls are `#[inline(always)]`. Plain multiplies and adds only (no fused ones),
/// so every version gives the same bits.
mod simd {
    #[inline(always)]
    pub fn run<R>(f: impl FnOnce() -> R) -> R {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F, checked just above.
                return unsafe { avx512(f) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { avx2(f) };
            }
        }
        f()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512<R>(f: impl FnOnce() -> R) -> R {
        f()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2<R>(f: impl FnOnce() -> R) -> R {
        f()
    }
}

/// Sum in 16 lanes: a strict left-to-right sum would not vectorise.
#[inline(always)]
fn lane_sum(v: &[f32]) -> f32 {
    let mut lanes = [0f32; 16];
    let mut chunks = v.chunks_exact(16);
    for c in &mut chunks {
        for (l, x) in lanes.iter_mut().zip(c) {
            *l += x;
        }
    }
    lanes.iter().sum::<f32>() + chunks.remainder().iter().sum::<f32>()
}

/// Maximum in 16 lanes (a comparison, not `f32::max`, so it vectorises).
#[inline(always)]
fn lane_max(v: &[f32]) -> f32 {
    let max = |a: f32, b: f32| if b > a { b } else { a };
    let mut lanes = [f32::NEG_INFINITY; 16];
    let mut chunks = v.chunks_exact(16);
    for c in &mut chunks {
        for (l, &x) in lanes.iter_mut().zip(c) {
            *l = max(*l, x);
        }
    }
    let tail = chunks
        .remainder()
        .iter()
        .fold(f32::NEG_INFINITY, |a, &b| max(a, b));
    lanes.iter().fold(tail, |a, &b| max(a, b))
}

/// `row = exp(row - max(row))` in place; returns `1 / sum(row)`.
#[inline(always)]
fn softmax_unnormalized(row: &mut [f32]) -> f32 {
    let shift = lane_max(row);
    for v in row.iter_mut() {
        *v = exp_f32(*v - shift);
    }
    1.0 / lane_sum(row)
}

/// `y = layer_norm(x) * gamma + beta` for one row.
#[inline(always)]
fn layer_norm_row(x: &[f32], y: &mut [f32], gamma: &[f32], beta: &[f32]) {
    let d = x.len() as f32;
    let mean = lane_sum(x) / d;
    for (y, &x) in y.iter_mut().zip(x) {
        *y = (x - mean) * (x - mean);
    }
    let rstd = 1.0 / (lane_sum(y) / d + LN_EPS).sqrt();
    for (((y, &x), &g), &b) in y.iter_mut().zip(x).zip(gamma).zip(beta) {
        *y = (x - mean) * rstd * g + b;
    }
}

/// An engine error as the feature crate's (what [`SpeechFeatures`] returns).
fn to_features_error(e: EngineError) -> hava_features::Error {
    match e {
        EngineError::Features(e) => e,
        EngineError::Input(m) => hava_features::Error::Input(m),
        EngineError::Candle(e) => hava_features::Error::Tensor(e),
        other => hava_features::Error::Input(other.to_string()),
    }
}

impl WindowEncoder for WhisperEncoderEngine {
    fn dims(&self) -> &WhisperDims {
        &self.dims
    }
    fn encode_window(
        &self,
        samples_16k: &[f32],
        window_frames: usize,
    ) -> hava_features::Result<FrameMatrix> {
        WhisperEncoderEngine::encode_window(self, samples_16k, window_frames)
            .map_err(to_features_error)
    }
}

/// The `whisper-base` feature backend on [`WhisperEncoderEngine`]: the same name, settings
/// (so feature folders and checkpoints match), windows and stitching as
/// `hava_features::backends::WhisperBase`, only faster. The weights load on first use.
#[derive(Debug)]
pub struct FastWhisperBase {
    /// Describes the backend (name, settings); never loads its candle model.
    reference: WhisperBase,
    model_dir: PathBuf,
    stitch: StitchConfig,
    engine: OnceLock<WhisperEncoderEngine>,
}

impl FastWhisperBase {
    /// Backend over the model folder `model_dir` (as `hava setup` fills it).
    pub fn new(model_dir: PathBuf, stitch: StitchConfig) -> hava_features::Result<Self> {
        Ok(Self {
            reference: WhisperBase::new(model_dir.clone(), stitch)?,
            model_dir,
            stitch,
            engine: OnceLock::new(),
        })
    }

    /// Wraps an already built engine (e.g. a small test model).
    pub fn from_engine(
        engine: WhisperEncoderEngine,
        stitch: StitchConfig,
    ) -> hava_features::Result<Self> {
        stitch.validate(engine.dims().n_audio_ctx)?;
        let this = Self {
            reference: WhisperBase::new(PathBuf::new(), StitchConfig::default())?,
            model_dir: PathBuf::new(),
            stitch,
            engine: OnceLock::new(),
        };
        let _ = this.engine.set(engine);
        Ok(this)
    }

    /// The engine, loading it now if needed.
    pub fn engine(&self) -> hava_features::Result<&WhisperEncoderEngine> {
        if let Some(e) = self.engine.get() {
            return Ok(e);
        }
        let loaded = WhisperEncoderEngine::load(&self.model_dir).map_err(to_features_error)?;
        Ok(self.engine.get_or_init(|| loaded))
    }
}

impl SpeechFeatures for FastWhisperBase {
    fn backend(&self) -> &str {
        self.reference.backend()
    }
    fn dim(&self) -> usize {
        self.engine
            .get()
            .map_or_else(|| self.reference.dim(), |e| e.dims().n_audio_state)
    }
    fn fps(&self) -> f64 {
        self.reference.fps()
    }
    fn settings(&self) -> serde_json::Value {
        let mut settings = self.reference.settings();
        // `from_engine` has no folder to describe; its stitching is its own.
        self.stitch.write_settings(&mut settings);
        settings
    }
    fn prepare(&self) -> hava_features::Result<()> {
        self.engine().map(drop)
    }
    fn extract(&self, samples_16k: &[f32]) -> hava_features::Result<FrameMatrix> {
        fw::encode_stitched(self.engine()?, samples_16k, &self.stitch)
    }
    fn live(&self) -> hava_features::Result<Option<Box<dyn hava_features::LiveFeatures + '_>>> {
        let engine = self.engine()?;
        Ok(Some(Box::new(fw::stitch::LiveStitch::new(
            self.stitch,
            engine.dims().n_audio_state,
            move |samples, frames| WindowEncoder::encode_window(engine, samples, frames),
        ))))
    }
}

/// `hava_features::open_from_config` with the `whisper-base` backend on the fast encoder
/// ([`FastWhisperBase`]); every other backend, and every check of the settings, is
/// hava-features' own.
pub fn open_from_config(
    config: &hava_model::config::FeatureConfig,
    cache_dir: Option<&Path>,
) -> hava_features::Result<Box<dyn SpeechFeatures>> {
    let opened = hava_features::open_from_config(config, cache_dir)?;
    if config.backend != "whisper-base" {
        return Ok(opened);
    }
    // hava-features has validated every key and type above.
    let s = &config.settings;
    let stitch = hava_features::backends::whisper_stitch(s)?;
    let model_dir = match s.get("model_dir").and_then(|v| v.as_str()) {
        Some(dir) => PathBuf::from(dir),
        None => hava_features::setup::whisper_base_dir(&hava_features::setup::resolve_cache_dir(
            cache_dir,
        )?),
    };
    let fast = Box::new(FastWhisperBase::new(model_dir, stitch)?);
    match s.get("features_dir").and_then(|v| v.as_str()) {
        Some(dir) => Ok(Box::new(Cached::new(fast, PathBuf::from(dir))?)),
        None => Ok(fast),
    }
}
