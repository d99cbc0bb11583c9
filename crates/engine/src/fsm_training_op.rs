//! Stage 1's fusion module (every GraphConv layer and the output Linear) as one candle op
//! with its own backward, on the engine's kernels, for training
//! ([`hava_model::FusedFsm`]).
//!
//! Composed from candle ops, each layer is two Linears, an `index_select` + `index_add`
//! neighbour sum, a residual add and a LeakyReLU: a dozen `(B, N, H)` tensors per layer,
//! each allocated, written and, in the backward, accumulated into a zeroed gradient.
//! Here nothing of size `(B, N, H)` reaches candle: the op works frame by frame on
//! per-thread buffers.
//! - Forward, per layer: the engine's fused GraphConv kernel (`crate::graph_conv`:
//!   neighbour sums, the product with `[W0^T (+ I); W1^T]`, `b0 + deg_i b1` and LeakyReLU
//!   in one pass); then the output Linear.
//! - Backward: the frame's forward is recomputed (activations are not kept between the
//!   passes, so memory does not grow with the batch), then, from the output down, with
//!   `dz = g * leaky'(h_out)` (the sign of the output is the sign of the pre-activation,
//!   the slope being positive):
//!   `[dW0 | dW1] += dz^T [h | S h]`, `db0 += sum_i dz_i`, `db1 += sum_i deg_i dz_i`,
//!   `g <- (dz [W0 (+ I) | W1])_own + S^T (dz [W0 (+ I) | W1])_nbr`.
//!
//! The parameters travel as one flat tensor, per layer `[W0 | W1]` (`(H, K)` side by side,
//! as `cat(dim 1)` lays them out) then `b0`, `b1`, and finally the output weight and bias;
//! candle's `cat` backward hands each part of the flat gradient back to its variable.
//! Each frame's gradient terms go to their own slot and are summed in frame order, so
//! results do not depend on how rayon split the work (training stays bit-identical run to
//! run and across `--resume`).

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor};
use candle_nn::Linear;
use hava_model::fsm::GraphConv;
use hava_model::{FusedFsm, ModelError};
use rayon::prelude::*;
use std::sync::Arc;

use crate::graph_conv::{GraphConvParams, Isa, graph_conv_layer};
use crate::kernels::{Graph, MatRef, matmul, matmul_transposed_lhs};

/// The fused FsM op for one mesh: its neighbour lists and their transpose.
#[derive(Debug, Clone)]
pub struct FusedFsmOp {
    graph: Arc<Graph>,
    /// `S^T`, along which gradients flow back (equal to `S` for a mesh's symmetric
    /// neighbour lists; built anyway so that any CSR is handled exactly).
    transposed: Arc<Graph>,
}

impl FusedFsmOp {
    /// The op for a mesh whose neighbours of vertex `i` are `indices[offsets[i]..offsets[i + 1]]`.
    pub fn new(offsets: &[u32], indices: &[u32]) -> crate::Result<Self> {
        let graph = Graph::new(offsets, indices)?;
        let n = graph.vertex_count();
        let mut starts = vec![0u32; n + 1];
        for &j in indices {
            starts[j as usize + 1] += 1;
        }
        for i in 0..n {
            starts[i + 1] += starts[i];
        }
        let mut next = starts.clone();
        let mut transposed_indices = vec![0u32; indices.len()];
        for i in 0..n {
            for &j in graph.neighbours(i) {
                let slot = &mut next[j as usize];
                transposed_indices[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        let transposed = Graph::new(&starts, &transposed_indices)?;
        Ok(Self {
            graph: Arc::new(graph),
            transposed: Arc::new(transposed),
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.graph.vertex_count()
    }
}

fn input_error(message: String) -> ModelError {
    ModelError::Input(format!("fused FsM: {message}"))
}

impl FusedFsm for FusedFsmOp {
    fn forward(
        &self,
        local: Option<&Tensor>,
        global: Option<&Tensor>,
        mlm: &Tensor,
        layers: &[GraphConv],
        out: &Linear,
        leaky_slope: f64,
    ) -> hava_model::Result<Tensor> {
        let n = self.vertex_count();
        let (mlm_rows, mlm_dim) = mlm.dims2()?;
        if mlm_rows != n {
            return Err(input_error(format!(
                "{mlm_rows} vertices, but the graph has {n}"
            )));
        }
        let frames = match (local, global) {
            (Some(l), _) => l.dim(0)?,
            (None, Some(g)) => g.dim(0)?,
            (None, None) => {
                return Err(input_error("neither a local nor a global feature".into()));
            }
        };
        let local_dim = match local {
            Some(l) => {
                let (b, rows, c) = l.dims3()?;
                if rows != n || b != frames {
                    return Err(input_error(format!(
                        "local feature {:?} for {frames} frames of {n} vertices",
                        l.dims()
                    )));
                }
                c
            }
            None => 0,
        };
        let global_dim = match global {
            Some(g) => {
                let (b, c) = g.dims2()?;
                if b != frames {
                    return Err(input_error(format!(
                        "global feature {:?} for {frames} frames",
                        g.dims()
                    )));
                }
                c
            }
            None => 0,
        };
        if leaky_slope.is_nan() || leaky_slope <= 0.0 {
            // The backward reads the activation's slope off the output's sign.
            return Err(input_error(format!(
                "needs a positive LeakyReLU slope, got {leaky_slope}"
            )));
        }
        let Some(first) = layers.first() else {
            return Err(input_error("no GraphConv layers".into()));
        };
        let edges = first.w1().is_some();
        let hidden = first.w0().weight().dim(0)?;
        let bias = |l: &Linear, width: usize| -> hava_model::Result<Tensor> {
            Ok(match l.bias() {
                Some(b) => b.clone(),
                None => Tensor::zeros(width, DType::F32, mlm.device())?,
            })
        };
        let mut parts = Vec::with_capacity(layers.len() * 3 + 2);
        let mut width = local_dim + global_dim + mlm_dim;
        for (k, layer) in layers.iter().enumerate() {
            let w0 = layer.w0();
            if w0.weight().dims2()? != (hidden, width) || layer.w1().is_some() != edges {
                return Err(input_error(format!(
                    "layer {k}: weight {:?} (edges: {}), expected ({hidden}, {width}) (edges: {edges})",
                    w0.weight().dims(),
                    layer.w1().is_some()
                )));
            }
            match layer.w1() {
                Some(w1) => {
                    if w1.weight().dims2()? != (hidden, width) {
                        return Err(input_error(format!(
                            "layer {k}: neighbour weight {:?}, expected ({hidden}, {width})",
                            w1.weight().dims()
                        )));
                    }
                    parts.push(Tensor::cat(&[w0.weight(), w1.weight()], 1)?.flatten_all()?);
                    parts.push(bias(w0, hidden)?);
                    parts.push(bias(w1, hidden)?);
                }
                None => {
                    parts.push(w0.weight().flatten_all()?);
                    parts.push(bias(w0, hidden)?);
                }
            }
            width = hidden;
        }
        let (out_dim, out_in) = out.weight().dims2()?;
        if out_in != hidden {
            return Err(input_error(format!(
                "output weight {:?}, expected (_, {hidden})",
                out.weight().dims()
            )));
        }
        parts.push(out.weight().flatten_all()?);
        parts.push(bias(out, out_dim)?);
        let params = Tensor::cat(&parts, 0)?;
        let mlm_values = mlm.flatten_all()?.to_vec1::<f32>()?;
        let op = FsmOp {
            graph: self.graph.clone(),
            transposed: self.transposed.clone(),
            edges,
            slope: leaky_slope as f32,
            local_dim,
            global_dim,
            mlm: Arc::new(mlm_values),
            mlm_dim,
            hidden,
            layers: layers.len(),
            out_dim,
        };
        // Absent parts travel as empty tensors, so one op covers every variant.
        let local = match local {
            Some(l) => l.contiguous()?,
            None => Tensor::zeros((frames, n, 0), DType::F32, mlm.device())?,
        };
        let global = match global {
            Some(g) => g.contiguous()?,
            None => Tensor::zeros((frames, 0), DType::F32, mlm.device())?,
        };
        Ok(local.apply_op3(&global, &params, op)?)
    }
}

/// The op: inputs `local (B, N, c_local)`, `global (B, c_global)` (either may be empty)
/// and the flat parameters; output `(B, N, out_dim)`. Layer 0's input is
/// `[local | global | mlm]` (the order of `hava_model::Stage1::fused_features`), never
/// built: the MLM part is the same for every frame and the global part for every vertex.
#[derive(Debug, Clone)]
struct FsmOp {
    graph: Arc<Graph>,
    transposed: Arc<Graph>,
    edges: bool,
    slope: f32,
    local_dim: usize,
    global_dim: usize,
    /// `(N, mlm_dim)`: the constant MLM embedding.
    mlm: Arc<Vec<f32>>,
    mlm_dim: usize,
    hidden: usize,
    layers: usize,
    out_dim: usize,
}

/// Where one layer's parameters sit in the flat tensor.
#[derive(Debug, Clone, Copy)]
struct LayerParams {
    in_dim: usize,
    /// Columns of `[h | S h]`: `2 in_dim` with edges, `in_dim` without.
    k: usize,
    /// `(H, k)`: `[W0 | W1]`.
    w: usize,
    b0: usize,
    /// `None` without edges.
    b1: Option<usize>,
    residual: bool,
}

fn op_error(message: impl Into<String>) -> candle_core::Error {
    candle_core::Error::Msg(format!("fused FsM: {}", message.into()))
}

/// The f32 values of a contiguous CPU tensor's storage.
fn contiguous_f32<'a>(
    storage: &'a CpuStorage,
    layout: &Layout,
    what: &str,
) -> candle_core::Result<&'a [f32]> {
    let CpuStorage::F32(values) = storage else {
        return Err(op_error(format!("{what} must be f32")));
    };
    let Some((start, end)) = layout.contiguous_offsets() else {
        return Err(op_error(format!("{what} must be contiguous")));
    };
    Ok(&values[start..end])
}

/// Runs `f` on a CPU tensor's f32 values (made contiguous first when they are not).
fn with_f32<R>(
    t: &Tensor,
    what: &str,
    f: impl FnOnce(&[f32]) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    let candle_core::Storage::Cpu(cpu) = &*storage else {
        return Err(op_error(format!("{what} must be on the CPU")));
    };
    f(contiguous_f32(cpu, layout, what)?)
}

/// `dst (m, n) += lhs^T rhs` for `lhs (k, m)`, `rhs (k, n)`, `dst` rows `dst_stride`
/// apart, on one thread (frames are already spread over the threads).
fn accumulate_transposed_product(
    dst: &mut [f32],
    dst_stride: usize,
    lhs: MatRef<'_>,
    rhs: MatRef<'_>,
) {
    matmul_transposed_lhs(dst, dst_stride, lhs, rhs, true, 1);
}

/// Per-thread buffers.
#[derive(Default, Clone)]
struct Scratch {
    /// `(N, k)`: `[h | S h]` of the current layer (layer 0: of the local feature).
    inputs: Vec<f32>,
    /// `(layers, N, H)`: every layer's output of the current frame.
    acts: Vec<f32>,
    /// `(N, H)`: the gradient flowing down, then `dz` in place.
    grad: Vec<f32>,
    /// `(N, k)`: `dz [W0 (+ I) | W1]` (layer 0: of the local columns).
    back: Vec<f32>,
    /// `(N, out_dim)`: the frame's output, recomputed in the backward.
    out: Vec<f32>,
}

/// What every frame of one call shares: weights rearranged for the products, and layer
/// 0's per-vertex constant.
struct Prepared {
    layers: Vec<LayerParams>,
    /// Per layer, `(k, H)` `[W0^T (+ I); W1^T]`; layer 0: the local columns only,
    /// `(2 c_local, H)` (or `c_local` without edges).
    forward_weights: Vec<Vec<f32>>,
    /// Per layer, `(H, k)` `[W0 (+ I) | W1]`; layer 0: its local columns.
    backward_weights: Vec<Vec<f32>>,
    /// `(N, H)`: `W0_m m_i + W1_m (S m)_i + b0 + deg_i b1` of layer 0.
    layer0_constant: Vec<f32>,
    /// `(N, mlm_dim)`: `S m`.
    mlm_neighbours: Vec<f32>,
    isa: Isa,
}

impl FsmOp {
    /// Width of layer 0's input `[local | global | mlm]`.
    fn in_dim(&self) -> usize {
        self.local_dim + self.global_dim + self.mlm_dim
    }

    /// Column blocks of `[h | S h]` (2 with edges, 1 without).
    fn blocks(&self) -> usize {
        if self.edges { 2 } else { 1 }
    }

    fn layer_params(&self) -> Vec<LayerParams> {
        let mut at = 0;
        let mut width = self.in_dim();
        (0..self.layers)
            .map(|k| {
                let kk = self.blocks() * width;
                let w = at;
                at += self.hidden * kk;
                let b0 = at;
                at += self.hidden;
                let b1 = self.edges.then(|| {
                    at += self.hidden;
                    at - self.hidden
                });
                let p = LayerParams {
                    in_dim: width,
                    k: kk,
                    w,
                    b0,
                    b1,
                    residual: k > 0,
                };
                width = self.hidden;
                p
            })
            .collect()
    }

    /// Offset of the output weight `(out_dim, H)`; its bias follows it.
    fn out_offset(&self, layers: &[LayerParams]) -> usize {
        layers
            .last()
            .map_or(0, |l| l.b1.unwrap_or(l.b0) + self.hidden)
    }

    fn param_count(&self) -> usize {
        let layers = self.layer_params();
        self.out_offset(&layers) + self.out_dim * self.hidden + self.out_dim
    }

    fn frames(&self, local: &[f32], global: &[f32], params: &[f32]) -> candle_core::Result<usize> {
        if params.len() != self.param_count() {
            return Err(op_error(format!(
                "{} parameters, expected {}",
                params.len(),
                self.param_count()
            )));
        }
        let n = self.graph.vertex_count();
        if self.mlm.len() != n * self.mlm_dim {
            return Err(op_error("MLM embedding of the wrong size"));
        }
        let frames = match (
            local.len().checked_div(n * self.local_dim),
            global.len().checked_div(self.global_dim),
        ) {
            (Some(f), _) | (None, Some(f)) => f,
            (None, None) => return Err(op_error("neither a local nor a global feature")),
        };
        if local.len() != frames * n * self.local_dim || global.len() != frames * self.global_dim {
            return Err(op_error(format!(
                "local feature holds {} values and global {}, not {frames} frames",
                local.len(),
                global.len()
            )));
        }
        Ok(frames)
    }

    /// Columns `[col, col + width)` of every block of a layer's `(H, k)` `[W0 | W1]`,
    /// as `(H, blocks * width)` side by side (`+ I` on the first block for a residual).
    fn weight_columns(
        &self,
        l: &LayerParams,
        params: &[f32],
        col: usize,
        width: usize,
    ) -> Vec<f32> {
        let h = self.hidden;
        let kk = self.blocks() * width;
        let w = &params[l.w..l.w + h * l.k];
        let mut m = vec![0f32; h * kk];
        for o in 0..h {
            for b in 0..self.blocks() {
                let src = o * l.k + b * l.in_dim + col;
                m[o * kk + b * width..o * kk + (b + 1) * width]
                    .copy_from_slice(&w[src..src + width]);
            }
        }
        if l.residual {
            for o in 0..h {
                m[o * kk + o] += 1.0;
            }
        }
        m
    }

    fn prepare(&self, params: &[f32]) -> Prepared {
        let (n, h, dm) = (self.graph.vertex_count(), self.hidden, self.mlm_dim);
        let layers = self.layer_params();
        let mut forward_weights = Vec::with_capacity(layers.len());
        let mut backward_weights = Vec::with_capacity(layers.len());
        for (k, l) in layers.iter().enumerate() {
            // Layer 0's products cover only its local columns (the first ones).
            let width = if k == 0 { self.local_dim } else { l.in_dim };
            let m = self.weight_columns(l, params, 0, width);
            forward_weights.push(crate::weights::transpose(&m, h, self.blocks() * width));
            backward_weights.push(m);
        }
        // Layer 0's MLM part: [m | S m] times its columns, plus both biases.
        let l0 = &layers[0];
        let mut mlm_wide = vec![0f32; n * self.blocks() * dm];
        let wide = self.blocks() * dm;
        for i in 0..n {
            mlm_wide[i * wide..i * wide + dm].copy_from_slice(&self.mlm[i * dm..(i + 1) * dm]);
        }
        if self.edges {
            self.graph.neighbour_sum_in_place(&mut mlm_wide, wide, dm);
        }
        let mut mlm_neighbours = Vec::new();
        if self.edges {
            mlm_neighbours = vec![0f32; n * dm];
            for i in 0..n {
                mlm_neighbours[i * dm..(i + 1) * dm]
                    .copy_from_slice(&mlm_wide[i * wide + dm..(i + 1) * wide]);
            }
        }
        let mlm_cols = self.weight_columns(l0, params, self.local_dim + self.global_dim, dm);
        let mut layer0_constant = vec![0f32; n * h];
        matmul(
            &mut layer0_constant,
            h,
            MatRef::dense(&mlm_wide, n, wide),
            MatRef::dense(&crate::weights::transpose(&mlm_cols, h, wide), wide, h),
            false,
            1,
        );
        let b0 = &params[l0.b0..l0.b0 + h];
        for (i, &deg) in self.graph.degrees().iter().enumerate() {
            let row = &mut layer0_constant[i * h..(i + 1) * h];
            for (o, v) in row.iter_mut().enumerate() {
                *v += b0[o] + l0.b1.map_or(0.0, |b1| deg * params[b1 + o]);
            }
        }
        Prepared {
            layers,
            forward_weights,
            backward_weights,
            layer0_constant,
            mlm_neighbours,
            isa: Isa::detect(),
        }
    }

    /// `[h | S h]` of `width` columns per vertex into `inputs (N, blocks * width)`.
    fn layer_inputs(&self, h_in: &[f32], width: usize, inputs: &mut Vec<f32>) {
        let n = self.graph.vertex_count();
        let k = self.blocks() * width;
        inputs.resize(n * k, 0.0);
        for i in 0..n {
            inputs[i * k..i * k + width].copy_from_slice(&h_in[i * width..(i + 1) * width]);
        }
        if self.edges {
            self.graph.neighbour_sum_in_place(inputs, k, width);
        }
    }

    /// Layer 0's per-frame global terms: `u = W0_g g` and `v = W1_g g`.
    fn global_terms(&self, l0: &LayerParams, params: &[f32], g: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let h = self.hidden;
        let w = &params[l0.w..l0.w + h * l0.k];
        let col = self.local_dim;
        let term = |block: usize| -> Vec<f32> {
            (0..h)
                .map(|o| {
                    let row = &w[o * l0.k + block * l0.in_dim + col..][..self.global_dim];
                    row.iter().zip(g).map(|(a, b)| a * b).sum()
                })
                .collect()
        };
        let u = term(0);
        let v = if self.edges { term(1) } else { vec![0f32; h] };
        (u, v)
    }

    /// One frame's forward: every layer's output into `s.acts`, the output into `s.out`.
    fn frame_forward(
        &self,
        p: &Prepared,
        params: &[f32],
        local: &[f32],
        global: &[f32],
        s: &mut Scratch,
    ) {
        let (n, h) = (self.graph.vertex_count(), self.hidden);
        s.acts.resize(self.layers * n * h, 0.0);
        for (k, l) in p.layers.iter().enumerate() {
            let (done, rest) = s.acts.split_at_mut(k * n * h);
            let y = &mut rest[..n * h];
            // The engine's fused layer kernel: neighbour sums, product, bias and
            // activation in one pass (see crate::graph_conv).
            if k == 0 {
                let (u, v) = self.global_terms(l, params, global);
                let layer = GraphConvParams {
                    w: &p.forward_weights[0],
                    k: self.local_dim,
                    h,
                    edges: self.edges,
                    row_const: Some(&p.layer0_constant),
                    b0: &u,
                    b1: self.edges.then_some(&v[..]),
                    slope: self.slope,
                };
                graph_conv_layer(p.isa, &self.graph, &layer, local, self.local_dim, y, h);
            } else {
                let layer = GraphConvParams {
                    w: &p.forward_weights[k],
                    k: h,
                    h,
                    edges: self.edges,
                    row_const: None,
                    b0: &params[l.b0..l.b0 + h],
                    b1: l.b1.map(|b| &params[b..b + h]),
                    slope: self.slope,
                };
                graph_conv_layer(
                    p.isa,
                    &self.graph,
                    &layer,
                    &done[(k - 1) * n * h..],
                    h,
                    y,
                    h,
                );
            }
        }
        let last = &s.acts[(self.layers - 1) * n * h..];
        let wo = self.out_offset(&p.layers);
        let od = self.out_dim;
        let (w_out, b_out) = (
            &params[wo..wo + od * h],
            &params[wo + od * h..wo + od * h + od],
        );
        s.out.resize(n * od, 0.0);
        for i in 0..n {
            let row = &last[i * h..(i + 1) * h];
            for (o, y) in s.out[i * od..(i + 1) * od].iter_mut().enumerate() {
                let w = &w_out[o * h..(o + 1) * h];
                *y = b_out[o] + row.iter().zip(w).map(|(a, b)| a * b).sum::<f32>();
            }
        }
    }

    fn forward(
        &self,
        local: &[f32],
        global: &[f32],
        params: &[f32],
    ) -> candle_core::Result<Vec<f32>> {
        let frames = self.frames(local, global, params)?;
        let (n, od) = (self.graph.vertex_count(), self.out_dim);
        let p = self.prepare(params);
        let (cl, cg) = (n * self.local_dim, self.global_dim);
        let mut y = vec![0f32; frames * n * od];
        y.par_chunks_mut(n * od)
            .enumerate()
            .for_each_init(Scratch::default, |s, (f, y)| {
                self.frame_forward(
                    &p,
                    params,
                    &local[f * cl..(f + 1) * cl],
                    &global[f * cg..(f + 1) * cg],
                    s,
                );
                y.copy_from_slice(&s.out);
            });
        Ok(y)
    }

    /// `dst[block b, cols] (H rows, stride k) += dz^T src` for every block: the weight
    /// gradient of one column range of a layer.
    fn add_weight_gradient(
        &self,
        grads: &mut [f32],
        l: &LayerParams,
        col: usize,
        dz: &[f32],
        blocks: [Option<MatRef<'_>>; 2],
    ) {
        let n = self.graph.vertex_count();
        for (b, src) in blocks.into_iter().enumerate() {
            if let Some(src) = src {
                let at = l.w + b * l.in_dim + col;
                accumulate_transposed_product(
                    &mut grads[at..l.w + self.hidden * l.k],
                    l.k,
                    MatRef::dense(dz, n, self.hidden),
                    src,
                );
            }
        }
    }

    /// `(d local, d global, d params)` for the inputs, parameters and output gradient.
    fn backward(
        &self,
        local: &[f32],
        global: &[f32],
        params: &[f32],
        dy: &[f32],
    ) -> candle_core::Result<(Vec<f32>, Vec<f32>, Vec<f32>)> {
        let frames = self.frames(local, global, params)?;
        let (n, h, od) = (self.graph.vertex_count(), self.hidden, self.out_dim);
        if dy.len() != frames * n * od {
            return Err(op_error(format!(
                "output gradient holds {} values, expected {}",
                dy.len(),
                frames * n * od
            )));
        }
        let p = self.prepare(params);
        let wo = self.out_offset(&p.layers);
        let w_out = &params[wo..wo + od * h];
        let degrees = self.graph.degrees();
        let (cl, cg) = (n * self.local_dim, self.global_dim);
        let slot = params.len();
        let mut partial = vec![0f32; frames * slot];
        let mut d_local = vec![0f32; frames * cl];
        let mut d_global = vec![0f32; frames * cg];
        let mut work: Vec<(&mut [f32], &mut [f32])> = d_local
            .chunks_mut(cl.max(1))
            .chain(std::iter::repeat_with(<&mut [f32]>::default))
            .zip(
                d_global
                    .chunks_mut(cg.max(1))
                    .chain(std::iter::repeat_with(<&mut [f32]>::default)),
            )
            .take(frames)
            .collect();
        work.par_iter_mut()
            .zip(partial.par_chunks_mut(slot))
            .enumerate()
            .for_each_init(Scratch::default, |s, (f, ((dl, dg), grads))| {
                let lf = &local[f * cl..(f + 1) * cl];
                let gf = &global[f * cg..(f + 1) * cg];
                let dyf = &dy[f * n * od..(f + 1) * n * od];
                self.frame_forward(&p, params, lf, gf, s);
                // The output Linear.
                let last = &s.acts[(self.layers - 1) * n * h..];
                accumulate_transposed_product(
                    &mut grads[wo..wo + od * h],
                    h,
                    MatRef::dense(dyf, n, od),
                    MatRef::dense(last, n, h),
                );
                for row in dyf.chunks(od) {
                    for (b, &g) in grads[wo + od * h..wo + od * h + od].iter_mut().zip(row) {
                        *b += g;
                    }
                }
                s.grad.resize(n * h, 0.0);
                matmul(
                    &mut s.grad,
                    h,
                    MatRef::dense(dyf, n, od),
                    MatRef::dense(w_out, od, h),
                    false,
                    1,
                );
                for (k, l) in p.layers.iter().enumerate().rev() {
                    let y = &s.acts[k * n * h..(k + 1) * n * h];
                    let dz = &mut s.grad[..n * h];
                    for (g, &v) in dz.iter_mut().zip(y) {
                        if v < 0.0 {
                            *g *= self.slope;
                        }
                    }
                    // Bias gradients; their sums are also what the global columns need.
                    let mut col_sum = vec![0f32; h];
                    let mut deg_sum = vec![0f32; h];
                    for (i, &deg) in degrees.iter().enumerate() {
                        for ((c, d), &g) in col_sum
                            .iter_mut()
                            .zip(deg_sum.iter_mut())
                            .zip(&dz[i * h..(i + 1) * h])
                        {
                            *c += g;
                            *d += deg * g;
                        }
                    }
                    for (d, c) in grads[l.b0..l.b0 + h].iter_mut().zip(&col_sum) {
                        *d += c;
                    }
                    if let Some(b1) = l.b1 {
                        for (d, c) in grads[b1..b1 + h].iter_mut().zip(&deg_sum) {
                            *d += c;
                        }
                    }
                    let dz = &s.grad[..n * h];
                    if k > 0 {
                        self.layer_inputs(&s.acts[(k - 1) * n * h..k * n * h], h, &mut s.inputs);
                        let inputs = &s.inputs;
                        self.add_weight_gradient(
                            grads,
                            l,
                            0,
                            dz,
                            [
                                Some(MatRef::strided(inputs, n, h, l.k)),
                                self.edges.then(|| MatRef::strided(&inputs[h..], n, h, l.k)),
                            ],
                        );
                        // g <- dz [W0 + I | W1]: own half plus S^T of the neighbour half.
                        s.back.resize(n * l.k, 0.0);
                        matmul(
                            &mut s.back,
                            l.k,
                            MatRef::dense(dz, n, h),
                            MatRef::dense(&p.backward_weights[k], h, l.k),
                            false,
                            1,
                        );
                        let mut next = std::mem::take(&mut s.grad);
                        self.input_gradient(&s.back, h, &mut next[..n * h]);
                        s.grad = next;
                        continue;
                    }
                    // Layer 0: local columns, global columns, MLM columns.
                    let (dm, col_g, col_m) = (
                        self.mlm_dim,
                        self.local_dim,
                        self.local_dim + self.global_dim,
                    );
                    if self.local_dim > 0 {
                        let c = self.local_dim;
                        self.layer_inputs(lf, c, &mut s.inputs);
                        let kl = self.blocks() * c;
                        let inputs = &s.inputs;
                        self.add_weight_gradient(
                            grads,
                            l,
                            0,
                            dz,
                            [
                                Some(MatRef::strided(inputs, n, c, kl)),
                                self.edges.then(|| MatRef::strided(&inputs[c..], n, c, kl)),
                            ],
                        );
                        s.back.resize(n * kl, 0.0);
                        matmul(
                            &mut s.back,
                            kl,
                            MatRef::dense(dz, n, h),
                            MatRef::dense(&p.backward_weights[0], h, kl),
                            false,
                            1,
                        );
                        self.input_gradient(&s.back, c, dl);
                    }
                    let sums = [&col_sum, &deg_sum];
                    for (b, sum) in sums.iter().enumerate().take(self.blocks()) {
                        for (o, &scale) in sum.iter().enumerate() {
                            let at = l.w + o * l.k + b * l.in_dim + col_g;
                            for (d, &x) in grads[at..at + self.global_dim].iter_mut().zip(gf) {
                                *d += scale * x;
                            }
                        }
                    }
                    let w = &params[l.w..l.w + h * l.k];
                    for (c, d) in dg.iter_mut().enumerate() {
                        let mut acc = 0f32;
                        for b in 0..self.blocks() {
                            for o in 0..h {
                                acc += w[o * l.k + b * l.in_dim + col_g + c] * sums[b][o];
                            }
                        }
                        *d = acc;
                    }
                    self.add_weight_gradient(
                        grads,
                        l,
                        col_m,
                        dz,
                        [
                            Some(MatRef::dense(&self.mlm, n, dm)),
                            self.edges.then(|| MatRef::dense(&p.mlm_neighbours, n, dm)),
                        ],
                    );
                }
            });
        let mut sums = vec![0f32; slot];
        for part in partial.chunks(slot) {
            for (total, v) in sums.iter_mut().zip(part) {
                *total += v;
            }
        }
        Ok((d_local, d_global, sums))
    }

    /// `target = back[:, own] + S^T back[:, neighbour]` for `back (N, blocks * width)`.
    fn input_gradient(&self, back: &[f32], width: usize, target: &mut [f32]) {
        let n = self.graph.vertex_count();
        let k = self.blocks() * width;
        if self.edges {
            self.transposed
                .neighbour_sum(&back[width..], k, target, width, width);
            for i in 0..n {
                for (d, &v) in target[i * width..(i + 1) * width]
                    .iter_mut()
                    .zip(&back[i * k..i * k + width])
                {
                    *d += v;
                }
            }
        } else {
            for i in 0..n {
                target[i * width..(i + 1) * width].copy_from_slice(&back[i * k..i * k + width]);
            }
        }
    }
}

impl CustomOp3 for FsmOp {
    fn name(&self) -> &'static str {
        "hava-fused-fsm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let local = contiguous_f32(s1, l1, "local feature")?;
        let global = contiguous_f32(s2, l2, "global feature")?;
        let params = contiguous_f32(s3, l3, "parameters")?;
        let y = self.forward(local, global, params)?;
        Ok((
            CpuStorage::F32(y),
            Shape::from((l1.dims()[0], self.graph.vertex_count(), self.out_dim)),
        ))
    }

    fn bwd(
        &self,
        local: &Tensor,
        global: &Tensor,
        params: &Tensor,
        _y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (dl, dg, dp) = with_f32(local, "local feature", |lv| {
            with_f32(global, "global feature", |gv| {
                with_f32(params, "parameters", |pv| {
                    with_f32(dy, "output gradient", |yv| self.backward(lv, gv, pv, yv))
                })
            })
        })?;
        let device = params.device();
        Ok((
            (self.local_dim > 0)
                .then(|| Tensor::from_vec(dl, local.shape(), device))
                .transpose()?,
            (self.global_dim > 0)
                .then(|| Tensor::from_vec(dg, global.shape(), device))
                .transpose()?,
            Some(Tensor::from_vec(dp, params.shape(), device)?),
        ))
    }
}
