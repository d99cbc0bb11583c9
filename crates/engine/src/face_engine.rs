//! The dedicated CPU path of stage 1: the same maths as `hava_model::Stage1` (all four
//! ablation variants), restructured for speed and tested against it.
//!
//! - Every GraphConv layer `k >= 1` is one pass of the fused kernel
//!   ([`crate::graph_conv::graph_conv_layer`]): per block of vertices the CSR neighbour sum
//!   into an L1 buffer, the product `[x | S x] [W0 + I; W1]` (the residual folded into
//!   `W0`) and `b0 + deg_i b1` + LeakyReLU on the accumulators before the store.
//! - Layer 0's input `[local | global | mlm]` is split: the MLM part is the same for every
//!   frame, so `W0_m m_i + W1_m (S m)_i + b0 + deg_i b1` is precomputed once per template;
//!   the global feature is the same for every vertex, so `W0_g g` and `W1_g g` are computed
//!   once per frame and added as `u + deg_i v`; only the local part is a per-vertex product.
//! - Frames are independent: a chunk of frames is spread over rayon's threads, each with
//!   its own reused buffers, and long inputs are processed chunk by chunk, so memory is
//!   bounded by the chunk size, not the audio length.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use hava_model::{ModelConfig, Variant};
use rayon::prelude::*;

use crate::error::{EngineError, Result};
use crate::graph_conv::{GraphConvParams, Isa, graph_conv_layer};
use crate::kernels::{Graph, MatRef, add_row_bias, matmul, relu_rows, tanh_rows};
use crate::weights::{Conv, Dense, InputNorm, NamedWeights, transpose};

/// Default number of frames processed together (bounds the working memory).
pub const DEFAULT_CHUNK_FRAMES: usize = 32;

#[derive(Debug, Clone)]
struct Alm {
    convs: Vec<Conv>,
    conv_out_len: usize,
    fcs: Vec<Dense>,
}

#[derive(Debug, Clone)]
struct Agm {
    convs: Vec<Conv>,
    conv_out_len: usize,
    fc0: Dense,
    fc1: Dense,
    /// `(S, 2H)`: `[W0_g^T | W1_g^T]` (or `(S, H)` without edges): `g -> [u | v]`.
    to_layer0: Vec<f32>,
}

/// GraphConv layer `k >= 1`.
#[derive(Debug, Clone)]
struct GcnLayer {
    /// `(2H, H)`: `[W0^T + I; W1^T]`, or `(H, H)` without edges.
    w: Vec<f32>,
    b0: Vec<f32>,
    b1: Option<Vec<f32>>,
}

/// Per-thread buffers of the per-frame work, reused across frames, chunks and calls.
#[derive(Debug, Default)]
struct FrameScratch {
    /// `(N, H)` each: the activations of the current and the next layer.
    a: Vec<f32>,
    b: Vec<f32>,
    /// Time-window scratch of the audio convolutions.
    conv_x: Vec<f32>,
    conv_y: Vec<f32>,
    conv_pad: Vec<f32>,
    /// Seconds spent in GraphConv layers k >= 1 and in the rest of the per-frame work.
    graph_conv: Duration,
    other: Duration,
}

/// Where the time of the last call went (wall-clock for the audio modules; per-frame work
/// measured per thread, so `graph_conv` is thread time summed over threads).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stage1Timings {
    pub audio_modules: Duration,
    pub per_frame_wall: Duration,
    /// Thread time inside GraphConv layers `k >= 1` (product, epilogue, neighbour sum).
    pub graph_conv_thread: Duration,
    /// Thread time in layer 0, the output layer and the template addition.
    pub other_thread: Duration,
    pub threads: usize,
    pub frames: usize,
}

/// Reusable buffers for [`Stage1Engine`] calls; keep one per caller thread.
#[derive(Debug)]
pub struct Workspace {
    chunk_frames: usize,
    scratch: Vec<Mutex<FrameScratch>>,
    /// `(chunk, N * c_local)` local features.
    local: Vec<f32>,
    /// `(chunk, 2H)` (or `H`) per-frame global terms `[u | v]`.
    global: Vec<f32>,
    /// `(chunk, width)` activations of the audio MLPs (two ping-pong buffers).
    mlp_a: Vec<f32>,
    mlp_b: Vec<f32>,
    timings: Stage1Timings,
}

impl Workspace {
    /// Buffers for chunks of `chunk_frames` frames (at least 1) on rayon's current pool.
    pub fn new(chunk_frames: usize) -> Self {
        let threads = rayon::current_num_threads().max(1);
        Self {
            chunk_frames: chunk_frames.max(1),
            scratch: (0..threads)
                .map(|_| Mutex::new(FrameScratch::default()))
                .collect(),
            local: Vec::new(),
            global: Vec::new(),
            mlp_a: Vec::new(),
            mlp_b: Vec::new(),
            timings: Stage1Timings::default(),
        }
    }

    pub fn chunk_frames(&self) -> usize {
        self.chunk_frames
    }

    /// Timings accumulated since the last [`Workspace::reset_timings`].
    pub fn timings(&self) -> Stage1Timings {
        self.timings
    }

    pub fn reset_timings(&mut self) {
        self.timings = Stage1Timings::default();
        for s in &self.scratch {
            let mut s = s.lock().unwrap_or_else(|p| p.into_inner());
            s.graph_conv = Duration::ZERO;
            s.other = Duration::ZERO;
        }
    }

    /// Bytes currently held by the buffers.
    pub fn allocated_bytes(&self) -> usize {
        let per_thread: usize = self
            .scratch
            .iter()
            .map(|s| {
                let s = s.lock().unwrap_or_else(|p| p.into_inner());
                s.a.capacity()
                    + s.b.capacity()
                    + s.conv_x.capacity()
                    + s.conv_y.capacity()
                    + s.conv_pad.capacity()
            })
            .sum();
        4 * (per_thread
            + self.local.capacity()
            + self.global.capacity()
            + self.mlp_a.capacity()
            + self.mlp_b.capacity())
    }
}

impl Default for Workspace {
    fn default() -> Self {
        Self::new(DEFAULT_CHUNK_FRAMES)
    }
}

/// Stage 1 on plain f32 buffers. Built once per (weights, template topology).
#[derive(Debug, Clone)]
pub struct Stage1Engine {
    cfg: ModelConfig,
    csr: Graph,
    /// `input_norm.*`: applied to every window before the audio convolutions.
    norm: Option<InputNorm>,
    alm: Option<Alm>,
    agm: Option<Agm>,
    /// `(2 c_local, H)` `[W0_l^T; W1_l^T]` (or `(c_local, H)` without edges).
    local_to_layer0: Option<Vec<f32>>,
    /// `(N, H)`: the MLM part of layer 0 plus its biases, per vertex.
    layer0_constant: Vec<f32>,
    layers: Vec<GcnLayer>,
    out: Dense,
    slope: f32,
    /// `(H)` zeros: layer 0's per-frame term without the global module.
    zeros: Vec<f32>,
    /// The fused kernel's instruction set.
    isa: Isa,
}

impl Alm {
    /// The local module's convolutions and dense layers (the last one `n * c_local` wide).
    fn load(cfg: &ModelConfig, weights: &NamedWeights, n: usize) -> Result<Alm> {
        let a = &cfg.alm;
        let mut convs = Vec::with_capacity(a.conv_layers);
        let mut ch = cfg.features.dim;
        for k in 0..a.conv_layers {
            convs.push(Conv::load(
                weights,
                &format!("alm.conv{k}"),
                (ch, a.conv_channels, a.kernel),
                a.stride,
                0,
            )?);
            ch = a.conv_channels;
        }
        let conv_out_len = cfg.alm_conv_out_len().unwrap_or(1);
        let mut width = ch * conv_out_len;
        let mut fcs = Vec::with_capacity(a.linear_layers);
        for k in 0..a.linear_layers {
            let out = if k + 1 == a.linear_layers {
                n * a.c_local
            } else {
                a.hidden
            };
            fcs.push(Dense::load(weights, &format!("alm.fc{k}"), width, out)?);
            width = out;
        }
        Ok(Alm {
            convs,
            conv_out_len,
            fcs,
        })
    }
}

impl Agm {
    /// The global module, with `columns` its part of layer 0's weights as stacked
    /// `(parts S, H)` (`[W0^T; W1^T]` rows for its S columns), laid out `(S, parts H)`.
    fn load(cfg: &ModelConfig, weights: &NamedWeights, columns: &[f32]) -> Result<Agm> {
        let g = &cfg.agm;
        let h = cfg.fsm.hidden;
        let mut convs = Vec::with_capacity(g.conv_filters.len());
        let mut ch = cfg.features.dim;
        for (k, &filters) in g.conv_filters.iter().enumerate() {
            convs.push(Conv::load(
                weights,
                &format!("agm.conv{k}"),
                (ch, filters, g.kernel),
                g.stride,
                cfg.agm_padding(),
            )?);
            ch = filters;
        }
        let conv_out_len = cfg.agm_conv_out_len().unwrap_or(1);
        let fc0 = Dense::load(weights, "agm.fc0", ch * conv_out_len, g.hidden)?;
        let fc1 = Dense::load(weights, "agm.fc1", g.hidden, g.out)?;
        // (2S, H) stacked -> (S, 2H): row c = [W0[:, c] | W1[:, c]].
        let s = g.out;
        let parts = if cfg.variant.has_edges() { 2 } else { 1 };
        let mut to_layer0 = vec![0f32; s * parts * h];
        for p in 0..parts {
            for c in 0..s {
                to_layer0[c * parts * h + p * h..c * parts * h + (p + 1) * h]
                    .copy_from_slice(&columns[(p * s + c) * h..(p * s + c + 1) * h]);
            }
        }
        Ok(Agm {
            convs,
            conv_out_len,
            fc0,
            fc1,
            to_layer0,
        })
    }
}

impl GcnLayer {
    /// Layers 1.. of the graph network, each residual folded into its W0.
    fn load_hidden(cfg: &ModelConfig, weights: &NamedWeights) -> Result<Vec<GcnLayer>> {
        let h = cfg.fsm.hidden;
        let edges = cfg.variant.has_edges();
        let mut layers = Vec::with_capacity(cfg.fsm.layers.saturating_sub(1));
        for k in 1..cfg.fsm.layers {
            let p = format!("fsm.gcn{k}");
            let mut w = transpose(&weights.get(&format!("{p}.w0.weight"), &[h, h])?, h, h);
            // The residual x + W0 x is (W0 + I) x.
            for i in 0..h {
                w[i * h + i] += 1.0;
            }
            let b0 = weights.get(&format!("{p}.w0.bias"), &[h])?;
            let b1 = if edges {
                w.extend(transpose(
                    &weights.get(&format!("{p}.w1.weight"), &[h, h])?,
                    h,
                    h,
                ));
                Some(weights.get(&format!("{p}.w1.bias"), &[h])?)
            } else {
                None
            };
            layers.push(GcnLayer { w, b0, b1 });
        }
        Ok(layers)
    }
}

/// The MLM part of layer 0, the same every frame: `[m | S m]` `(N, parts Dm)` (the Fourier
/// embedding and its neighbour sum) times `columns`, its stacked `(parts Dm, H)` weights.
fn mlm_to_layer0(cfg: &ModelConfig, csr: &Graph, columns: &[f32]) -> Result<Vec<f32>> {
    let n = csr.vertex_count();
    let h = cfg.fsm.hidden;
    let dm = cfg.mlm_dim();
    let edges = cfg.variant.has_edges();
    let mlm =
        hava_model::mlm::fourier_embedding(n, cfg.mlm.frequencies, &candle_core::Device::Cpu)?
            .flatten_all()?
            .to_vec1::<f32>()?;
    let parts = if edges { 2 } else { 1 };
    let mut mlm_wide = vec![0f32; n * parts * dm];
    for i in 0..n {
        mlm_wide[i * parts * dm..i * parts * dm + dm].copy_from_slice(&mlm[i * dm..(i + 1) * dm]);
    }
    if edges {
        csr.neighbour_sum_in_place(&mut mlm_wide, 2 * dm, dm);
    }
    let mut layer0 = vec![0f32; n * h];
    matmul(
        &mut layer0,
        h,
        MatRef::dense(&mlm_wide, n, parts * dm),
        MatRef::dense(columns, parts * dm, h),
        false,
        rayon::current_num_threads(),
    );
    Ok(layer0)
}

/// The output layer with `fsm.output_scale` folded in once.
fn output_layer(cfg: &ModelConfig, weights: &NamedWeights) -> Result<Dense> {
    let mut out = Dense::load(weights, "fsm.out", cfg.fsm.hidden, 3)?;
    // fsm.output_scale folded into the output layer once.
    let scale = cfg.fsm.output_scale as f32;
    out.wt
        .iter_mut()
        .chain(out.bias.iter_mut())
        .for_each(|v| *v *= scale);
    Ok(out)
}

fn check_supported(cfg: &ModelConfig) -> Result<()> {
    cfg.validate().map_err(EngineError::Config)
}

impl Stage1Engine {
    /// Builds the engine from named weights (the names hava-model uses: `alm.*`, `agm.*`,
    /// `fsm.*`) for the mesh given as CSR neighbour lists (each edge in both directions).
    pub fn new(
        cfg: &ModelConfig,
        offsets: &[u32],
        indices: &[u32],
        weights: &NamedWeights,
    ) -> Result<Self> {
        check_supported(cfg)?;
        let csr = Graph::new(offsets, indices)?;
        let n = csr.vertex_count();
        let d = cfg.features.dim;
        let h = cfg.fsm.hidden;
        let edges = cfg.variant.has_edges();

        let alm = if cfg.variant.has_alm() {
            Some(Alm::load(cfg, weights, n)?)
        } else {
            None
        };

        // Layer 0's weights, split by the columns of [local | global | mlm].
        let in_dim = cfg.fsm_in_dim();
        let w0 = weights.get("fsm.gcn0.w0.weight", &[h, in_dim])?;
        let b0 = weights.get("fsm.gcn0.w0.bias", &[h])?;
        let (w1, b1) = if edges {
            (
                Some(weights.get("fsm.gcn0.w1.weight", &[h, in_dim])?),
                Some(weights.get("fsm.gcn0.w1.bias", &[h])?),
            )
        } else {
            (None, None)
        };
        // Columns [start, start + len) of W0 and W1, transposed and stacked: (2 len, H).
        let stacked = |start: usize, len: usize| -> Vec<f32> {
            let mut s = Vec::with_capacity(2 * len * h);
            for m in [Some(&w0), w1.as_ref()].into_iter().flatten() {
                for c in start..start + len {
                    s.extend((0..h).map(|o| m[o * in_dim + c]));
                }
            }
            s
        };
        let mut col = 0;
        let local_to_layer0 = if cfg.variant.has_alm() {
            col += cfg.alm.c_local;
            Some(stacked(0, cfg.alm.c_local))
        } else {
            None
        };
        let agm = if cfg.variant.has_agm() {
            let columns = stacked(col, cfg.agm.out);
            col += cfg.agm.out;
            Some(Agm::load(cfg, weights, &columns)?)
        } else {
            None
        };

        let mut layer0_constant = mlm_to_layer0(cfg, &csr, &stacked(col, cfg.mlm_dim()))?;
        for (i, &deg) in csr.degrees().iter().enumerate() {
            let row = &mut layer0_constant[i * h..(i + 1) * h];
            for (o, v) in row.iter_mut().enumerate() {
                *v += b0[o] + b1.as_ref().map_or(0.0, |b1| deg * b1[o]);
            }
        }

        let layers = GcnLayer::load_hidden(cfg, weights)?;
        let out = output_layer(cfg, weights)?;
        Ok(Self {
            cfg: cfg.clone(),
            csr,
            norm: InputNorm::load(weights, "", d)?,
            alm,
            agm,
            local_to_layer0,
            layer0_constant,
            layers,
            out,
            slope: cfg.fsm.leaky_slope as f32,
            zeros: vec![0f32; h],
            isa: Isa::detect(),
        })
    }

    /// The same engine with the fused GraphConv kernel compiled for `isa` (the scalar
    /// kernel where this CPU lacks it); the default is the best the CPU has.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        self.isa = if isa.is_available() { isa } else { Isa::Scalar };
        self
    }

    /// The instruction set the fused GraphConv kernel runs with.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The engine for a training VarMap's current weights.
    pub fn from_varmap(
        cfg: &ModelConfig,
        offsets: &[u32],
        indices: &[u32],
        varmap: &candle_nn::VarMap,
    ) -> Result<Self> {
        Self::new(cfg, offsets, indices, &NamedWeights::from_varmap(varmap))
    }

    /// The engine for a loaded checkpoint's weights and config.
    pub fn from_checkpoint(
        checkpoint: &hava_model::Checkpoint,
        offsets: &[u32],
        indices: &[u32],
    ) -> Result<Self> {
        let n = offsets.len().saturating_sub(1);
        if n != checkpoint.meta.vertex_count {
            return Err(EngineError::Weights(format!(
                "{}: trained for {} vertices, the neighbour graph has {n}",
                checkpoint.path.display(),
                checkpoint.meta.vertex_count
            )));
        }
        let weights = NamedWeights::new(checkpoint.tensors.clone());
        Self::new(&checkpoint.meta.config, offsets, indices, &weights)
            .map_err(|e| e.in_checkpoint(&checkpoint.path))
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    pub fn variant(&self) -> Variant {
        self.cfg.variant
    }

    pub fn vertex_count(&self) -> usize {
        self.csr.vertex_count()
    }

    /// Values per frame of the speech-feature input: `window * dim`.
    pub fn feature_len(&self) -> usize {
        self.cfg.features.window * self.cfg.features.dim
    }

    /// Multiply-add FLOPs (2 per multiply-add) per frame of the products in GraphConv
    /// layers `k >= 1`.
    pub fn graph_conv_flops_per_frame(&self) -> f64 {
        let h = self.cfg.fsm.hidden as f64;
        let k = if self.cfg.variant.has_edges() {
            2.0 * h
        } else {
            h
        };
        2.0 * self.vertex_count() as f64 * k * h * self.layers.len() as f64
    }

    /// Displacements of `frames` frames: `features` holds `(frames, window, dim)` and
    /// `out` receives `(frames, N, 3)`. With `template (N, 3)` the output is the vertices
    /// (template + displacement) instead.
    pub fn forward_into(
        &self,
        ws: &mut Workspace,
        features: &[f32],
        template: Option<&[f32]>,
        out: &mut [f32],
    ) -> Result<()> {
        let fl = self.feature_len();
        let n = self.vertex_count();
        if !features.len().is_multiple_of(fl) {
            return Err(EngineError::Input(format!(
                "speech features hold {} values, not a whole number of ({}, {}) windows",
                features.len(),
                self.cfg.features.window,
                self.cfg.features.dim
            )));
        }
        let frames = features.len() / fl;
        if out.len() != frames * n * 3 {
            return Err(EngineError::Input(format!(
                "output holds {} values, {frames} frames of {n} vertices need {}",
                out.len(),
                frames * n * 3
            )));
        }
        if let Some(t) = template
            && t.len() != n * 3
        {
            return Err(EngineError::Input(format!(
                "template holds {} values, this mesh needs {n} x 3",
                t.len()
            )));
        }
        if let Some(i) = features.iter().position(|v| !v.is_finite()) {
            return Err(EngineError::Input(format!(
                "speech feature value {i} (frame {}) is not finite",
                i / fl
            )));
        }
        let chunk = ws.chunk_frames;
        for (f, o) in features
            .chunks(chunk * fl)
            .zip(out.chunks_mut(chunk * n * 3))
        {
            self.forward_chunk(ws, f, template, o);
        }
        Ok(())
    }

    /// Convenience: allocates the output `(frames, N, 3)`.
    pub fn forward(
        &self,
        ws: &mut Workspace,
        features: &[f32],
        template: Option<&[f32]>,
    ) -> Result<Vec<f32>> {
        let frames = features.len() / self.feature_len().max(1);
        let mut out = vec![0f32; frames * self.vertex_count() * 3];
        self.forward_into(ws, features, template, &mut out)?;
        Ok(out)
    }

    fn forward_chunk(
        &self,
        ws: &mut Workspace,
        features: &[f32],
        template: Option<&[f32]>,
        out: &mut [f32],
    ) {
        let fl = self.feature_len();
        let frames = features.len() / fl;
        let n = self.vertex_count();
        let h = self.cfg.fsm.hidden;
        let t0 = Instant::now();
        // Every thread's buffers at full size up front, so memory does not depend on
        // which threads happened to get work.
        let conv_cap = self.conv_scratch_len();
        for s in &ws.scratch {
            let mut guard = s.lock().unwrap_or_else(|p| p.into_inner());
            let s = &mut *guard;
            s.a.resize(n * h, 0.0);
            s.b.resize(n * h, 0.0);
            for buf in [&mut s.conv_x, &mut s.conv_y, &mut s.conv_pad] {
                buf.reserve(conv_cap.saturating_sub(buf.len()));
            }
        }
        let Workspace {
            scratch,
            local,
            global,
            mlp_a,
            mlp_b,
            timings,
            ..
        } = ws;

        let windows = Windows {
            features,
            feature_len: fl,
            window: self.cfg.features.window,
            norm: self.norm.as_ref(),
        };
        if let Some(alm) = &self.alm {
            let flat = alm.convs.last().map_or(0, |c| c.out_dim) * alm.conv_out_len;
            audio_convs(&alm.convs, &windows, flat, mlp_a, scratch);
            let mut width = flat;
            let last = alm.fcs.len() - 1;
            for (k, fc) in alm.fcs.iter().enumerate() {
                let dst = if k == last { &mut *local } else { &mut *mlp_b };
                dense_rows(fc, &mlp_a[..frames * width], frames, dst);
                if k != last {
                    relu_rows(dst, frames, fc.out_dim, fc.out_dim);
                    std::mem::swap(mlp_a, mlp_b);
                }
                width = fc.out_dim;
            }
        }
        let global_width = if self.cfg.variant.has_edges() {
            2 * h
        } else {
            h
        };
        if let Some(agm) = &self.agm {
            let flat = agm.convs.last().map_or(0, |c| c.out_dim) * agm.conv_out_len;
            audio_convs(&agm.convs, &windows, flat, mlp_a, scratch);
            dense_rows(&agm.fc0, &mlp_a[..frames * flat], frames, mlp_b);
            tanh_rows(mlp_b, frames, agm.fc0.out_dim, agm.fc0.out_dim);
            dense_rows(&agm.fc1, &mlp_b[..frames * agm.fc0.out_dim], frames, mlp_a);
            global.clear();
            global.resize(frames * global_width, 0.0);
            matmul(
                global,
                global_width,
                MatRef::dense(&mlp_a[..frames * agm.fc1.out_dim], frames, agm.fc1.out_dim),
                MatRef::dense(&agm.to_layer0, agm.fc1.out_dim, global_width),
                false,
                1,
            );
        }
        let t1 = Instant::now();

        let cl = self.cfg.alm.c_local;
        let local = &*local;
        let global = &*global;
        out.par_chunks_mut(n * 3)
            .enumerate()
            .for_each(|(f, frame_out)| {
                let slot = rayon::current_thread_index().unwrap_or(0) % scratch.len();
                let mut s = scratch[slot].lock().unwrap_or_else(|p| p.into_inner());
                let frame_local = self
                    .alm
                    .as_ref()
                    .map(|_| &local[f * n * cl..(f + 1) * n * cl]);
                let frame_global = self
                    .agm
                    .as_ref()
                    .map(|_| &global[f * global_width..(f + 1) * global_width]);
                self.frame(&mut s, frame_local, frame_global, template, frame_out);
            });
        let t2 = Instant::now();
        timings.audio_modules += t1 - t0;
        timings.per_frame_wall += t2 - t1;
        timings.frames += frames;
        timings.threads = scratch.len();
        let (mut gc, mut other) = (Duration::ZERO, Duration::ZERO);
        for s in scratch.iter() {
            let s = s.lock().unwrap_or_else(|p| p.into_inner());
            gc += s.graph_conv;
            other += s.other;
        }
        timings.graph_conv_thread = gc;
        timings.other_thread = other;
    }

    /// Values the largest time-window buffer of the audio convolutions holds.
    fn conv_scratch_len(&self) -> usize {
        let f = &self.cfg.features;
        let mut widest = f.dim.max(self.cfg.alm.conv_channels);
        widest = widest.max(self.cfg.agm.conv_filters.iter().copied().max().unwrap_or(0));
        (f.window + 2 * self.cfg.agm_padding()) * widest
    }

    /// FsM for one frame: layer 0 from the split input, layers 1.. fused, output layer.
    fn frame(
        &self,
        s: &mut FrameScratch,
        local: Option<&[f32]>,
        global: Option<&[f32]>,
        template: Option<&[f32]>,
        out: &mut [f32],
    ) {
        let t0 = Instant::now();
        let n = self.vertex_count();
        let h = self.cfg.fsm.hidden;
        let edges = self.cfg.variant.has_edges();
        s.a.resize(n * h, 0.0);
        s.b.resize(n * h, 0.0);

        // Layer 0: leaky([l | S l] [W0_l; W1_l] + c_i + u + deg_i v), where the per-vertex
        // constant c holds the MLM part and the biases, and [u | v] the global feature's.
        let (x, w, k) = match (local, &self.local_to_layer0) {
            (Some(l), Some(w)) => (l, w.as_slice(), self.cfg.alm.c_local),
            _ => (&[][..], &[][..], 0),
        };
        let (u, v) = match global {
            Some(g) if edges => (&g[..h], Some(&g[h..2 * h])),
            Some(g) => (&g[..h], None),
            None => (self.zeros.as_slice(), None),
        };
        let layer0 = GraphConvParams {
            w,
            k,
            h,
            edges: edges && k > 0,
            row_const: Some(&self.layer0_constant),
            b0: u,
            b1: v,
            slope: self.slope,
        };
        graph_conv_layer(self.isa, &self.csr, &layer0, x, k, &mut s.a, h);
        let t1 = Instant::now();

        // Layers 1.., each leaky([x | S x] [W0 + I; W1] + b0 + deg_i b1), fused.
        for layer in &self.layers {
            let params = GraphConvParams {
                w: &layer.w,
                k: h,
                h,
                edges,
                row_const: None,
                b0: &layer.b0,
                b1: layer.b1.as_deref(),
                slope: self.slope,
            };
            graph_conv_layer(self.isa, &self.csr, &params, &s.a, h, &mut s.b, h);
            std::mem::swap(&mut s.a, &mut s.b);
        }
        let t2 = Instant::now();

        // Output layer: (N, H) -> (N, 3), plus bias and template: the fused kernel with
        // no neighbour term, the template as its per-vertex addend and slope 1 (LeakyReLU
        // with slope 1 is the identity); a general GEMM is slow at 3 output columns.
        let output = GraphConvParams {
            w: &self.out.wt,
            k: h,
            h: 3,
            edges: false,
            row_const: template,
            b0: &self.out.bias,
            b1: None,
            slope: 1.0,
        };
        graph_conv_layer(self.isa, &self.csr, &output, &s.a, h, out, 3);
        let t3 = Instant::now();
        s.graph_conv += t2 - t1;
        s.other += (t1 - t0) + (t3 - t2);
    }
}

/// A chunk's speech-feature windows: `features` `(frames, window, dim)`, `feature_len =
/// window * dim` values per frame, normalised by `norm` (if any) before the convolutions.
struct Windows<'a> {
    features: &'a [f32],
    feature_len: usize,
    window: usize,
    norm: Option<&'a InputNorm>,
}

/// The audio modules' convolutions for every frame of a chunk, in parallel: the windows
/// -> `flat (frames, flat_width)`, flattened channel-major like PyTorch's
/// `(B, C, L).flatten(1)`.
fn audio_convs(
    convs: &[Conv],
    windows: &Windows,
    flat_width: usize,
    flat: &mut Vec<f32>,
    scratch: &[Mutex<FrameScratch>],
) {
    let Windows {
        features,
        feature_len,
        window,
        norm,
    } = *windows;
    let frames = features.len() / feature_len;
    flat.clear();
    flat.resize(frames * flat_width, 0.0);
    flat.par_chunks_mut(flat_width)
        .zip(features.par_chunks(feature_len))
        .for_each(|(dst, x)| {
            let slot = rayon::current_thread_index().unwrap_or(0) % scratch.len();
            let mut guard = scratch[slot].lock().unwrap_or_else(|p| p.into_inner());
            let s = &mut *guard;
            s.conv_x.clear();
            s.conv_x.extend_from_slice(x);
            if let Some(norm) = norm {
                norm.apply(&mut s.conv_x);
            }
            let mut len = window;
            for conv in convs {
                let out_len = conv.out_len(len);
                s.conv_y.resize(out_len * conv.out_dim, 0.0);
                conv.forward(&s.conv_x, len, &mut s.conv_pad, &mut s.conv_y);
                relu_rows(&mut s.conv_y, out_len, conv.out_dim, conv.out_dim);
                std::mem::swap(&mut s.conv_x, &mut s.conv_y);
                len = out_len;
            }
            let c = convs.last().map_or(0, |c| c.out_dim);
            for t in 0..len {
                for ch in 0..c {
                    dst[ch * len + t] = s.conv_x[t * c + ch];
                }
            }
        });
}

/// `y (rows, out) = x (rows, in) Wt + b`, resizing `y`; big products use every thread.
fn dense_rows(layer: &Dense, x: &[f32], rows: usize, y: &mut Vec<f32>) {
    y.clear();
    y.resize(rows * layer.out_dim, 0.0);
    let threads = if rows * layer.in_dim * layer.out_dim > 1 << 20 {
        rayon::current_num_threads()
    } else {
        1
    };
    matmul(
        y,
        layer.out_dim,
        MatRef::dense(x, rows, layer.in_dim),
        MatRef::dense(&layer.wt, layer.in_dim, layer.out_dim),
        false,
        threads,
    );
    add_row_bias(y, rows, layer.out_dim, &layer.bias);
}
